"""mpc.MPC / mpc.AnalyticMPC on eq. 13, in a closed loop with the exact discrete model."""

from __future__ import annotations

import math
import dataclasses
import pickle

import numpy as np
import pytest
from scipy.optimize import linprog, minimize

import mpc
from mpc import MPC, AnalyticMPC, ControlStep, MPCConfig, QPStatus, load_controller_configs, paper_model
from mpc.dense_qp import solve_qp_dense
from mpc.simulate import depth_step_reference, simulate_linear

from auvsim.paths import CONTROLLER_TOML
from mpc.backends import Outcome, QPSolution, make_backend
from mpc.backends.daqp_backend import DAQPBackend
CFGS = load_controller_configs(str(CONTROLLER_TOML))
MODEL = paper_model()                      # outputs (z, theta)
PHYS = dict(u_min=-0.4, u_max=0.4, rate_min=-0.5, rate_max=0.5,
            y_min=(-math.inf, -0.35), y_max=(math.inf, 0.35))
# Toolbox-like weights (depth only, light move weight) + the physical bounds: the bounds,
# not the weights, shape the response, so they are active much of the time.
AGGRESSIVE = MPCConfig(Ts=0.2, p=50, m=2, y_weights=(1.0, 0.0), du_weights=0.1, **PHYS)


def step10(ny: int = 2):
    return depth_step_reference(ny, 0.0, 0.0, 10.0)


# ---------------------------------------------------------------------------- tuning
def test_unconstrained_tuning_is_physically_sensible() -> None:
    """Issue 2: in a 10 m step, |delta| < 0.4 rad and |theta| < 0.35 rad with no constraint."""
    ctrl = AnalyticMPC(MODEL, CFGS["unconstrained"])
    res = simulate_linear(ctrl, 60.0, step10())
    z, theta = res.output(MODEL, "z"), res.output(MODEL, "theta")
    assert np.max(np.abs(res.u)) < 0.4
    assert np.max(np.abs(theta)) < 0.35
    assert z.max() - 10.0 < 0.2                                   # overshoot < 2 %
    outside = np.flatnonzero(np.abs(z - 10.0) > 0.2)
    assert (outside[-1] + 1) * ctrl.Ts < 20.0                      # 2 % settling < 20 s
    assert abs(z[-1] - 10.0) < 1e-3


def test_toolbox_defaults_are_not_sensible_here() -> None:
    """The issue's claim: p = 10, m = 2, depth weight only -> pitch over a radian."""
    cfg = MPCConfig(Ts=0.2, p=10, m=2, y_weights=(1.0, 0.0))
    res = simulate_linear(AnalyticMPC(MODEL, cfg), 30.0, step10())
    assert np.max(np.abs(res.output(MODEL, "theta"))) > 1.0


# ---------------------------------------------------------------------------- analytic
def _replay(ctrls, res, v=None):
    """Feed each controller the measurement sequence of ``res``; return their records."""
    out = []
    p = ctrls[0].config.p
    for c in ctrls:
        c.reset(u_prev=res.u[0] * 0.0, x0=res.x[0])
        recs = []
        for k in range(len(res.y)):
            vp = None if v is None else v[k:k + p + 1]
            recs.append(c.step(res.y[k], res.r[k + 1:k + 1 + p], vp))
        out.append(recs)
    return out


@pytest.mark.parametrize("cfg", [
    CFGS["unconstrained"],
    # every gain block of eq. 10: blocking, preview, input weight + target, measured v
    MPCConfig(Ts=0.2, p=30, m=(3, 7, 20), y_weights=(1.0, 8.0), du_weights=50.0,
              u_weights=2.0, u_target=0.01, reference_preview=True, disturbance_preview=True),
])
def test_qp_first_move_equals_analytic_law_when_unconstrained(cfg: MPCConfig) -> None:
    model = paper_model(measured_disturbance=cfg.disturbance_preview)
    an = AnalyticMPC(model, cfg)
    t = np.arange(400) * cfg.Ts
    v = (0.05 * np.sin(0.3 * t))[:, None] if model.nv else None
    res = simulate_linear(an, 40.0, depth_step_reference(2, 1.0, 0.0, 10.0), noise_std=(0.05, 0.005),
                          v=(lambda tt: (0.05 * np.sin(0.3 * tt))[:, None]) if model.nv else None)
    qp, an2 = _replay([MPC(model, cfg), AnalyticMPC(model, cfg)], res, v)
    for a, b in zip(qp, an2, strict=False):
        assert a.status is QPStatus.SOLVED and a.n_active == 0 and a.epsilon == 0.0
        assert b.status is QPStatus.UNCONSTRAINED
        np.testing.assert_allclose(a.du, b.du, atol=1e-6, rtol=0)
        np.testing.assert_allclose(a.u_pred, b.u_pred, atol=1e-6, rtol=0)
        np.testing.assert_allclose(a.y_pred, b.y_pred, atol=1e-5, rtol=0)


def test_constrained_qp_equals_analytic_while_no_constraint_is_active() -> None:
    """Step by step from the QP controller's own state: inactive bounds change nothing."""
    cfg = CFGS["constrained"]
    qp, an = MPC(MODEL, cfg), AnalyticMPC(MODEL, cfg)
    qp.reset(np.zeros(1), np.zeros(4))
    m = qp.model
    x = np.zeros(4)
    r = np.zeros((cfg.p, 2))
    r[:, 0] = 30.0                           # long enough at the pitch bound to see both
    n_free = n_active = 0
    for _k in range(150):
        # same estimator state and last input (noise-free exact model: no disturbance
        # estimate beyond rounding)
        assert np.all(np.abs(qp.x_prior[4:]) < 1e-12)
        an.reset(u_prev=qp.u_prev, x0=qp.x_prior[:4])
        a = qp.step(m.C @ x, r)
        b = an.step(m.C @ x, r)
        if a.n_active == 0:
            assert a.epsilon == 0.0
            np.testing.assert_allclose(a.du, b.du, atol=1e-6, rtol=0)
            n_free += 1
        else:
            n_active += 1
        x = m.Ad @ x + m.Bd @ a.u
    assert n_free > 20 and n_active > 5


def test_analytic_gain_blocks() -> None:
    an = AnalyticMPC(MODEL, CFGS["unconstrained"])
    assert an.gain.shape == (1, an.qp.nw)
    assert an.gain_x.shape == (1, an.nxa) and an.gain_u.shape == (1, 1)
    assert an.gain_r.shape == (1, 2)
    # A reference offset equal to the output offset gives no move: Kr + Kx C' = 0 on z.
    x = np.zeros(an.nxa)
    x[3] = 1.0
    np.testing.assert_allclose(an.gain_x @ x + an.gain_r @ np.array([1.0, 0.0]), 0.0,
                               atol=1e-9)


# ---------------------------------------------------------------------------- bounds
def test_hard_input_bounds_are_never_violated() -> None:
    def ref(t):
        return np.column_stack([np.where(t < 20, 15.0, np.where(t < 40, -10.0, 25.0)),
                                         np.zeros_like(t)])
    for cfg in (AGGRESSIVE, CFGS["constrained"], AGGRESSIVE.replace(p=20, m=(2, 3, 15))):
        res = simulate_linear(MPC(MODEL, cfg), 60.0, ref, noise_std=(0.1, 0.01), seed=3)
        u = res.u[:, 0]
        du = np.diff(np.concatenate([[0.0], u]))
        assert np.max(np.abs(u)) <= 0.4 + 1e-12
        assert np.max(np.abs(du)) <= 0.5 * cfg.Ts + 1e-12
        assert any(s.n_active > 0 for s in res.steps)


def _feasible_without_slack(ctrl: MPC) -> bool:
    """Whether the last QP of ``ctrl`` had a plan with eps = 0 (every soft bound met)."""
    A = ctrl.qp.A
    _, _, l, u = ctrl.last_qp()
    rows = slice(0, ctrl.qp.nc - 1)                      # drop eps >= 0
    Am = A[rows, : ctrl.qp.n_moves]
    lo, hi = l[rows], u[rows]
    G = np.vstack([Am[hi < 1e20], -Am[lo > -1e20]])
    h = np.concatenate([hi[hi < 1e20], -lo[lo > -1e20]])
    r = linprog(np.zeros(Am.shape[1]), A_ub=G, b_ub=h + 1e-9,
                bounds=[(None, None)] * Am.shape[1], method="highs")
    return r.status == 0


def test_soft_output_bound_relaxed_only_when_it_must_be() -> None:
    cfg = CFGS["constrained"]
    # (a) The 10 m step keeps pitch inside 0.35 rad by itself: eps stays at rounding level
    #     (eq. 9's quadratic penalty relaxes a bound its prediction just touches by ~1e-5).
    res = simulate_linear(MPC(MODEL, cfg), 40.0, step10())
    assert max(s.epsilon for s in res.steps) < 1e-4
    # (b) Starting pitched at 0.6 rad the bound cannot be met at once (hard plane-rate
    #     bound): eps > 0 exactly while no plan meets it, then back to 0.
    ctrl = MPC(MODEL, cfg)
    ctrl.reset(u_prev=np.zeros(1), x0=np.array([0.6, 0.0, 0.0, 0.0]))
    x = np.array([0.6, 0.0, 0.0, 0.0])
    m = ctrl.model
    eps, must = [], []
    for _k in range(60):
        st = ctrl.step(m.C @ x, np.zeros((cfg.p, 2)))
        eps.append(st.epsilon)
        must.append(not _feasible_without_slack(ctrl))
        x = m.Ad @ x + m.Bd @ st.u
    eps, must = np.array(eps), np.array(must)
    assert must[0] and eps[0] > 0.1                       # 0.6 - 0.35 rad must be relaxed
    assert not must[-1]
    assert np.all(eps[must] > 1e-4)
    # When a plan meeting the bound exists, eq. 9's finite quadratic penalty still relaxes
    # an ACTIVE bound by a little (rho_eps eps^2 against the tracking cost): 1e-3 at most
    # here, against > 0.1 when it must; an inactive bound is not relaxed at all.
    assert np.all(eps[~must] < 1e-3)
    assert np.mean(eps[~must] < 1e-6) > 0.9
    assert np.max(np.abs(res.output(MODEL, "theta"))) <= 0.35 + 1e-3


# ---------------------------------------------------------------------------- blocking
def test_blocking_vector_moves_only_at_block_starts() -> None:
    for C in (MPC, AnalyticMPC):
        cfg = MPCConfig(Ts=0.2, p=10, m=(2, 3, 5), y_weights=(1.0, 5.0), du_weights=10.0)
        res = simulate_linear(C(MODEL, cfg), 4.0, step10())
        for st in res.steps:
            d = np.diff(st.u_pred[:, 0])
            # u(k+i) changes only at i = 2 and 5 (block starts; i = 0 is du itself)
            mask = np.ones(9, bool)
            mask[[1, 4]] = False
            assert np.all(d[mask] == 0.0)
            assert np.all(np.abs(d[[1, 4]]) > 0.0)
        cfg = MPCConfig(Ts=0.2, p=10, m=3, y_weights=(1.0, 5.0), du_weights=10.0)
        res = simulate_linear(C(MODEL, cfg), 4.0, step10())
        for st in res.steps:
            d = np.diff(st.u_pred[:, 0])
            assert np.all(d[2:] == 0.0)                  # no move after the control horizon


# ---------------------------------------------------------------------------- determinism
def test_identical_results_for_identical_inputs() -> None:
    ref = depth_step_reference(2, 1.0, 0.0, 20.0)
    a = simulate_linear(MPC(MODEL, AGGRESSIVE), 30.0, ref, noise_std=(0.05, 0.005), seed=7)
    ctrl = MPC(MODEL, AGGRESSIVE)
    b = simulate_linear(ctrl, 30.0, ref, noise_std=(0.05, 0.005), seed=7)
    c = simulate_linear(ctrl, 30.0, ref, noise_std=(0.05, 0.005), seed=7)   # after reset()
    for other in (b, c):
        np.testing.assert_array_equal(a.u, other.u)
        np.testing.assert_array_equal(a.x, other.x)
        for s1, s2 in zip(a.steps, other.steps, strict=False):
            np.testing.assert_array_equal(s1.y_pred, s2.y_pred)
            assert s1.epsilon == s2.epsilon and s1.iterations == s2.iterations


# ---------------------------------------------------------------------------- accuracy
@pytest.mark.parametrize("cfg, depth", [
    (CFGS["constrained"], 10.0),
    (CFGS["constrained"], 30.0),          # pitch bound active for a long stretch
    (AGGRESSIVE, 10.0),                   # pitch and rate bounds shape the manoeuvre
])
def test_backends_fly_the_same_closed_loop(cfg: MPCConfig, depth: float) -> None:
    """daqp and dense agree to 1e-9 rad on every input of the closed loop; osqp (whose
    short answers go to the exact solver) to 1e-7; no step is held; every answer used has a
    KKT residual within its backend's tolerance."""
    assert cfg.p == 50
    ref = depth_step_reference(2, 0.0, 0.0, depth)
    runs = {b: simulate_linear(MPC(MODEL, cfg, backend=b), 40.0, ref) for b in ("daqp", "dense", "osqp")}
    for b, res in runs.items():
        assert all(s.status.ok and not s.held for s in res.steps), b
        assert max(s.kkt_residual for s in res.steps) <= (1e-7 if b == "osqp" else mpc.KKT_TOL)
    assert all(s.status is QPStatus.SOLVED for s in runs["daqp"].steps)
    assert np.max(np.abs(runs["daqp"].u - runs["dense"].u)) < 1e-9
    assert np.max(np.abs(runs["daqp"].u - runs["osqp"].u)) < 1e-7
    assert abs(runs["daqp"].output(MODEL, "z")[-1] - depth) < 0.05


def test_dense_reference_solver_verifies_itself() -> None:
    rng = np.random.default_rng(0)
    for _trial in range(20):
        n, nc = 6, 25
        M = rng.standard_normal((n, n))
        H = M @ M.T + 0.1 * np.eye(n)
        H *= 10.0 ** rng.uniform(-2, 4)
        g = rng.standard_normal(n) * 10.0
        A = rng.standard_normal((nc, n))
        l = -rng.uniform(0.1, 1.0, nc)
        u = rng.uniform(0.1, 1.0, nc)
        l[::4] = -np.inf
        res = solve_qp_dense(H, g, A, l, u)
        assert res.kkt_ok(1e-7 * max(1.0, np.abs(H).max()))
        # Against an independent general-purpose solver.
        def fun(x, H=H, g=g):
            return 0.5 * x @ H @ x + g @ x
        cons = [{"type": "ineq", "fun": lambda x, A=A, l=l: (A @ x - l)[np.isfinite(l)]},
                {"type": "ineq", "fun": lambda x, A=A, u=u: (u - A @ x)}]
        ref = minimize(fun, np.zeros(n), jac=lambda x, H=H, g=g: H @ x + g, constraints=cons,
                       method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})
        assert fun(res.x) <= ref.fun + 1e-8 * (1 + abs(ref.fun))
    # Infeasible: x >= 1 and x <= 0.
    bad = solve_qp_dense(np.eye(1), np.zeros(1), np.array([[1.0], [1.0]]),
                         np.array([1.0, -np.inf]), np.array([np.inf, 0.0]))
    assert not bad.feasible


# ---------------------------------------------------------------------------- failure
def test_infeasible_hard_output_bound_holds_the_last_input() -> None:
    with pytest.warns(UserWarning, match="hard output bound"):
        cfg = CFGS["constrained"].replace(y_max_ecr=0.0, y_min_ecr=0.0)
    ctrl = MPC(MODEL, cfg)
    review = mpc.review(ctrl, x0=np.array([0.6, 0.0, 0.0, 0.0]), u_prev=np.array([0.05]))
    assert not review.hard_bounds_feasible and review.conflicts
    x = np.array([0.6, 0.0, 0.0, 0.0])
    ctrl.reset(u_prev=np.array([0.05]), x0=x)
    st = ctrl.step(ctrl.model.C @ x, np.zeros((cfg.p, 2)))
    assert st.status is QPStatus.INFEASIBLE and st.held
    np.testing.assert_array_equal(st.u, [0.05])
    np.testing.assert_array_equal(st.du, [0.0])
    assert st.epsilon == 0.0 and np.all(np.isfinite(st.y_pred)) and np.all(st.u_pred == 0.05)
    # The next feasible problem is solved again (not poisoned by the failed iterate): with
    # full-state feedback, feasible -> infeasible -> feasible; the answer after the
    # infeasible step equals a fresh controller's on the same state, for every backend.
    with pytest.warns(UserWarning, match="hard output bound"):
        fs_cfg = cfg.replace(estimator="full_state")
    states = [np.array([0.1, 0.0, 0.0, 5.0]), np.array([0.6, 0.0, 0.0, 5.0]), np.array([0.05, 0.1, 0.0, 5.0])]
    r = np.array([10.0, 0.0])
    for backend in ("daqp", "osqp", "dense"):
        c = MPC(MODEL, fs_cfg, backend=backend)
        c.reset(u_prev=np.array([0.05]))
        sts = [c.step(ctrl.model.C @ x, r, x_meas=x) for x in states]
        assert [s.status for s in sts] == [QPStatus.SOLVED, QPStatus.INFEASIBLE, QPStatus.SOLVED] or \
            (backend == "osqp" and sts[1].status is QPStatus.INFEASIBLE and all(s.status.ok for s in sts[::2]))
        assert sts[1].held and sts[1].u[0] == sts[0].u[0] and math.isnan(sts[1].kkt_residual)
        fresh = MPC(MODEL, fs_cfg, backend="dense")
        fresh.reset(u_prev=sts[1].u)
        assert abs(fresh.step(ctrl.model.C @ states[2], r, x_meas=states[2]).u[0] - sts[2].u[0]) < 1e-9
    # The Kalman controller, after its infeasible step, on the next feasible problem.
    st2 = ctrl.step(np.array([0.0, 0.0]), np.zeros((cfg.p, 2)))
    ctrl.reset(u_prev=np.array([0.05]), x0=np.zeros(4))
    st3 = ctrl.step(np.zeros(2), np.zeros((cfg.p, 2)))
    assert st3.status is QPStatus.SOLVED and not st3.held
    assert st2.status in (QPStatus.SOLVED, QPStatus.INFEASIBLE)


def test_non_finite_inputs_are_named_errors_and_change_nothing() -> None:
    r = np.array([10.0, 0.0])
    for C in (MPC, AnalyticMPC):
        ctrl = C(MODEL, CFGS["constrained"])
        ctrl.reset(u_prev=np.array([0.02]), x0=np.zeros(4))
        prior = ctrl.x_prior
        with pytest.raises(ValueError, match="y_meas: must be finite"):
            ctrl.step(np.array([np.nan, 0.0]), r)
        with pytest.raises(ValueError, match="r_preview: must be finite"):
            ctrl.step(np.zeros(2), np.array([np.inf, 0.0]))
        np.testing.assert_array_equal(ctrl.x_prior, prior)
        assert ctrl.u_prev[0] == 0.02
        st = ctrl.step(np.zeros(2), r)
        assert st.status.ok and np.isfinite(st.u[0])
    fs = MPC(MODEL, CFGS["constrained"].replace(estimator="full_state"))
    fs.reset(u_prev=np.array([0.02]))
    with pytest.raises(ValueError, match="x_meas: must be finite"):
        fs.step(np.zeros(2), r, x_meas=np.array([np.nan, 0.0, 0.0, 1.0]))
    mv = MPC(paper_model(measured_disturbance=True), CFGS["constrained"])
    with pytest.raises(ValueError, match="v_preview: must be finite"):
        mv.step(np.zeros(2), r, np.array([np.nan]))


# ---------------------------------------------------------------------------- options
def test_full_state_feedback_uses_the_measured_state() -> None:
    cfg = CFGS["constrained"].replace(estimator="full_state")
    ctrl = MPC(MODEL, cfg)
    res = simulate_linear(ctrl, 30.0, step10(), full_state=True)
    for k, st in enumerate(res.steps):
        np.testing.assert_array_equal(st.x_est, res.x[k])
        assert st.d_est.shape == (0,)
    assert abs(res.output(MODEL, "z")[-1] - 10.0) < 0.01
    with pytest.raises(ValueError, match="x_meas"):
        ctrl.step(np.zeros(2), np.zeros((50, 2)))


def test_measured_disturbance_feedforward_reduces_the_depth_error() -> None:
    """A measured vertical water velocity (v enters dz/dt) is compensated when known."""
    model_v = paper_model(measured_disturbance=True)
    # the sensor-matched filter (controller.toml's tuned alternative): the test is about
    # the feedforward, not the toolbox's unit-noise filter
    cfg = CFGS["unconstrained"].replace(disturbance_preview=True, kalman_measurement_std=(0.05, 0.01),
                                        kalman_disturbance_std=(0.01, 0.001), kalman_input_noise_std=0.01)
    def gust(t):
        return np.where((t > 5.0) & (t < 15.0), 0.3, 0.0)[:, None]   # m/s, down
    hold = depth_step_reference(2, 0.0, 10.0, 10.0)
    err = {}
    for known in (True, False):
        res = simulate_linear(AnalyticMPC(model_v, cfg), 30.0, hold, x0=[0, 0, 0, 10.0],
                              v=gust, v_known=known)
        err[known] = np.max(np.abs(res.output(model_v, "z") - 10.0))
    assert err[True] < 0.7 * err[False]


def test_reset_refuses_inputs_that_would_lock_or_poison_the_controller() -> None:
    ctrl = MPC(MODEL, CFGS["constrained"])
    with pytest.raises(ValueError, match="u_prev"):
        ctrl.reset(u_prev=np.array([0.7]))  # outside the hard |delta| <= 0.4: every QP infeasible
    with pytest.raises(ValueError, match="u_prev"):
        ctrl.reset(u_prev=np.array([np.nan]))
    with pytest.raises(ValueError, match="x0"):
        ctrl.reset(x0=np.array([np.nan, 0.0, 0.0, 0.0]))
    ctrl.reset(u_prev=np.array([0.7 * 0.4]))  # inside: fine
    ctrl.reset(u_prev=np.array([0.45]))  # 0.05 outside, within one hard move (0.5 rad/s x 0.2 s): recoverable


def test_step_rejects_wrongly_shaped_or_meaningless_arrays() -> None:
    ctrl = MPC(MODEL, CFGS["constrained"])
    ctrl.reset()
    p = CFGS["constrained"].p
    y, r = np.zeros(2), np.zeros((p, 2))
    with pytest.raises(ValueError, match="y_meas: expected shape"):
        ctrl.step(np.array(3.0), r)
    with pytest.raises(ValueError, match="y_meas: expected an array of numbers"):
        ctrl.step(["a", 1.0], r)
    with pytest.raises(ValueError, match="r_preview"):
        ctrl.step(y, np.full(p, 20.0))                    # a depth-only 1-D preview
    with pytest.raises(ValueError, match="r_preview"):
        ctrl.step(y, np.zeros((p, 2, 1)))                 # 3-D
    with pytest.raises(ValueError, match="r_preview"):
        ctrl.step(y, np.zeros((0, 2)))                    # no rows
    with pytest.raises(ValueError, match="x_meas: expected shape"):
        ctrl.step(y, r, x_meas=np.zeros(3))
    with pytest.raises(ValueError, match="v_preview: the model has no measured-disturbance input"):
        ctrl.step(y, r, v_preview=np.zeros((p + 1, 1)))
    mv = MPC(paper_model(measured_disturbance=True), CFGS["constrained"].replace(disturbance_preview=True))
    with pytest.raises(ValueError, match="v_preview: expected"):
        mv.step(y, r, v_preview=np.zeros((p + 1, 2)))     # wrong width
    with pytest.raises(ValueError, match="v_preview: expected"):
        mv.step(y, r, v_preview=np.zeros((2, p + 1, 1)))
    assert mv.step(y, r, v_preview=np.zeros((3, 1))).status.ok   # fewer rows: last held
    with pytest.raises(ValueError, match="backend"):
        MPC(MODEL, CFGS["constrained"], backend="cplex")


@pytest.mark.parametrize("backend,step_core", [("daqp", "python"), ("osqp", "compiled")])
def test_a_wrong_answer_from_the_primary_solver_goes_to_the_exact_solver(backend: str, step_core: str) -> None:
    """A solver that claims SOLVED with a wrong (or NaN) answer is caught by the KKT check:
    the exact solver answers instead, and the step says so. (The Python backend object is
    replaced: the Python step's daqp, the compiled step's osqp; the compiled step's own DAQP
    is the next test's.)"""
    cfg = CFGS["constrained"]
    ref_ctrl, ctrl = MPC(MODEL, cfg), MPC(MODEL, cfg, backend=backend, step_core=step_core)
    y, r = np.array([0.0, 0.0]), np.array([30.0, 0.0])
    good = ref_ctrl.step(y, r)
    real = ctrl._primary.solve
    for bad_x in (np.full(ctrl.qp.nz, np.nan), np.zeros(ctrl.qp.nz)):
        ctrl.reset()
        ctrl._primary.solve = lambda g, l, u, x=bad_x: QPSolution(
            x, np.zeros(ctrl.qp.nc), Outcome.SOLVED, 1, 1, 0.0)
        st = ctrl.step(y, r)
        assert st.status is QPStatus.SOLVED_EXACT_FALLBACK and not st.held
        assert st.kkt_residual <= mpc.KKT_TOL
        assert abs(st.u[0] - good.u[0]) < 1e-9
    ctrl._primary.solve = real
    assert ctrl.step(y, r).status is QPStatus.SOLVED


@pytest.mark.parametrize("step_core", ["python", "compiled"])
def test_daqp_stopping_short_goes_to_the_exact_solver(step_core: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """DAQP stopped by its iteration limit (exit flag -4) on a QP that needs more iterations:
    the dense solve answers, SOLVED_EXACT_FALLBACK with DAQP's flag and iterations, equal to
    the dense backend's step."""
    cfg = CFGS["constrained"]
    y, r = np.array([0.0, 0.0]), np.array([30.0, 0.0])
    dense = MPC(MODEL, cfg, backend="dense").step(y, r)
    monkeypatch.setattr(DAQPBackend, "iter_limit", 1)
    short = MPC(MODEL, cfg, step_core=step_core)
    st = short.step(y, r)
    assert st.status is QPStatus.SOLVED_EXACT_FALLBACK and not st.held
    assert st.solver_status == -4 and st.iterations >= 1 and st.kkt_residual <= mpc.KKT_TOL
    assert abs(st.u[0] - dense.u[0]) < 1e-12


def test_osqp_failure_falls_back_to_the_exact_solver() -> None:
    """From a plane start at 0.35 rad (inside the bounds, but far from where the soft pitch
    bound lets it stay) ADMM stalls; the exact solver takes over, so the closed loop equals
    the dense backend's and never holds."""
    cfg = CFGS["constrained"]
    x0 = np.array([0.0, 0.0, 0.0, 20.0])
    runs = {}
    for backend in ("osqp", "dense"):
        ctrl = MPC(MODEL, cfg, backend=backend)
        ctrl.reset(u_prev=np.array([0.35]), x0=x0)
        m, x, us, statuses = ctrl.model, x0.copy(), [], []
        r = np.zeros((cfg.p, 2))
        r[:, 0] = 20.0
        for _ in range(15):
            st = ctrl.step(m.C @ x, r)
            us.append(st.u[0])
            statuses.append(st.status)
            x = m.Ad @ x + m.Bd @ st.u
        runs[backend] = (np.array(us), statuses)
    us_o, st_o = runs["osqp"]
    assert QPStatus.SOLVED_EXACT_FALLBACK in st_o and all(s.ok for s in st_o)
    assert np.allclose(us_o, runs["dense"][0], atol=1e-7)


# ---------------------------------------------------------------------------- MATLAB semantics
def test_slack_weight_rule_paper_or_matlab() -> None:
    cfg = CFGS["constrained"]
    assert cfg.slack_weight == "paper" and cfg.resolved_rho_eps() == pytest.approx(1e5 * 200.0)
    assert cfg.replace(slack_weight="matlab").resolved_rho_eps() == 1e5
    assert cfg.replace(slack_weight="matlab", rho_eps=3.0).resolved_rho_eps() == 3.0
    with pytest.raises(ValueError, match="slack_weight"):
        cfg.replace(slack_weight="toolbox")
    # The rule matters where a soft bound is relaxed: a start pitched beyond it.
    x = np.array([0.5, 0.0, 0.0, 0.0])
    u = {}
    for rule in ("paper", "matlab"):
        c = MPC(MODEL, cfg.replace(slack_weight=rule))
        c.reset(u_prev=np.zeros(1), x0=x)
        st = c.step(MODEL.C @ x, np.zeros(2))
        u[rule] = (st.u[0], st.epsilon)
    assert u["matlab"][1] > u["paper"][1] > 0          # a cheaper slack is relaxed more
    assert abs(u["matlab"][0] - u["paper"][0]) > 1e-3


def test_reference_is_held_at_r_k_without_preview_and_looked_ahead_with_it() -> None:
    """MATLAB semantics: without look-ahead the MPC sees a reference step when it happens
    (r(k) held), with look-ahead it moves before it."""
    ref = depth_step_reference(2, 2.0, 0.0, 10.0)        # step at t = 2 s = sample 10
    k_step = 10
    for preview, first_move in ((False, k_step), (True, None)):
        cfg = CFGS["unconstrained"].replace(reference_preview=preview)
        res = simulate_linear(AnalyticMPC(MODEL, cfg), 4.0, ref)
        moving = np.flatnonzero(np.abs(res.u[:, 0]) > 1e-12)
        if first_move is None:
            assert moving[0] < k_step                        # look-ahead: moves early
        else:
            assert moving[0] == first_move                   # r(k) held: at the step, not before


# ---------------------------------------------------------------------------- lean step
def _direct_plan(ctrl: MPC, st) -> tuple[np.ndarray, np.ndarray]:
    """y_pred written out here from the model (x(k+1) = Aa x + Ba u, y = Ca x) from the
    step's own estimate and its planned inputs, which move only at the block starts."""
    est = ctrl.estimator
    starts = np.concatenate([[0], np.cumsum(ctrl.config.blocks)[:-1]]).astype(int)
    U = st.u_pred
    moves = np.diff(np.vstack([st.u - st.du, U]), axis=0)
    assert np.allclose(np.delete(moves, starts, axis=0), 0.0, atol=1e-15)
    x, Y = np.concatenate([st.x_est, st.d_est]), []
    for i in range(ctrl.p):
        x = est.Aa @ x + est.Ba @ U[i]
        Y.append(est.Ca @ x)
    return np.array(Y), U


@pytest.mark.parametrize("cfg", [CFGS["constrained"], AGGRESSIVE], ids=["controller.toml", "aggressive"])
def test_the_unconstrained_certificate_answers_exactly_what_daqp_and_dense_answer(cfg) -> None:
    """Step 4a: where the unconstrained minimiser is feasible the step answers without a
    solver call (iterations 0, code 0, no active row) and its first move equals DAQP's and
    the dense reference's on the same QP to 1e-12. Step 4a': where the last answer's active
    set is this QP's, it answers without a solver call too (iterations 0, active rows), its
    first move equal to a cold DAQP's and the dense reference's to 1e-12. Elsewhere DAQP runs.
    All three kinds occur in a 30 m step, and the plan each record computes lazily equals the
    model's own prediction."""
    ctrl = MPC(MODEL, cfg)
    ref = depth_step_reference(2, 0.0, 0.0, 30.0)
    res = simulate_linear(ctrl, 40.0, ref)
    kinds = {"certificate": 0, "warm": 0, "solver": 0}
    daqp_ref = make_backend("daqp", ctrl.qp.H, ctrl.qp.A, cfg)
    replay = MPC(MODEL, cfg)
    replay.reset(x0=res.x[0])
    for k, _st in enumerate(res.steps):
        st2 = replay.step(res.y[k], res.r[k])
        _, g, l, u = replay.last_qp()
        no_solver = st2.iterations == 0 and st2.solver_status == 0
        warm = no_solver and (st2.n_active > 0 or st2.epsilon > 0.0)
        certified = no_solver and not warm
        kinds["warm" if warm else "certificate" if certified else "solver"] += 1
        if warm:
            daqp_ref.reset()
            x = daqp_ref.solve(g, l, u).x
            d = solve_qp_dense(ctrl.qp.H, g, ctrl.qp.A, l, u).x
            assert abs(st2.du[0] - x[0]) <= 1e-12 and abs(st2.du[0] - d[0]) <= 1e-12
            continue
        # certified exactly when the unconstrained minimiser meets every row (computed here
        # from (H, g, A, l, u), not from the controller's fused certificate rows)
        nm = ctrl.qp.n_moves
        z0 = np.zeros(ctrl.qp.nz)
        z0[:nm] = -np.linalg.solve(ctrl.qp.H[:nm, :nm], g[:nm])
        Az = ctrl.qp.A @ z0
        violation = max(np.max(Az - u), np.max((l - Az)[:-1]))    # the last row: eps >= 0, eps = 0
        assert violation <= 1e-12 if certified else violation > -1e-12
        assert st2.status is QPStatus.SOLVED and st2.kkt_residual <= mpc.KKT_TOL
        if certified:
            assert st2.n_active == 0 and st2.epsilon == 0.0
            daqp_ref.reset()
            x = daqp_ref.solve(g, l, u).x
            d = solve_qp_dense(ctrl.qp.H, g, ctrl.qp.A, l, u).x
            assert abs(st2.du[0] - x[0]) <= 1e-12 and abs(st2.du[0] - d[0]) <= 1e-12
        if k % 25 == 0:
            Y, U = _direct_plan(replay, st2)
            assert np.allclose(st2.y_pred, Y, atol=1e-9) and np.array_equal(st2.u_pred, U)
    assert kinds["certificate"] > 20 and kinds["warm"] > 20 and kinds["solver"] > 5, kinds


def test_a_step_record_is_immutable_pickles_and_keeps_its_values() -> None:
    """The lean record: fields read back as ControlStep's, a later step does not change an
    earlier record, assignment is refused, and it pickles to an equal ControlStep."""
    ctrl = MPC(MODEL, CFGS["constrained"])
    y, r = np.array([0.0, 0.0]), np.array([30.0, 0.0])
    st = ctrl.step(y, r)
    snap = {f.name: np.array(getattr(st, f.name), copy=True) if isinstance(getattr(st, f.name), np.ndarray)
            else getattr(st, f.name) for f in dataclasses.fields(ControlStep)}
    for _ in range(5):
        ctrl.step(y + 0.1, r)
    for name, v in snap.items():
        got = getattr(st, name)
        assert (np.array_equal(got, v) if isinstance(v, np.ndarray) else got == v), name
    assert isinstance(st, ControlStep) and st.u.shape == (1,) and st.y_pred.shape == (ctrl.p, 2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        st.epsilon = 1.0
    back = pickle.loads(pickle.dumps(st))
    assert type(back) is ControlStep
    for name, v in snap.items():
        got = getattr(back, name)
        assert (np.array_equal(got, v) if isinstance(v, np.ndarray) else got == v), name
