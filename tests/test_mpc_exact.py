"""The MPC's answer on 10,000 random QPs against an exact reference written here.

The reference is independent of the project: the condensed QP is built from eq. 6-8 with
MATLAB semantics by simulating the prediction model (not mpc.qp's Markov-parameter
algebra), with the slack unscaled, and solved by a textbook primal active-set method
(Nocedal & Wright, Numerical Optimization, 2nd ed., Algorithm 16.3) from a feasible start
(a phase-I LP by scipy's HiGHS where the trivial start is not feasible). Every reference
answer is certified by its own KKT conditions before it is compared (a strictly convex QP:
KKT is sufficient, so the certified point is the unique optimum).

Cases: random plant state, previous input and reference preview (and measured-disturbance
preview) over four tunings. Checked: the applied first move and the slack within 1e-8 of
the reference, no hold on any feasible case, INFEASIBLE exactly on the infeasible ones.
The default run checks 500 feasible cases per tuning (2,000); the slow one 2,500 per
tuning (10,000 feasible cases in all): ``pytest -m slow tests/test_mpc_exact.py``.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.optimize import linprog

from mpc import KKT_TOL, MPC, MPCConfig, QPStatus, load_controller_configs, paper_model

from auvsim.paths import CONTROLLER_TOML
from mpc.simulate import simulate_linear
CFGS = load_controller_configs(str(CONTROLLER_TOML))
PHYS = dict(u_min=-0.4, u_max=0.4, rate_min=-0.5, rate_max=0.5,
            y_min=(-math.inf, -0.35), y_max=(math.inf, 0.35))
N_DEFAULT = 500                 # feasible cases per tuning in the default run
N_FULL = int(os.environ.get("MPC_EXACT_CASES", "2500"))   # ... in the slow run (x 4 tunings)
TOL = 1e-8


def _blocked() -> MPCConfig:
    """Blocking, weights and bounds varying over the horizon, an input target, preview."""
    p = 30
    i = np.arange(p)
    wy = np.column_stack([1.0 + 0.05 * i, 10.0 - 0.2 * i])
    wdu = (50.0 + 5.0 * i)[:, None]
    umax = (0.4 - 0.005 * i)[:, None]
    umin = -umax
    ut = (0.02 * np.sin(0.3 * i))[:, None]
    thmax = 0.35 + 0.005 * i
    return MPCConfig(Ts=0.2, p=p, m=(3, 7, 20), y_weights=wy, du_weights=wdu, u_weights=2.0,
                     u_target=ut, u_min=umin, u_max=umax, rate_min=-0.5, rate_max=0.5,
                     y_min=np.column_stack([np.full(p, -math.inf), -thmax]),
                     y_max=np.column_stack([np.full(p, math.inf), thmax]),
                     reference_preview=True)


def _tunings() -> dict[str, tuple[MPCConfig, bool]]:
    with pytest.warns(UserWarning, match="hard output bound"):
        hard_y = MPCConfig(Ts=0.2, p=25, m=3, y_weights=(1.0, 5.0), du_weights=20.0,
                           u_min=-0.4, u_max=0.4, u_min_ecr=1.0, u_max_ecr=1.0,
                           rate_min=-0.5, rate_max=0.5,
                           y_min=(-math.inf, -0.35), y_max=(math.inf, 0.35),
                           y_min_ecr=(1.0, 0.0), y_max_ecr=(1.0, 0.0), disturbance_preview=True)
    return {
        "controller.toml": (CFGS["constrained"], False),
        "aggressive": (MPCConfig(Ts=0.2, p=20, m=5, y_weights=(1.0, 0.0), du_weights=0.1, **PHYS), False),
        "blocked": (_blocked(), False),
        "hard_output": (hard_y, True),
    }


# ---------------------------------------------------------------------------- the QP, from eq. 6-8
@dataclass
class RefQP:
    """min 1/2 z'Hz + g'z s.t. C z >= d, z = [dU; eps]; g = Gw w, d = d0 + Dw w."""

    H: np.ndarray
    Gw: np.ndarray
    C: np.ndarray
    d0: np.ndarray
    Dw: np.ndarray
    nmov: int


def reference_qp(ctrl: MPC) -> RefQP:
    """The condensed QP of eq. 6-9 for the controller's prediction model and settings.

    w = [x_a (nxa); u_prev (nu); R (p*ny: r(k+1..k+p)); V (p*nv: v(k..k+p-1))]. The outputs
    are found by simulating the model column by column (superposition), the moves by the
    blocking pattern; nothing is taken from mpc.qp.
    """
    cfg, est = ctrl.config, ctrl.estimator
    model = (est.Aa, est.Ba, est.Bva, est.Ca)
    p, nu, ny = cfg.p, est.Ba.shape[1], est.Ca.shape[0]
    nx, nv = est.Aa.shape[0], est.Bva.shape[1]
    starts = np.concatenate([[0], np.cumsum(cfg.blocks)[:-1]]).astype(int)
    nmov = len(starts) * nu
    nw = nx + nu + p * ny + p * nv
    SU, DU = _blocking(starts, p, nu)
    Yw, Yz = _responses(model, p, SU)
    Uw = np.zeros((p * nu, nw))
    Uw[:, nx:nx + nu] = np.tile(np.eye(nu), (p, 1))
    Rw = np.zeros((p * ny, nw))
    Rw[:, nx + nu:nx + nu + p * ny] = np.eye(p * ny)
    H, Gw = _reference_cost(cfg, nu, ny, SU, DU, Yw, Yz, Uw, Rw)

    def E(n, k):
        return cfg.expand(n, k).reshape(-1)
    i0 = (cfg.y_bound_start - 1) * ny
    families = [
        (SU, Uw, E("u_min", nu), E("u_max", nu), E("u_min_ecr", nu), E("u_max_ecr", nu)),
        (DU, np.zeros((p * nu, nw)), E("rate_min", nu) * cfg.Ts, E("rate_max", nu) * cfg.Ts,
         E("rate_min_ecr", nu), E("rate_max_ecr", nu)),
        (Yz[i0:], Yw[i0:], E("y_min", ny)[i0:], E("y_max", ny)[i0:], E("y_min_ecr", ny)[i0:],
         E("y_max_ecr", ny)[i0:]),
    ]
    C, d0, Dw = _reference_rows(families, nmov, nw)
    return RefQP(H, Gw, C, d0, Dw, nmov)


def _blocking(starts, p, nu):
    """u(k+i) = u_prev + sum_{block starts s <= i} dU_s: U = 1 u_prev + SU dU; DU dU = du(k+i)
    (nonzero at block starts only)."""
    nmov = len(starts) * nu
    SU = np.zeros((p * nu, nmov))
    DU = np.zeros((p * nu, nmov))
    for b, s in enumerate(starts):
        for i in range(s, p):
            SU[i * nu:(i + 1) * nu, b * nu:(b + 1) * nu] = np.eye(nu)
        DU[s * nu:(s + 1) * nu, b * nu:(b + 1) * nu] = np.eye(nu)
    return SU, DU


def _simulate(model, x0, u_seq, v_seq):
    """y(k+1..k+p) of x+ = A x + B u + Bv v, y = C x, stacked."""
    A, B, Bv, Cy = model
    x, ys = x0.copy(), []
    for u, v in zip(u_seq, v_seq, strict=True):
        x = A @ x + B @ u + Bv @ v
        ys.append(Cy @ x)
    return np.concatenate(ys)


def _responses(model, p, SU):
    """Y = Yw w + Yz dU, each column by one simulation (superposition)."""
    A, B, Bv, Cy = model
    nx, nu, ny, nv = A.shape[0], B.shape[1], Cy.shape[0], Bv.shape[1]
    nw = nx + nu + p * ny + p * nv
    zeros_u, zeros_v = np.zeros((p, nu)), np.zeros((p, nv))
    Yw = np.zeros((p * ny, nw))
    for j in range(nx):
        Yw[:, j] = _simulate(model, np.eye(nx)[j], zeros_u, zeros_v)
    for j in range(nu):
        u_seq = np.zeros((p, nu))
        u_seq[:, j] = 1.0
        Yw[:, nx + j] = _simulate(model, np.zeros(nx), u_seq, zeros_v)
    for j in range(p * nv):
        Yw[:, nx + nu + p * ny + j] = _simulate(model, np.zeros(nx), zeros_u, np.eye(p * nv)[j].reshape(p, nv))
    Yz = np.column_stack([_simulate(model, np.zeros(nx), SU[:, j].reshape(p, nu), zeros_v)
                          for j in range(SU.shape[1])])
    return Yw, Yz


def _reference_cost(cfg, nu, ny, SU, DU, Yw, Yz, Uw, Rw):
    """J = |Wy (Yw w + Yz dU - R)|^2 + |Wdu DU dU|^2 + |Wu (Uw w + SU dU - ut)|^2 + rho eps^2
    = 2 (1/2 z'Hz + g'z) + const, g = Gw [w; 1] (the last column: the constant, u_target)."""
    nmov, nw = SU.shape[1], Yw.shape[1]
    wy, wdu, wu = (cfg.expand(n, k).reshape(-1) ** 2 for n, k in
                   (("y_weights", ny), ("du_weights", nu), ("u_weights", nu)))
    ut = cfg.expand("u_target", nu).reshape(-1)
    H = np.zeros((nmov + 1, nmov + 1))
    H[:nmov, :nmov] = Yz.T @ (wy[:, None] * Yz) + DU.T @ (wdu[:, None] * DU) + SU.T @ (wu[:, None] * SU)
    H[-1, -1] = cfg.resolved_rho_eps()
    Gw = np.zeros((nmov + 1, nw + 1))
    Gw[:nmov, :nw] = Yz.T @ (wy[:, None] * (Yw - Rw)) + SU.T @ (wu[:, None] * Uw)
    Gw[:nmov, nw] = -SU.T @ (wu * ut)
    Gw[-1, nw] += 0.5 * cfg.slack_linear_weight
    return H, Gw


def _reference_rows(families, nmov, nw):
    """C z >= d0 + Dw [w; 1] from lo - vlo eps <= Cz dU + Ew w <= hi + vhi eps, row by row
    (one row per finite side), then eps >= 0; the same row twice (u(k+i) within a block,
    after the last move) is one constraint: one copy is kept, or the active-set method can
    cycle between the copies."""
    rows_C, rows_d0, rows_Dw = [], [], []
    for Cz, Ew, lo, hi, vlo, vhi in families:
        for i in range(Cz.shape[0]):
            if np.isfinite(lo[i]):               # Cz dU + vlo eps >= lo - Ew w
                rows_C.append(np.append(Cz[i], vlo[i]))
                rows_d0.append(lo[i])
                rows_Dw.append(-Ew[i])
            if np.isfinite(hi[i]):               # -Cz dU + vhi eps >= -hi + Ew w
                rows_C.append(np.append(-Cz[i], vhi[i]))
                rows_d0.append(-hi[i])
                rows_Dw.append(Ew[i])
    rows_C.append(np.append(np.zeros(nmov), 1.0))
    rows_d0.append(0.0)
    rows_Dw.append(np.zeros(nw))
    Dw = np.hstack([np.array(rows_Dw), np.zeros((len(rows_Dw), 1))])
    C, d0 = np.array(rows_C), np.array(rows_d0)
    _, keep = np.unique(np.hstack([C, d0[:, None], Dw]), axis=0, return_index=True)
    keep = np.sort(keep)
    return C[keep], d0[keep], Dw[keep]


# ---------------------------------------------------------------------------- the solver
def kkt_certified(H, g, C, d, z, lam, tol=1e-10) -> bool:
    """KKT of min 1/2 z'Hz + g'z s.t. Cz >= d at (z, lam), relative to the data's size."""
    scale = 1.0 + np.abs(g).max() + np.abs(H).max() * (1.0 + np.abs(z).max())
    s = C @ z - d
    stat = np.abs(H @ z + g - C.T @ lam).max() / scale
    prim = max(0.0, -s.min()) / (1.0 + np.abs(d).max())
    dual = max(0.0, -lam.min()) / (1.0 + np.abs(lam).max())
    comp = np.abs(lam * s).max() / ((1.0 + np.abs(lam).max()) * (1.0 + np.abs(d).max()))
    return max(stat, prim, dual, comp) <= tol


def active_set_qp(H, g, C, d, z0, max_iter=1000):
    """Primal active set (Nocedal & Wright Alg. 16.3) from a feasible z0: (z, lam)."""
    z = z0.astype(float).copy()
    W = _initial_working_set(C, d, z)
    at_min = False                               # z minimises the EQP of W (a full step was taken)
    for _ in range(max_iter):
        step = _eqp_step(H, g, C, W, z)
        if at_min or np.abs(step).max() <= 1e-12 * (1.0 + np.abs(z).max()):
            at_min = False
            z = z + step                         # a rounding-level correction at most
            lam, drop = _multipliers(H, g, C, W, z)
            if drop is None:
                return z, lam
            W.pop(drop)
            continue
        alpha, block = _ratio_test(C, d, z, step, W)
        z = z + alpha * step
        if block >= 0:
            W.append(block)
        else:
            at_min = True
    raise RuntimeError("active set: no convergence")


def _initial_working_set(C, d, z):
    """Linearly independent rows active at z (at most n of them)."""
    rs = C @ z - d
    W: list[int] = []
    for i in np.flatnonzero(rs <= 1e-12 * (1.0 + np.abs(d))):
        if np.linalg.matrix_rank(C[W + [int(i)]]) == len(W) + 1 and len(W) < z.size:
            W.append(int(i))
    return W


def _eqp_step(H, g, C, W, z):
    """The step to the minimiser of the EQP on the working set, by the null-space method:
    it lies in null(C_W) exactly, whatever the conditioning."""
    n = z.size
    Z = np.linalg.qr(C[W].T, mode="complete")[0][:, len(W):] if W else np.eye(n)
    if not Z.shape[1]:
        return np.zeros(n)
    return Z @ np.linalg.solve(Z.T @ H @ Z, -(Z.T @ (H @ z + g)))


def _multipliers(H, g, C, W, z):
    """(lam, None) when the working set's multipliers from C_W' lam = H z + g are all >= 0
    (z is optimal), else (None, the position in W of the row to drop): Bland's rule against
    cycling on degenerate vertices, the lowest-index row with a negative multiplier."""
    lam = np.zeros(C.shape[0])
    if not W:
        return lam, None
    lam_w = np.linalg.lstsq(C[W].T, H @ z + g, rcond=None)[0]
    neg = -1e-12 * (1.0 + np.abs(lam_w).max())
    if lam_w.min() >= neg:
        lam[W] = np.maximum(lam_w, 0.0)
        return lam, None
    return None, min((W[j], j) for j in np.flatnonzero(lam_w < neg))[1]


def _ratio_test(C, d, z, step, W):
    """(alpha, blocking row or -1): the longest step <= 1 along ``step`` that keeps every row
    outside W feasible; ties go to the lowest index (Bland)."""
    Cp = C @ step
    slack = C @ z - d
    alpha, block = 1.0, -1
    for i in np.flatnonzero(Cp < -1e-15 * (1.0 + np.abs(C).max(axis=1) * np.abs(step).max())):
        if i in W:
            continue
        a = max(slack[i], 0.0) / -Cp[i]
        if a < alpha - 1e-15:
            alpha, block = a, int(i)
    return alpha, block


def reference_solve(q: RefQP, w: np.ndarray):
    """(z*, lam*) certified optimal, or None if the hard bounds admit no plan."""
    g = q.Gw @ w
    d = q.d0 + q.Dw @ w
    C, H = q.C, q.H
    # Feasible start: no move and the slack that every soft row needs; else phase I LP.
    z0 = np.zeros(C.shape[1])
    viol = d - C @ z0
    soft = C[:, -1] > 0
    z0[-1] = max(0.0, float(np.max(viol[soft] / C[soft, -1]))) * (1.0 + 1e-9)
    if np.any((C @ z0 - d)[~soft] < -1e-12):
        lp = linprog(np.zeros(C.shape[1]), A_ub=-C, b_ub=-d, bounds=[(None, None)] * C.shape[1],
                     method="highs")
        if lp.status == 2:
            return None
        assert lp.status == 0, lp.message
        z0 = lp.x
        z0[-1] += 1e-9
        # clean the LP's small infeasibilities on hard rows by a few projections is not
        # needed: HiGHS meets them to ~1e-9; the active-set method starts from there
    z, lam = active_set_qp(H, g, C, d, z0)
    assert kkt_certified(H, g, C, d, z, lam), "reference answer failed its own KKT check"
    return z, lam


# ---------------------------------------------------------------------------- cases
def _random_case(rng, ctrl: MPC):
    """State, previous input, reference (and disturbance) preview: a mix of small moves
    that the unconstrained law handles, moves that meet the bounds, and starts beyond the
    soft pitch bound that only a relaxed bound can accommodate."""
    cfg = ctrl.config
    p, ny, nv = cfg.p, ctrl.ny, ctrl.nv
    wild = rng.random() < 0.3
    th = rng.uniform(-0.45, 0.45) if wild else rng.uniform(-0.2, 0.2)
    x = np.array([th, rng.uniform(-1.0, 1.0) * (1.0 if wild else 0.2),
                  rng.uniform(-0.3, 0.3) * (1.0 if wild else 0.2), rng.uniform(0.0, 60.0)])
    umin = cfg.expand("u_min", 1)[0, 0]
    umax = cfg.expand("u_max", 1)[0, 0]
    u_prev = np.array([rng.uniform(max(umin, -0.4), min(umax, 0.4)) * (1.0 if wild else 0.25)])
    # a reference that steps at a random sample of the horizon
    r = np.zeros((p, ny))
    r[:, 0] = x[3] + rng.uniform(-1.0, 1.0) * 10.0 ** rng.uniform(-1.0, 1.6)
    k_step = rng.integers(0, p)
    r[k_step:, 0] += rng.uniform(-10.0, 10.0)
    r[:, 1] = rng.uniform(-0.05, 0.05)
    v = rng.uniform(-0.3, 0.3, size=(p + 1, nv)) if nv else None
    return x, u_prev, r, v


def _w(ctrl: MPC, x, u_prev, r, v) -> np.ndarray:
    cfg = ctrl.config
    p, nv = cfg.p, ctrl.nv
    xa = np.concatenate([x, np.zeros(ctrl.nxa - x.size)])
    R = r if cfg.reference_preview else np.tile(r[0], (p, 1))
    V = np.zeros((p, nv))
    if nv:
        V = v[:p] if cfg.disturbance_preview else np.tile(v[0], (p, 1))
    return np.concatenate([xa, u_prev, R.reshape(-1), V.reshape(-1), [1.0]])


TUNINGS = ["controller.toml", "aggressive", "blocked", "hard_output"]


@pytest.mark.parametrize("name", TUNINGS)
def test_first_move_and_slack_equal_an_exact_reference(name: str) -> None:
    """The default run: 500 feasible cases per tuning (2,000; ~15 s on 2 cores)."""
    _check_random_cases(name, N_DEFAULT)


@pytest.mark.slow
@pytest.mark.parametrize("name", TUNINGS)
def test_first_move_and_slack_equal_an_exact_reference_10000(name: str) -> None:
    """The full run: 2,500 feasible cases per tuning, 10,000 in all (~75 s on 2 cores):
    ``pytest -m slow tests/test_mpc_exact.py``."""
    _check_random_cases(name, N_FULL, seed_offset=100)


def _check_random_cases(name: str, n_cases: int, seed_offset: int = 0) -> None:
    cfg, measured = _tunings()[name]
    model = paper_model(measured_disturbance=measured)
    ctrl = MPC(model, cfg)
    q = reference_qp(ctrl)
    rng = np.random.default_rng(TUNINGS.index(name) + 7 + seed_offset)
    n_feasible = n_infeasible = n_active = n_relaxed = n_free = 0
    worst_u = worst_eps = 0.0
    while n_feasible < n_cases:
        x, u_prev, r, v = _random_case(rng, ctrl)
        ctrl.reset(u_prev=u_prev, x0=x)           # y = C x: no innovation, x[k|k] = x
        r_in = r if cfg.reference_preview else r[0]
        st = ctrl.step(model.C @ x, r_in, v)
        ref = reference_solve(q, _w(ctrl, x, u_prev, r, v))
        if ref is None:
            n_infeasible += 1
            assert st.status is QPStatus.INFEASIBLE and st.held and st.u[0] == u_prev[0]
            continue
        n_feasible += 1
        z, lam = ref
        assert st.status is QPStatus.SOLVED and not st.held, (name, st.status)
        du_ref, eps_ref = z[0], z[-1]
        err_u = abs(st.u[0] - (u_prev[0] + du_ref))
        err_eps = abs(st.epsilon - eps_ref)
        worst_u, worst_eps = max(worst_u, err_u), max(worst_eps, err_eps)
        assert err_u <= TOL and err_eps <= TOL, (name, err_u, err_eps)
        n_active += bool(np.any(lam[:-1] > 0))
        n_relaxed += eps_ref > 1e-9
        n_free += not np.any(lam > 0)
    print(f"{name}: {n_feasible} feasible ({n_free} unconstrained, {n_active} with an active bound, "
          f"{n_relaxed} with eps > 0), "
          f"{n_infeasible} infeasible; worst |du - du*| {worst_u:.1e}, |eps - eps*| {worst_eps:.1e}")
    # the cases exercise the constraints, not only the unconstrained law
    assert n_active > 0.2 * n_feasible and n_relaxed < 0.8 * n_feasible
    if name == "controller.toml":
        assert n_free > 0.2 * n_feasible
    if name == "hard_output":
        assert n_infeasible > 0


@pytest.mark.parametrize("name", TUNINGS)
def test_warm_certified_steps_equal_an_exact_reference(name: str) -> None:
    """Step 4a' (the last answer's active set tried as the next QP's): 300 random cases per
    tuning, each a cold step and then a second step from a nearby state (full-state
    feedback, so the test knows x[k|k]); the second step's first move and slack equal the
    exact reference's to 1e-8 however it was answered, and a good share of them were
    answered by the warm certificate (no solver call, active rows)."""
    cfg, measured = _tunings()[name]
    with warnings.catch_warnings():   # hard_output's own warning, already checked by _tunings
        warnings.filterwarnings("ignore", message=".*a hard output bound", category=UserWarning)
        cfg = cfg.replace(estimator="full_state")
    model = paper_model(measured_disturbance=measured)
    ctrl = MPC(model, cfg)
    q = reference_qp(ctrl)
    rng = np.random.default_rng(TUNINGS.index(name) + 300)
    n_second = n_warm = n_bound = 0
    scale = np.array([0.003, 0.01, 0.003, 0.05])        # theta, w, q, z: one sample's drift
    for _ in range(300):
        x, u_prev, r, v = _random_case(rng, ctrl)
        ctrl.reset(u_prev=u_prev, x0=x)
        r_in = r if cfg.reference_preview else r[0]
        st1 = ctrl.step(model.C @ x, r_in, v, x_meas=x)
        if st1.held:
            continue
        x2 = x + scale * rng.normal(size=4)
        st2 = ctrl.step(model.C @ x2, r_in, v, x_meas=x2)
        ref = reference_solve(q, _w(ctrl, x2, st1.u, r, v))
        if ref is None:
            assert st2.status is QPStatus.INFEASIBLE and st2.held
            continue
        n_second += 1
        z, lam = ref
        n_bound += bool(np.any(lam > 0))
        assert st2.status is QPStatus.SOLVED and not st2.held, (name, st2.status)
        assert abs(st2.u[0] - (st1.u[0] + z[0])) <= TOL and abs(st2.epsilon - z[-1]) <= TOL, name
        n_warm += st2.iterations == 0 and (st2.n_active > 0 or st2.epsilon > 0.0)
    print(f"{name}: {n_second} second steps, {n_bound} with an active row, {n_warm} answered by the warm "
          f"certificate")
    assert n_second > 150 and n_warm > 0.15 * n_bound, (n_second, n_bound, n_warm)


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_perturbed_starts_never_hold_the_plane(backend: str) -> None:
    """100 closed loops from perturbed starts (pitch, heave, pitch rate, plane, target
    depth), 5 s each, warm-started: every step uses an answer (no hold), every answer is
    within its backend's KKT tolerance, and osqp flies the same inputs as daqp."""
    cfg = CFGS["constrained"]
    model = paper_model()
    rng = np.random.default_rng(5)
    ctrls = {b: MPC(model, cfg, backend=b) for b in {"daqp", backend}}
    n_fallback = 0
    for _ in range(100):
        x0 = [rng.uniform(-0.3, 0.3), rng.uniform(-0.5, 0.5), rng.uniform(-0.2, 0.2), 20.0]
        u0 = [rng.uniform(-0.35, 0.35)]
        target = 20.0 + rng.uniform(-25.0, 25.0)
        def ref(t, d=target):
            return np.column_stack([np.full(len(t), d), np.zeros(len(t))])
        runs = {b: simulate_linear(c, 5.0, ref, x0=x0, u0=u0) for b, c in ctrls.items()}
        steps = runs[backend].steps
        assert all(s.status.ok and not s.held for s in steps)
        for s in steps:   # SOLVED: the backend's own tolerance; the exact fallback: KKT_TOL
            assert s.kkt_residual <= (ctrls[backend]._primary.kkt_tol if s.status is QPStatus.SOLVED
                                      else KKT_TOL)
        n_fallback += sum(s.status is QPStatus.SOLVED_EXACT_FALLBACK for s in steps)
        np.testing.assert_allclose(runs[backend].u, runs["daqp"].u, atol=1e-7, rtol=0)
    if backend == "daqp":
        assert n_fallback == 0
    print(f"{backend}: {n_fallback} of {100 * 25} steps answered by the exact fallback")
