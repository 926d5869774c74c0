"""mpc.kkt.KKTCheck (the fused check on s = [y; w; z]) against the residual written out
from (g, l, u) here, and its verdicts on answers that are wrong in one condition each."""

import math

import numpy as np

from mpc.kkt import KKTCheck


def _direct(H, A, g, l, u, z, y):
    """The module docstring's residual computed from the QP vectors directly."""
    c = 1.0 + np.linalg.norm(g)
    stat = np.linalg.norm(H @ z + g + A.T @ y) / c
    Az = A @ z
    prim = max(0.0, np.max(Az - u), np.max(l - Az))
    comp = (np.maximum(y, 0) @ (u - Az) + np.maximum(-y, 0) @ (Az - l)) / c
    return max(stat, prim, abs(comp))


def _case(rng, n=3, nc=7, nw=4):
    M = rng.normal(size=(n, n))
    H = M @ M.T + n * np.eye(n)
    A = rng.normal(size=(nc, n))
    Kg, Kl = rng.normal(size=(n, nw)), rng.normal(size=(nc, nw))
    Ku = Kl + np.abs(rng.normal(size=(nc, nw)))
    Ku[:, -1] += 5.0                      # u - l > 0 at w[-1] = 1
    w = rng.normal(size=nw)
    w[-1] = 1.0
    return H, A, Kg, Kl, Ku, w


def test_matches_the_direct_residual_on_random_pairs():
    rng = np.random.default_rng(7)
    for _ in range(200):
        H, A, Kg, Kl, Ku, w = _case(rng)
        nc, n = A.shape
        z = rng.normal(size=n)
        y = rng.normal(size=nc) * (rng.random(nc) < 0.4)      # a few nonzero duals
        chk = KKTCheck(H, A, Kg, Kl, Ku)
        sy, sw, sz = chk.layout
        s = np.zeros(sz.stop)
        s[sy], s[sw], s[sz] = y, w, z
        g, l, u = Kg @ w, Kl @ w, Ku @ w
        res, active = chk.residual(s, g)
        assert math.isclose(res, _direct(H, A, g, l, u, z, y), rel_tol=1e-9, abs_tol=1e-12)
        assert active.tolist() == np.flatnonzero(y).tolist()


def test_an_exact_interior_optimum_passes_and_a_wrong_sign_dual_fails():
    rng = np.random.default_rng(3)
    H, A, Kg, Kl, Ku, w = _case(rng)
    nc, n = A.shape
    g = Kg @ w
    z = -np.linalg.solve(H, g)                                   # unconstrained optimum
    Az = A @ z
    Kl[:, -1] += (Az - Kl @ w).min() - 1.0                       # make every row inactive
    Ku[:, -1] += (Az - Ku @ w).max() + 1.0
    chk = KKTCheck(H, A, Kg, Kl, Ku)
    sy, sw, sz = chk.layout
    s = np.zeros(sz.stop)
    s[sw], s[sz] = w, z
    assert chk.residual(s, g)[0] < 1e-12
    s[sy.start] = 1e-3                                           # a dual on an inactive row
    assert chk.residual(s, g)[0] > 1e-6


def test_none_bounds_are_never_violated_and_a_dual_on_one_is_caught():
    """Rows whose side is none (+-1e30, mpc.qp.QP_INF) agree with the direct residual, and a
    dual pushing from a none side gives a residual of order 1e30."""
    rng = np.random.default_rng(11)
    for _ in range(100):
        H, A, Kg, Kl, Ku, w = _case(rng)
        nc, n = A.shape
        none_hi, none_lo = rng.random(nc) < 0.4, rng.random(nc) < 0.4
        Ku[none_hi, -1] = 1e30
        Kl[none_lo, -1] = -1e30
        z = rng.normal(size=n)
        y = rng.normal(size=nc) * (rng.random(nc) < 0.4)
        y[none_hi & (y > 0)] = 0.0                       # duals only on sides with a bound
        y[none_lo & (y < 0)] = 0.0
        chk = KKTCheck(H, A, Kg, Kl, Ku)
        sy, sw, sz = chk.layout
        s = np.zeros(sz.stop)
        s[sy], s[sw], s[sz] = y, w, z
        g, l, u = Kg @ w, Kl @ w, Ku @ w
        assert math.isclose(chk.residual(s, g)[0], _direct(H, A, g, l, u, z, y), rel_tol=1e-9, abs_tol=1e-12)
        if none_hi.any():
            s[sy.start + int(np.flatnonzero(none_hi)[0])] = 1e-3     # y+ on a none upper side
            assert chk.residual(s, g)[0] > 1e20
