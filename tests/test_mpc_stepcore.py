"""The compiled step (mpc/_stepcore.c, ``step_core="compiled"``) against the Python reference
(``step_core="python"``, mpc.controller's own code), flown side by side.

Both implementations evaluate the same maps on the same buffers; they differ only in the
order in which sums are rounded (plain C loops against numpy's BLAS), so values agree to
rounding level and everything discrete is identical. With daqp the compiled step solves with
DAQP's C code compiled into it (third_party/daqp) and the reference with the daqp package of
the same release, so that pair is checked here too:

- exactly equal: status, held, iterations, n_active, solver_status, polish_status, the
  record's type and shapes, the errors (type and message) for bad input, which steps the
  certificate answers (iterations 0, solver_status 0);
- equal to ``tol`` relative to each array's own scale (``max(1, max |reference|)``): u, du,
  epsilon, x_est, d_est, innovation, y_pred, u_pred, with ``tol = max(1e-10, 1e-15 *
  cond(H))`` for the controller's QP Hessian H. A re-ordered sum differs by ~1e-16 of its
  terms' size, and a QP's answer moves by up to cond(H) times the relative change of its
  data; the estimate and u(k-1) carry such differences into the next steps. Measured: 1e-12
  on controller.toml (cond 650, tol 1e-10), 6e-10 on the aggressive tuning (cond 3.2e7, tol
  3.2e-8). A wrong index, sign or map gives an error of the data's own size;
- the last QP's (g, l, u) on the first step after a reset (same prior, same u(k-1): only the
  estimator's and K w's rounding differ) to ``TOL_QP`` = 1e-11 of their scale (measured
  2e-13 on the aggressive tuning, whose |K| |w| reaches 4.5e3 |g|);
- OSQP (ADMM, warm-started) is not continuous in its data at the last bit: its iteration
  count, and whether its polish succeeds, change with a rounding-level change of (g, l, u)
  (both implementations are deterministic on their own). With osqp the test requires the
  same answers (to tol), holds and n_active, identical statuses except SOLVED <->
  SOLVED_EXACT_FALLBACK where OSQP's own outcome (status or polish) differs, and takes the
  iteration counts as they come;
- the KKT residual of an answer is rounding noise itself (1e-16 .. 1e-9: the aggressive
  tuning's gradients reach 1e4 against a Hessian of condition ~1e5), so two roundings of it
  differ by their own size: it is compared absolutely, within ``KKT_TOL`` (what "exact"
  means, mpc.types) of each other, NaN on the same steps (the holds). A residual computed
  from a wrong map is of the data's size (~1) and fails.

Cases: the four tunings of tests/test_mpc_exact.py on random states, inputs and previews
(certified, solver-answered and infeasible steps all occur), closed loops with each QP
backend, the analytic law, full-state feedback, a two-input model, inputs the compiled
path hands to Python (lists, float32, strided views, 2-D references, the first step after a
reset without x0), and every bad input of tests/test_mpc_controller.py.
"""

from __future__ import annotations

import dataclasses
import math
import pickle

import numpy as np
import pytest
from test_mpc_exact import TUNINGS, _random_case, _tunings

import mpc
from mpc import MPC, AnalyticMPC, ControlStep, LinearModel, QPStatus, load_controller_configs, paper_model
from mpc.simulate import depth_step_reference, simulate_linear

from auvsim.paths import CONTROLLER_TOML

CFGS = load_controller_configs(str(CONTROLLER_TOML))
TOL_QP = 1e-11
EXACT = ("status", "held", "iterations", "n_active", "solver_status", "polish_status")
ARRAYS = ("u", "du", "x_est", "d_est", "innovation", "y_pred", "u_pred")


def tol_of(ctrl) -> float:
    """The agreement expected of two roundings of ctrl's step (module docstring)."""
    return max(1e-10, 1e-15 * float(np.linalg.cond(ctrl.qp.H)))


def _close(a, b, what: str, tol: float) -> float:
    """Assert a ~ b (tol of b's scale); return the relative difference."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, (what, a.shape, b.shape)
    scale = max(1.0, float(np.max(np.abs(b), initial=0.0)))
    d = float(np.max(np.abs(a - b), initial=0.0)) / scale
    assert d <= tol, (what, d, tol, a, b)
    return d


def _osqp_outcome_differs(c: ControlStep, p: ControlStep) -> bool:
    """Both answered, and OSQP itself ended differently (so one went to the exact solver)."""
    fb = {QPStatus.SOLVED, QPStatus.SOLVED_EXACT_FALLBACK}
    return {c.status, p.status} == fb and (c.solver_status, c.polish_status) != (p.solver_status, p.polish_status)


def same_step(c: ControlStep, p: ControlStep, tol: float, osqp: bool = False) -> float:
    """Every field of the compiled record c against the reference p (module docstring; osqp:
    its outcome may differ); the largest relative difference."""
    assert type(c) is type(p) and isinstance(c, ControlStep)
    chaotic = osqp and (c.status is not p.status or c.iterations != p.iterations)
    if chaotic:
        assert c.status is p.status or _osqp_outcome_differs(c, p), (c.status, p.status)
    for f in EXACT:
        if not (chaotic and f in ("status", "iterations", "solver_status", "polish_status")):
            assert getattr(c, f) == getattr(p, f), (f, getattr(c, f), getattr(p, f))
    worst = max(_close(getattr(c, f), getattr(p, f), f, tol) for f in ARRAYS)
    worst = max(worst, _close(c.epsilon, p.epsilon, "epsilon", tol))
    if math.isnan(p.kkt_residual):
        assert math.isnan(c.kkt_residual)
    else:
        assert abs(c.kkt_residual - p.kkt_residual) <= mpc.KKT_TOL, (c.kkt_residual, p.kkt_residual)
    for f in ("epsilon", "solve_time_s", "step_time_s", "kkt_residual"):
        assert type(getattr(c, f)) is type(getattr(p, f)), f
    assert (c.solve_time_s == 0.0) == (p.solve_time_s == 0.0)    # no solver ran (timings differ)
    return worst


def _pair(cls, *args, **kw):
    return cls(*args, step_core="compiled", **kw), cls(*args, step_core="python", **kw)


def _same_qp(c: MPC, p: MPC) -> None:
    for what, a, b in zip(("H", "g", "l", "u"), c.last_qp(), p.last_qp(), strict=True):
        _close(a, b, what, TOL_QP)


def test_the_compiled_core_is_built_and_the_default() -> None:
    """CI installs the package with pip, which builds the extension: the default controller
    uses it (a missing build would silently fly the slower reference otherwise)."""
    import mpc._stepcore  # noqa: F401, PLC0415 - the check is that it imports
    assert MPC(paper_model(), CFGS["constrained"]).step_core == "compiled"
    assert AnalyticMPC(paper_model(), CFGS["unconstrained"]).step_core == "compiled"
    assert MPC(paper_model(), CFGS["constrained"], step_core="python").step_core == "python"
    with pytest.raises(ValueError, match="step_core: must be one of"):
        MPC(paper_model(), CFGS["constrained"], step_core="c")


@pytest.mark.parametrize("name", TUNINGS)
def test_random_steps_agree_with_the_reference(name: str) -> None:
    """300 random cases per tuning (state, previous input, reference and disturbance
    previews), each reset and then stepped four times with perturbed measurements (warm
    starts included): every field of every record, and the last QP, agree."""
    cfg, measured = _tunings()[name]
    model = paper_model(measured_disturbance=measured)
    comp, ref = _pair(MPC, model, cfg)
    rng = np.random.default_rng(40 + TUNINGS.index(name))
    kinds = {"certified": 0, "solver": 0, "held": 0}
    worst, tol = 0.0, tol_of(ref)
    for _ in range(300):
        x, u_prev, r, v = _random_case(rng, ref)
        for c in (comp, ref):
            c.reset(u_prev=u_prev, x0=x)
        r_in = r if cfg.reference_preview else r[0]
        for k in range(4):
            y = model.C @ x + rng.normal(0.0, 0.05, model.ny)
            sc, sp = comp.step(y, r_in, v), ref.step(y, r_in, v)
            worst = max(worst, same_step(sc, sp, tol))
            if k == 0:
                _same_qp(comp, ref)
            kinds["held" if sp.held else "certified" if sp.iterations == 0 else "solver"] += 1
    print(f"{name}: {kinds}, largest relative difference {worst:.1e} (tol {tol:.1e})")
    assert kinds["certified"] >= 20 and kinds["solver"] >= 20, kinds
    if name == "hard_output":
        assert kinds["held"] > 0


def _loop(ctrls, duration_s: float = 40.0, **kw) -> float:
    """The same closed loop flown by both implementations: every record agrees."""
    ref = kw.pop("reference", depth_step_reference(ctrls[0].ny, 0.0, 0.0, 30.0))
    runs = [simulate_linear(c, duration_s, ref, **kw) for c in ctrls]
    assert len(runs[0].steps) == len(runs[1].steps) > 0
    tol, osqp = tol_of(ctrls[1]), getattr(ctrls[1], "backend", "") == "osqp"
    return max(same_step(a, b, tol, osqp) for a, b in zip(runs[0].steps, runs[1].steps, strict=True))


@pytest.mark.parametrize("backend", ["daqp", "osqp", "dense"])
def test_closed_loops_agree_with_each_backend(backend: str) -> None:
    """The 30 m step of controller.toml's constrained tuning (bounds active on a third of
    the samples), with measurement noise, flown by each backend: osqp's exact fallback and
    polish statuses, dense's solve on every step, daqp's warm starts, all identical."""
    pair = _pair(MPC, paper_model(), CFGS["constrained"], backend=backend)
    worst = _loop(pair, x0=[0.05, 0.1, 0.0, 2.0], noise_std=[0.05, 0.01], seed=3)
    print(f"{backend}: largest relative difference {worst:.1e}")


def test_the_compiled_step_solves_daqp_qps_without_python() -> None:
    """With daqp the compiled step solves in C: the backend's Python solve is never called
    (it would raise), yet the 30 m step has solver steps (iterations > 0, DAQP's exit flag 1)
    and equals the reference's, which calls that Python solve on the same steps."""
    comp, ref = _pair(MPC, paper_model(), CFGS["constrained"], backend="daqp")
    calls = {"n": 0}
    real = ref._primary.solve

    def counted(g, l, u):
        calls["n"] += 1
        return real(g, l, u)

    def refuse(g, l, u):
        raise AssertionError("the compiled step called the Python DAQP")

    comp._primary.solve, ref._primary.solve = refuse, counted
    _loop((comp, ref))
    comp.reset()
    solved = [st for st in simulate_linear(comp, 40.0, depth_step_reference(2, 0.0, 0.0, 30.0)).steps
              if st.iterations > 0]
    assert len(solved) == calls["n"] > 0
    assert all(st.solver_status == 1 and st.status is QPStatus.SOLVED for st in solved)


@pytest.mark.parametrize("name", TUNINGS)
def test_closed_loops_agree_on_every_tuning(name: str) -> None:
    """Each tuning of test_mpc_exact in closed loop (reference and disturbance previews,
    blocking, hard output bounds), from a start that meets the bounds."""
    cfg, measured = _tunings()[name]
    model = paper_model(measured_disturbance=measured)
    kw = {"v": lambda t: 0.2 * np.sin(0.5 * t)[:, None]} if measured else {}
    _loop(_pair(MPC, model, cfg), 30.0, x0=[0.3, 0.2, 0.1, 5.0], u0=[0.1], noise_std=[0.02, 0.005], **kw)


def test_the_analytic_law_and_full_state_feedback_agree() -> None:
    """AnalyticMPC (Kalman and full state) and MPC with full-state feedback, closed loop, and
    the first step after a reset without x0 (the estimator's initialisation, in Python)."""
    model = paper_model()
    _loop(_pair(AnalyticMPC, model, CFGS["unconstrained"]), noise_std=[0.05, 0.01])
    full = CFGS["constrained"].replace(estimator="full_state")
    _loop(_pair(MPC, model, full), full_state=True, noise_std=[0.05, 0.01])
    _loop(_pair(AnalyticMPC, model, full), full_state=True)
    _loop(_pair(MPC, model, CFGS["constrained"]), reset_x0=False, x0=[0.0, 0.0, 0.0, 3.0])


def _two_input_model() -> LinearModel:
    """eq. 13 with a second, weaker actuator (a bow plane: pitch moment of the opposite sign,
    more heave force)."""
    m = paper_model()
    B = np.column_stack([m.B[:, 0], [0.0, -0.8, 6.0, 0.0]])
    return LinearModel(A=m.A, B=B, C=m.C, state_names=m.state_names, input_names=("delta_s", "delta_b"),
                       output_names=m.output_names)


def test_a_two_input_model_agrees() -> None:
    """nu = 2 (the vector clip and carry): bounds per input, random steps and a closed loop."""
    model = _two_input_model()
    cfg = CFGS["constrained"].replace(u_min=(-0.4, -0.3), u_max=(0.4, 0.3), rate_min=(-0.5, -0.2),
                                      rate_max=(0.5, 0.2), du_weights=(200.0, 100.0), kalman_input_noise_std=1.0)
    pair = _pair(MPC, model, cfg)
    _loop(pair, x0=[0.2, 0.0, 0.0, 1.0], u0=[0.1, -0.05], noise_std=[0.05, 0.01])
    _loop(_pair(AnalyticMPC, model, CFGS["unconstrained"].replace(du_weights=(200.0, 100.0))))
    rng = np.random.default_rng(11)
    for _ in range(200):
        u0 = rng.uniform(-0.25, 0.25, 2)
        x0 = [rng.uniform(-0.4, 0.4), rng.uniform(-1, 1), rng.uniform(-0.3, 0.3), rng.uniform(0, 40)]
        for c in pair:
            c.reset(u_prev=u0, x0=x0)
        y, r = model.C @ np.asarray(x0), np.array([rng.uniform(0, 60), 0.0])
        same_step(pair[0].step(y, r), pair[1].step(y, r), tol_of(pair[1]))
        _same_qp(*pair)


def _inputs(p: int):
    """Arrays the compiled path hands to Python's loader, and arrays it takes itself."""
    base = np.array([[3.0, 0.05], [3.5, 0.0]])
    return [
        ([3.0, 0.05], [30.0, 0.0]),                                  # lists
        (np.array([3.0, 0.05], np.float32), np.array([30.0, 0.0], np.float32)),
        (base[:, 0][::-1].copy(), base.T[0]),                        # a strided view
        (np.array([3.0, 0.05]), np.tile([30.0, 0.0], (3, 1))),       # 2-D: its first row
        (np.array([3.0, 0.05]), np.tile([30.0, 0.0], (p + 5, 1))),
        (np.array([3.0, 0.05]), 30.0 * np.ones((1, 2))),
        (np.array([3.0, 0.05]).reshape(2)[::1], np.array([30.0, 0.0])),
    ]


@pytest.mark.parametrize("preview", [False, True])
def test_inputs_off_the_compiled_path_give_the_same_steps(preview: bool) -> None:
    """Lists, float32, strided views, 2-D references (with and without look-ahead): the
    same records, whichever of the two loaders read them."""
    cfg = CFGS["constrained"].replace(reference_preview=preview)
    pair = _pair(MPC, paper_model(), cfg)
    for c in pair:
        c.reset(u_prev=[0.05], x0=[0.0, 0.0, 0.0, 3.0])
    for y, r in _inputs(cfg.p) * 3:
        same_step(pair[0].step(y, r), pair[1].step(y, r), tol_of(pair[1]))
        _same_qp(*pair)
    mv = _pair(MPC, paper_model(measured_disturbance=True), cfg.replace(disturbance_preview=preview))
    for v in ([0.1], np.array([0.1]), np.full((cfg.p + 1, 1), 0.1), np.full((3, 1), -0.2), None):
        same_step(mv[0].step(np.array([3.0, 0.0]), np.array([10.0, 0.0]), v),
                  mv[1].step(np.array([3.0, 0.0]), np.array([10.0, 0.0]), v), tol_of(mv[1]))


def test_which_loader_reads_the_inputs_changes_no_bit() -> None:
    """The compiled step gives the same bits whether it reads the inputs itself (float64
    arrays) or Python's loader checks them first (lists, float32, an x_meas the Kalman filter
    ignores): the runner and a hand-written loop on the same values fly the same trajectory."""
    model, cfg = paper_model(), CFGS["constrained"]
    fast, slow = MPC(model, cfg), MPC(model, cfg)
    loop = simulate_linear(MPC(model, cfg), 20.0, depth_step_reference(2, 0.0, 0.0, 30.0), noise_std=[0.05, 0.01])
    for c in (fast, slow):
        c.reset(u_prev=[0.0])                    # the first step initialises the prior (Python)
    for k in range(loop.y.shape[0]):
        a = fast.step(loop.y[k], loop.r[k])
        b = slow.step(loop.y[k].tolist(), loop.r[k].astype(np.float32).astype(np.float64).tolist(),
                      x_meas=list(loop.x[k]))
        for f in ARRAYS + ("epsilon", "kkt_residual"):
            assert np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True), (k, f)
        assert all(getattr(a, f) == getattr(b, f) for f in EXACT), k


def _bad_inputs():
    """(y, r, v, x_meas) that the controllers refuse (tests/test_mpc_controller.py's and more)."""
    y, r = np.array([1.0, 0.0]), np.array([30.0, 0.0])
    return [
        (np.array([1.0]), r, None, None), (np.zeros((1, 2)), r, None, None), ("depth", r, None, None),
        (np.array([np.nan, 0.0]), r, None, None), (np.array([np.inf, 0.0]), r, None, None),
        (y, np.array([30.0]), None, None), (y, np.zeros((2, 2, 2)), None, None), (y, np.zeros((0, 2)), None, None),
        (y, np.array([np.nan, 0.0]), None, None), (y, [[np.inf, 0.0]], None, None), (y, "deep", None, None),
        (y, r, np.zeros(1), None), (y, r, None, np.zeros(3)),
    ]


# The Python reference's estimator meets the NaN before its one finiteness test names it.
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_bad_inputs_give_the_same_errors_and_leave_the_state_alone() -> None:
    """Every refused input: the same exception, message for message, and afterwards both
    controllers go on identically (the compiled path moved nothing persistent)."""
    pair = _pair(MPC, paper_model(), CFGS["constrained"])
    for c in pair:
        c.reset(u_prev=[0.0], x0=[0.0, 0.0, 0.0, 1.0])
    good = (np.array([1.0, 0.0]), np.array([30.0, 0.0]))
    same_step(pair[0].step(*good), pair[1].step(*good), tol_of(pair[1]))
    for bad in _bad_inputs():
        errors = []
        for c in pair:
            with pytest.raises((ValueError, TypeError)) as info:
                c.step(*bad)
            errors.append((type(info.value), str(info.value)))
        assert errors[0] == errors[1], (bad, errors)
        same_step(pair[0].step(*good), pair[1].step(*good), tol_of(pair[1]))
    full = _pair(MPC, paper_model(), CFGS["constrained"].replace(estimator="full_state"))
    for x_meas in (None, np.zeros(3), np.array([np.nan, 0.0, 0.0, 0.0]), [0.0, 0.0, 0.0, "a"]):
        errors = []
        for c in full:
            with pytest.raises(ValueError) as info:
                c.step(*good, x_meas=x_meas)
            errors.append(str(info.value))
        assert errors[0] == errors[1], errors
    for u_prev, x0 in (([0.9], None), ([np.nan], None), ([0.0, 0.0], None), (None, [0.0, 1.0])):
        errors = []
        for c in pair:
            with pytest.raises(ValueError) as info:
                c.reset(u_prev=u_prev, x0=x0)
            errors.append(str(info.value))
        assert errors[0] == errors[1], errors
    with pytest.raises(RuntimeError, match="no step taken yet"):
        MPC(paper_model(), CFGS["constrained"]).last_qp()


def test_an_infeasible_step_holds_in_both_and_both_recover() -> None:
    """A hard output bound no move can meet: INFEASIBLE and held (z = 0) in both, the same
    records on the way back."""
    cfg, measured = _tunings()["hard_output"]
    model = paper_model(measured_disturbance=measured)
    pair = _pair(MPC, model, cfg)
    for c in pair:
        c.reset(u_prev=[0.0], x0=[0.6, 0.0, 0.3, 5.0])
    statuses = []
    for k in range(30):
        y = np.array([5.0, 0.6 if k < 3 else 0.1])
        sc, sp = (c.step(y, np.array([5.0, 0.0]), np.zeros(1)) for c in pair)
        same_step(sc, sp, tol_of(pair[1]))
        statuses.append(sp.status)
    assert QPStatus.INFEASIBLE in statuses and statuses[-1].ok


def test_a_compiled_record_is_a_control_step_like_the_reference() -> None:
    """Immutable, printed, pickled (as a ControlStep), plan computed on first read and kept."""
    pair = _pair(MPC, paper_model(), CFGS["constrained"])
    sc, sp = (c.step(np.array([0.0, 0.0]), np.array([30.0, 0.0])) for c in pair)
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.u = np.zeros(1)  # type: ignore[misc]
    assert sc.y_pred.base is not None and sc.y_pred.base is sc.u_pred.base   # one plan, kept
    back = pickle.loads(pickle.dumps(sc))
    assert type(back) is ControlStep
    same_step(back, pickle.loads(pickle.dumps(sp)), tol_of(pair[1]))
    sc2 = pair[0].step(np.array([0.1, 0.0]), np.array([30.0, 0.0]))
    assert sc.u[0] != sc2.u[0] and sc.u is not sc2.u        # earlier records keep their values
    assert mpc.KKT_TOL >= sc.kkt_residual
