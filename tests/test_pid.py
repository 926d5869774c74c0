"""The cascaded PID baseline against closed-form facts of eq. 13 and its own limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvsim.sim.closed_loop import run_closed_loop
from auvsim.sim.factories import build_controller, paper_plant
from auvsim.results.metrics import Bounds, run_metrics
from auvsim.config.scenario import scenario_from_mapping
from auvsim.paths import CONTROLLER_TOML
from mpc import MPCConfig, load_controller_configs, paper_model
from mpc.model import PAPER_A, PAPER_B
from mpc.pid import CascadedPID, PIDConfig
from mpc.schema import ConfigError
from mpc.types import QPStatus

#: The plane limits the PID shares with the constrained MPC (their one source).
LIMITS = load_controller_configs(str(CONTROLLER_TOML))["constrained"]


def _scenario(duration_s: float = 120.0, step_to: float = 20.0, noise: float = 0.0, current_down: float = 0.0,
              pid: dict | None = None):
    return scenario_from_mapping({
        "run": {"duration_s": duration_s},
        "reference": {"initial_depth_m": 10.0, "steps": [[10.0, step_to]]},
        "plant": {"kind": "paper"},
        "disturbance": {"current_ned_mps": [0.0, 0.0, current_down]},
        "sensors": {"depth": {"noise_std": noise}},
        "controller": {"kind": "pid", "pid": pid or {}},
    }, source="test_pid")


def _fly(scenario, config: PIDConfig | None = None, seed: int = 0):
    ctrl = CascadedPID(paper_model(), config or PIDConfig(), plane_limits=LIMITS)
    return run_closed_loop(scenario, paper_plant(), ctrl, seed=seed), ctrl


def test_step_10m_on_eq13_is_well_damped_within_limits() -> None:
    """The documented tuning: 10 m step with 0.05 m depth noise, damped, within the limits."""
    result, ctrl = _fly(_scenario(duration_s=100.0, noise=0.05))
    cfg = ctrl.config
    m = run_metrics(result, Bounds(cfg.delta_limit_rad, cfg.delta_rate_limit_rad_s, 0.35))
    assert m["overshoot_m"] < 0.2  # under 2 % of the step
    assert m["settling_time_s"][0] is not None and m["settling_time_s"][0] < 20.0
    assert m["max_abs_delta_rad"] <= 0.4
    assert m["max_abs_theta_rad"] <= 0.35
    assert sum(m["constraint_violations"].values()) == 0
    # Well damped: after the first crossing of the target the error changes sign at most
    # twice before it is inside the noise (no sustained oscillation).
    e = result.signals["depth_m"] - result.signals["reference_depth_m"]
    t = result.signals["t"]
    after = e[(t > 10.0) & (np.abs(e) > 0.05)]
    assert np.count_nonzero(np.diff(np.sign(after)) != 0) <= 2


def test_deeper_reference_gives_nose_down_first() -> None:
    """dz/dt = -U theta + w: to go deeper the nose goes down; positive delta pitches up, so
    the first plane command is negative and pitch leaves zero downwards."""
    result, _ = _fly(_scenario(duration_s=20.0))
    s = result.signals
    t = s["t"]
    # The step is at t = 10 s; the runner previews r(k+1), so the PID sees it one sample early.
    k0 = int(np.flatnonzero(t >= 10.0 - 1e-9)[0]) - 1
    assert np.all(s["delta_cmd_rad"][:k0] == 0.0)  # level, on target: no command
    first = s["delta_cmd_rad"][k0:][np.abs(s["delta_cmd_rad"][k0:]) > 1e-12][0]
    assert first < 0.0
    theta = s["pitch_rad"][k0:]
    moved = theta[np.abs(theta) > 1e-6]
    assert moved[0] < 0.0
    assert s["depth_m"][-1] > 15.0  # and it does go deeper


def _equilibrium_offset(cfg: PIDConfig, v_down: float) -> float:
    """Closed-form steady depth error z - r of the P-only cascade on eq. 13 under a
    constant vertical current (theta_c = -kp_depth e, delta = kp_pitch (theta_c - theta),
    q = 0 at rest). Unknowns [theta, w, e]; z-row: -U theta + w + v = 0."""
    A, B = np.array(PAPER_A), np.array(PAPER_B)
    kz, kt = cfg.kp_depth, cfg.kp_pitch
    # delta = kt (-kz e_rz - theta) with e_rz = r - z = -e  =>  delta = kt (kz e - theta)
    M = np.array([
        [A[1, 0] - B[1] * kt, A[1, 1], B[1] * kt * kz],
        [A[2, 0] - B[2] * kt, A[2, 1], B[2] * kt * kz],
        [A[3, 0], A[3, 1], 0.0],
    ])
    rhs = np.array([0.0, 0.0, -v_down])
    theta, w, e = np.linalg.solve(M, rhs)
    return float(e)


def test_proportional_offset_matches_closed_form_and_integrator_removes_it() -> None:
    """A constant 0.1 m/s downwelling: P-only leaves the offset the equilibrium equations
    give; the depth integrator brings the error to zero (eq. 13 is type 1 in depth but the
    current enters as a constant depth-rate disturbance)."""
    v = 0.1
    p_only = PIDConfig(ki_depth=0.0)
    result, _ = _fly(_scenario(duration_s=200.0, current_down=v), p_only)
    e = result.signals["depth_m"] - result.signals["reference_depth_m"]
    expected = _equilibrium_offset(p_only, v)
    assert abs(expected) > 0.05  # a real offset, not a trivially small one
    assert e[-1] == pytest.approx(expected, rel=1e-3, abs=1e-5)

    result_i, _ = _fly(_scenario(duration_s=400.0, current_down=v))
    e_i = result_i.signals["depth_m"] - result_i.signals["reference_depth_m"]
    assert abs(e_i[-1]) < 1e-3
    assert np.max(np.abs(e_i[-50:])) < 2e-3


def test_limits_never_exceeded_under_random_measurements() -> None:
    """Whatever it is fed, the command respects |delta|, the rate limit and |theta_c|."""
    rng = np.random.default_rng(3)
    cfg = PIDConfig(kp_depth=1.0, ki_depth=0.1, kd_depth=0.5, kp_pitch=5.0, ki_pitch=1.0, kd_pitch=2.0,
                    integrator_band_m=math.inf)
    ctrl = CascadedPID(paper_model(), cfg, plane_limits=LIMITS)
    cfg = ctrl.config                       # with the limits filled in
    ctrl.reset(u_prev=np.array([0.0]))
    u_prev = 0.0
    for _k in range(3000):
        y = np.array([rng.normal(20.0, 30.0), rng.normal(0.0, 0.5)])
        r = np.array([[rng.uniform(0.0, 100.0), 0.0]])
        step = ctrl.step(y, r)
        u = float(step.u[0])
        assert abs(u) <= cfg.delta_limit_rad + 1e-12
        assert abs(u - u_prev) <= cfg.delta_rate_limit_rad_s * cfg.Ts + 1e-12
        assert abs(ctrl.pitch_command) <= cfg.pitch_limit_rad + 1e-12
        assert float(step.du[0]) == pytest.approx(u - u_prev, abs=1e-15)
        u_prev = u


def test_anti_windup_keeps_integrators_bounded_and_recovers_at_once() -> None:
    """A depth error held for 1000 s with the pitch command saturated: the integral term
    stays within the pitch limit and the command leaves saturation one sample after the
    error changes sign (a wound-up integrator would hold it for ~ I / error samples)."""
    cfg = PIDConfig(ki_depth=0.02, integrator_band_m=math.inf)
    ctrl = CascadedPID(paper_model(), cfg, plane_limits=LIMITS)
    ctrl.reset()
    r = np.array([[20.0, 0.0]])
    for _ in range(int(1000 / cfg.Ts)):
        ctrl.step(np.array([17.0, 0.0]), r)  # 3 m too shallow: theta_c pinned at -limit
        assert abs(cfg.ki_depth * ctrl.integrator_states[0]) <= cfg.pitch_limit_rad + 1e-12
    assert ctrl.pitch_command == pytest.approx(-cfg.pitch_limit_rad)
    ctrl.step(np.array([23.0, 0.0]), r)  # now 3 m too deep
    assert ctrl.pitch_command > 0.0  # nose up at once


def test_integrator_band_freezes_depth_integrator_far_from_target() -> None:
    cfg = PIDConfig(integrator_band_m=1.0)
    ctrl = CascadedPID(paper_model(), cfg, plane_limits=LIMITS)
    r = np.array([[20.0, 0.0]])
    for _ in range(100):
        ctrl.step(np.array([15.0, 0.0]), r)
    assert ctrl.integrator_states[0] == 0.0
    for _ in range(10):
        ctrl.step(np.array([19.5, 0.0]), r)
    assert ctrl.integrator_states[0] == pytest.approx(10 * 0.5 * cfg.Ts)


def test_control_step_record_follows_the_interface() -> None:
    model = paper_model()
    ctrl = CascadedPID(model, plane_limits=LIMITS)
    step = ctrl.step(np.array([10.0, 0.0]), np.array([[12.0, 0.0]]))
    assert ctrl.config.p == 1 and ctrl.Ts == ctrl.config.Ts
    assert step.status is QPStatus.UNCONSTRAINED and step.epsilon == 0.0 and step.iterations == 0
    assert step.y_pred.shape == (1, model.ny) and np.all(np.isnan(step.y_pred))
    assert step.x_est.shape == (model.nx,) and np.all(np.isnan(step.x_est))
    assert step.d_est.shape == (0,)
    assert step.innovation.shape == (model.ny,) and np.all(step.innovation == 0.0)
    assert step.u.shape == (1,) and step.u_pred.shape == (1, 1)
    # Output order is read from the model, not assumed.
    swapped = CascadedPID(paper_model(outputs=("theta", "z")), plane_limits=LIMITS)
    ctrl.reset()
    a = ctrl.step(np.array([10.0, 0.01]), np.array([[12.0, 0.0]]))
    b = swapped.step(np.array([0.01, 10.0]), np.array([[0.0, 12.0]]))
    assert a.u[0] == b.u[0]


def test_non_finite_measurement_holds_the_last_input() -> None:
    ctrl = CascadedPID(paper_model(), plane_limits=LIMITS)
    r = np.array([[20.0, 0.0]])
    u1 = ctrl.step(np.array([10.0, 0.0]), r).u[0]
    held = ctrl.step(np.array([np.nan, 0.0]), r)
    assert held.status is QPStatus.FALLBACK_HOLD and held.held and held.u[0] == u1


def test_reset_restores_a_fresh_controller() -> None:
    scenario = _scenario(duration_s=40.0, noise=0.05)
    ctrl = CascadedPID(paper_model(), plane_limits=LIMITS)
    a = run_closed_loop(scenario, paper_plant(), ctrl, seed=4)
    b = run_closed_loop(scenario, paper_plant(), ctrl, seed=4)  # the runner resets it
    np.testing.assert_array_equal(a.signals["delta_cmd_rad"], b.signals["delta_cmd_rad"])


@pytest.mark.parametrize("mapping, key", [
    ({"kp_depht": 0.1}, "kp_depht"),
    ({"kp_depth": "fast"}, "kp_depth"),
    ({"kp_depth": -0.1}, "kp_depth"),
    ({"pitch_limit_rad": 0.0}, "pitch_limit_rad"),
    ({"Ts": math.nan}, "Ts"),
    ({"p": 5}, "p"),
    ({"delta_limit_rad": math.inf}, "delta_limit_rad"),
])
def test_from_mapping_errors_name_key_and_source(mapping: dict, key: str) -> None:
    with pytest.raises(ValueError) as info:
        CascadedPID.from_mapping(mapping, model=paper_model(), source="scn.toml [controller.pid]",
                                 plane_limits=LIMITS)
    assert key in str(info.value) and "scn.toml [controller.pid]" in str(info.value)


def test_from_mapping_round_trip_and_scenario_factory() -> None:
    cfg = PIDConfig(kp_depth=0.2, delta_rate_limit_rad_s=math.inf)
    again = PIDConfig.from_mapping(cfg.to_mapping())
    assert again == cfg
    ctrl = build_controller(_scenario(pid={"kp_depth": 0.07}), "pid")
    assert isinstance(ctrl, CascadedPID) and ctrl.config.kp_depth == 0.07


def test_model_without_pitch_output_is_rejected() -> None:
    with pytest.raises(ValueError, match="theta"):
        CascadedPID(paper_model(outputs=("z",)))


def test_plane_limits_come_from_the_mpc_configuration() -> None:
    """One source: unset PID limits are the constrained MPC's input bounds (controller.toml
    [constraints]); limits the PID's table sets win; no limits at all is a named error."""
    ctrl = CascadedPID(paper_model(), plane_limits=LIMITS)
    assert ctrl.config.delta_limit_rad == min(abs(LIMITS.u_min), abs(LIMITS.u_max))
    assert ctrl.config.delta_rate_limit_rad_s == min(abs(LIMITS.rate_min), abs(LIMITS.rate_max))
    own = CascadedPID(paper_model(), PIDConfig(delta_limit_rad=0.2), plane_limits=LIMITS)
    assert own.config.delta_limit_rad == 0.2 and own.config.delta_rate_limit_rad_s == ctrl.config.delta_rate_limit_rad_s
    with pytest.raises(ValueError, match="delta_limit_rad"):
        CascadedPID(paper_model())
    assert build_controller(_scenario(), "pid").config == ctrl.config


@pytest.mark.parametrize("bounds, words", [
    ({}, "u_min/u_max: the PID takes its plane limit from these bounds: expected a finite bound, got none"),
    ({"u_min": 0.0, "u_max": 0.4}, "u_min/u_max: the PID takes its plane limit min(|u_min|, |u_max|)"),
])
def test_plane_limits_the_mpc_file_cannot_give_are_named_there(bounds, words) -> None:
    """An MPC configuration without a usable plane bound: the error names that file and its
    keys (not the PID's own, which the user never wrote)."""
    mpc_cfg = MPCConfig.from_mapping({"Ts": 0.2, "p": 10, "m": 2, **bounds}, source="ctrl.toml")
    with pytest.raises(ConfigError) as err:
        PIDConfig().with_plane_limits(mpc_cfg)
    assert str(err.value).startswith("ctrl.toml: ") and words in str(err.value), str(err.value)
