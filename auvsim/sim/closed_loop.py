"""The closed loop: sensors -> controller (estimator + MPC) -> stern-plane command -> plant.

One runner drives every plant (:mod:`auvsim.plant.plants`) on identical scenarios. Timing: the
controller samples at its ``Ts``; the plant integrates its own physics step inside
``advance`` with the command held (zero-order hold) over each control interval. At control
sample k (time ``t_k = k Ts``)::

    s_k        = plant.state()                      true state (recorded)
    c_k        = water.sample(t_k, s_k.position)    current held over [t_k, t_k+1)
    a_k        = water.acceleration(t_k, s_k.pos.)  the water's acceleration, held likewise
    y_k        = sensors(s_k.z, s_k.theta)          measured outputs (noise, bias, delay...);
                                                    q and w are measured and recorded too
    step_k     = controller.step(y_k, r_k, v[k..k+p], x_meas=s_k.x)
                 (MATLAB semantics: without look-ahead the MPC holds the current r(k) over
                 the horizon; with ``reference_preview`` it gets r[k+1..k+p], the toolbox's
                 look-ahead; a controller whose config has no such key, the PID, gets
                 r[k+1..k+p] as before)
    plant.advance(step_k.u, Ts, c_k, a_k)

A plant that diverges (an exception from ``advance``), or any other failure within a
sample (plant state, water, sensors, controller), ends the run: the result keeps every
sample recorded up to then and carries the error naming the stage and the time, so the
caller can still write it out.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from auvsim.plant.disturbance import WaterMotion
from auvsim.plant.plants import Plant, PlantState
from auvsim.config.scenario import ReferenceSpec, Scenario, ScenarioError
from auvsim.plant.sensors import SensorSuite
from mpc.schema import whole_multiple

#: Names of the per-sample signals a run records, each an (N,) array unless noted.
SIGNALS: tuple[str, ...] = (
    "t",  # s
    "reference_depth_m",
    "depth_m",
    "pitch_rad",
    "heave_mps",  # w, relative to water
    "pitch_rate_rad_s",  # q
    "surge_mps",
    "delta_cmd_rad",
    "delta_rad",  # actual plane angle at t_k
    "delta_rate_rad_s",  # (u_k - u_{k-1}) / Ts of the command
    "depth_meas_m",
    "pitch_meas_rad",
    "pitch_rate_meas_rad_s",
    "heave_meas_mps",
    "epsilon",
    "qp_status",  # int code of the controller's status enum
    "qp_iterations",
    "solve_time_s",
    "step_wall_s",  # wall time of controller.step, s
    "n_active",  # constraint rows at their bound in the controller's QP
    "qp_polish",  # OSQP's polish status of the step (1 polished, 0 not run, -1 failed; 0 otherwise)
    "kkt_residual",  # KKT residual of the QP answer used (mpc.kkt; NaN for a hold)
    "current_down_mps",
    "v_measured_mps",
    "thrust_N",  # propulsive force on the hull (nan for plants without propulsion)
    "propeller_rpm",  # propeller shaft speed, rev/min (nan without a propeller)
)


@dataclass
class RunResult:
    """Everything a run recorded.

    ``signals[name]`` is an (N,) array for each name in :data:`SIGNALS`; ``position_ned_m``
    (N, 3), ``quat_nb_wxyz`` (N, 4); ``y_pred`` (N, p, ny) the controller's predicted outputs
    for samples k+1..k+p made at sample k; ``x_est`` (N, nx), ``d_est`` (N, nd) and
    ``innovation`` (N, ny). N is the number of control samples completed: fewer than planned
    when ``error`` is set.
    """

    scenario: Scenario
    plant_name: str
    controller_name: str
    Ts: float
    output_names: tuple[str, ...]
    status_names: dict[int, str]
    signals: dict[str, np.ndarray]
    position_ned_m: np.ndarray
    quat_nb_wxyz: np.ndarray
    y_pred: np.ndarray
    x_est: np.ndarray
    d_est: np.ndarray
    innovation: np.ndarray
    wall_time_s: float
    error: str | None = None
    #: where the run ended early: "plant" (the plant diverged while advancing) or the stage
    #: of the sample that raised ("plant state", "water", "sensors", "controller"); None if
    #: the run completed.
    error_stage: str | None = None
    traceback: str | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return int(self.signals["t"].shape[0])


def reference_depth(spec: ReferenceSpec, t: np.ndarray) -> np.ndarray:
    """Depth reference r(t), m, of the piecewise-constant schedule at times ``t`` (s)."""
    t = np.asarray(t, dtype=float)
    r = np.full(t.shape, spec.initial_depth_m)
    for t_step, depth in spec.steps:
        r[t >= t_step - 1e-9] = depth
    return r


def _status_code(status: Any) -> int:
    """A stable integer for a status enum member: its position in the enum's definition."""
    return list(type(status)).index(status)


def start_run(scenario: Scenario, plant: Plant, Ts: float, seed: int) -> tuple[SensorSuite, WaterMotion]:
    """Start a run: seeded sensors and water, and the plant at the scenario's start.

    ``seed`` feeds two independent streams (sensors, then water), so the same seed gives
    the same noise and currents whatever the plant or controller. The plant starts level
    at ``reference.initial_depth_m`` (plus the scenario's offsets), trimmed, moving with
    the water it is in (Gauss-Markov and waves included). Shared by the runner and
    :mod:`auvsim.sim.env`, so both fly exactly the same run.
    """
    sensor_rng, water_rng = np.random.default_rng(seed).spawn(2)
    try:
        sensors = SensorSuite(scenario.sensors, Ts, sensor_rng)
    except ValueError as exc:
        raise ScenarioError(f"{scenario.source}: {exc}") from None
    water = WaterMotion(scenario.disturbance, Ts, water_rng)
    p = scenario.plant
    x0 = np.array([p.initial_pitch_rad, 0.0, 0.0, scenario.reference.initial_depth_m + p.initial_depth_offset_m])
    plant.reset(x0, 0.0, current_ned_mps=water.peek(0.0, np.array([0.0, 0.0, x0[3]])))
    return sensors, water


def run_closed_loop(
    scenario: Scenario,
    plant: Plant,
    controller: Any,
    seed: int,
    on_sample: Callable[[int, RunResult], None] | None = None,
    flush_every: int = 0,
) -> RunResult:
    """Fly ``controller`` on ``plant`` through ``scenario`` for ``scenario.run.duration_s``.

    Args:
        scenario: the validated scenario (reference, disturbances, sensors, initial state).
        plant: any :class:`auvsim.plant.plants.Plant`, already built for the scenario's plant spec.
        controller: an object with the controller interface of ARCHITECTURE.md (``Ts``,
            ``model.output_names``, ``reset``, ``step``).
        seed: seeds the sensor noise and the water motion (independent streams), so two
            runs with the same seed see the same noise and currents, whatever the plant.
        on_sample: called as ``on_sample(k_end, partial_result)`` every ``flush_every``
            samples and at the end (for live streaming); ``partial_result`` holds the arrays
            up to sample ``k_end`` (exclusive).
        flush_every: see ``on_sample``; 0 calls it only at the end.

    Returns:
        A :class:`RunResult`; ``error`` is set if the plant diverged or a sample failed.
    """
    Ts = float(controller.Ts)
    N = whole_multiple(scenario.run.duration_s, Ts)
    if N is None:
        raise ScenarioError(
            f"{scenario.source}: key 'run.duration_s' = {scenario.run.duration_s} is not a whole number "
            f"of control samples Ts = {Ts}"
        )
    output_names = tuple(controller.model.output_names)
    ny = len(output_names)
    p = int(controller.config.p)
    preview = getattr(controller.config, "reference_preview", True)

    # Reference for every sample the preview can reach.
    t_all = np.arange(N + p + 1) * Ts
    r_depth = reference_depth(scenario.reference, t_all)
    r_out = np.zeros((N + p + 1, ny))
    if "z" in output_names:
        r_out[:, output_names.index("z")] = r_depth
    idx_z = output_names.index("z") if "z" in output_names else None
    idx_theta = output_names.index("theta") if "theta" in output_names else None

    sig = {name: np.full(N, np.nan) for name in SIGNALS}
    pos = np.full((N, 3), np.nan)
    quat = np.full((N, 4), np.nan)
    y_pred = np.full((N, p, ny), np.nan)
    nx = len(controller.model.state_names) if controller.model.state_names else controller.model.A.shape[0]
    x_est = np.full((N, nx), np.nan)
    d_est_list: list[np.ndarray] = []
    innov = np.full((N, ny), np.nan)
    status_names: dict[int, str] = {}
    status_codes: dict[Any, int] = {}

    sensors, water = start_run(scenario, plant, Ts, seed)
    s0 = plant.state()
    controller.reset(u_prev=np.array([s0.delta]))

    measured_v = scenario.disturbance.measured
    nv = controller.model.Bv.shape[1] if getattr(controller.model, "Bv", None) is not None else 0

    # The controller's own prediction model (augmented with its disturbance states when it
    # has an estimator that adds them), for replaying its predictions in the metrics.
    est = getattr(controller, "estimator", None)
    if est is not None and hasattr(est, "Aa"):
        controller_model = {"Ad": est.Aa, "Bd": est.Ba, "C": est.Ca, "Bvd": est.Bva}
    else:
        model = controller.model
        if getattr(model, "Ad", None) is None or getattr(model, "Ts", None) != Ts:
            model = model.discretize(Ts)
        controller_model = {"Ad": np.asarray(model.Ad), "Bd": np.asarray(model.Bd), "C": np.asarray(model.C),
                            "Bvd": np.asarray(model.Bvd) if model.Bvd is not None else np.zeros((nx, 0))}

    error_stage: str | None = None
    error_tb: str | None = None

    def partial(k_end: int, error: str | None, wall: float) -> RunResult:
        d_est = np.array(d_est_list[:k_end]) if d_est_list else np.zeros((k_end, 0))
        return RunResult(
            scenario=scenario,
            plant_name=plant.name,
            controller_name=type(controller).__name__,
            Ts=Ts,
            output_names=output_names,
            status_names=dict(status_names),
            signals={k: v[:k_end] for k, v in sig.items()},
            position_ned_m=pos[:k_end],
            quat_nb_wxyz=quat[:k_end],
            y_pred=y_pred[:k_end],
            x_est=x_est[:k_end],
            d_est=d_est,
            innovation=innov[:k_end],
            wall_time_s=wall,
            error=error,
            error_stage=error_stage if error else None,
            traceback=error_tb if error else None,
            extras={"controller_model": controller_model},
        )

    u_prev = float(s0.delta)
    y = np.zeros(ny)
    error: str | None = None
    wall0 = time.perf_counter()
    k = 0
    for k in range(N):
        t_k = k * Ts
        stage = "plant state"
        try:
            s: PlantState = plant.state()
            stage = "water"
            current = water.sample(t_k, s.position_ned_m)
            accel = water.acceleration(t_k, s.position_ned_m)
            stage = "sensors"
            z_meas, theta_meas, q_meas, w_meas = sensors.measure(s.z, s.theta, s.q, s.w)
            if idx_z is not None:
                y[idx_z] = z_meas
            if idx_theta is not None:
                y[idx_theta] = theta_meas
            v_preview = None
            if nv:
                v_now = current[2] if measured_v else 0.0
                v_preview = np.full((p + 1, nv), v_now)
            stage = "controller"
            c0 = time.perf_counter()
            r_k = r_out[k + 1 : k + 1 + p] if preview else r_out[k]
            step = controller.step(y, r_k, v_preview, x_meas=s.x)
            step_wall = time.perf_counter() - c0
            u = float(step.u[0])

            sig["t"][k] = t_k
            sig["reference_depth_m"][k] = r_depth[k]
            sig["depth_m"][k] = s.z
            sig["pitch_rad"][k] = s.theta
            sig["heave_mps"][k] = s.w
            sig["pitch_rate_rad_s"][k] = s.q
            sig["surge_mps"][k] = s.u
            sig["delta_cmd_rad"][k] = u
            sig["delta_rad"][k] = s.delta
            sig["delta_rate_rad_s"][k] = (u - u_prev) / Ts
            sig["depth_meas_m"][k] = z_meas
            sig["pitch_meas_rad"][k] = theta_meas
            sig["pitch_rate_meas_rad_s"][k] = q_meas
            sig["heave_meas_mps"][k] = w_meas
            sig["epsilon"][k] = step.epsilon
            code = status_codes.get(step.status)
            if code is None:
                code = status_codes[step.status] = _status_code(step.status)
                status_names[code] = getattr(step.status, "name", str(step.status))
            sig["qp_status"][k] = code
            sig["qp_iterations"][k] = step.iterations
            sig["solve_time_s"][k] = step.solve_time_s
            sig["step_wall_s"][k] = step_wall
            sig["n_active"][k] = getattr(step, "n_active", 0)
            sig["qp_polish"][k] = getattr(step, "polish_status", 0)
            sig["kkt_residual"][k] = getattr(step, "kkt_residual", 0.0)
            sig["current_down_mps"][k] = current[2]
            sig["v_measured_mps"][k] = current[2] if measured_v else 0.0
            sig["thrust_N"][k] = s.thrust_N
            sig["propeller_rpm"][k] = s.propeller_rpm
            pos[k] = s.position_ned_m
            quat[k] = s.quat_nb_wxyz
            y_pred[k] = step.y_pred
            x_est[k] = step.x_est
            d_est_list.append(np.asarray(step.d_est, dtype=float))
            innov[k] = step.innovation
            u_prev = u
        except Exception as exc:  # any failure ends the run, keeping the samples before it
            error = f"{stage} failed at t = {t_k:.3f} s (sample {k}): {type(exc).__name__}: {exc}"
            error_stage = stage
            error_tb = "".join(traceback.format_exception(exc)[-3:])[-2000:]
            break

        try:
            plant.advance(u, Ts, current, accel)
        except Exception as exc:  # a diverged plant ends the run, keeping what was recorded
            error = f"plant {plant.name!r} failed during [{t_k:.3f}, {t_k + Ts:.3f}] s: {exc}"
            error_stage = "plant"
            k += 1
            break
        if on_sample is not None and flush_every and (k + 1) % flush_every == 0:
            on_sample(k + 1, partial(k + 1, None, time.perf_counter() - wall0))
    else:
        k = N
    result = partial(k, error, time.perf_counter() - wall0)
    if on_sample is not None:
        on_sample(k, result)
    return result
