"""The closed loop: a controller (MPC, PID or any policy) driving the depth-control environment.

There is one loop: :class:`auvsim.sim.task.DepthTask` in a ``dm_control.rl.control.Environment``
(:func:`auvsim.sim.task.make_environment`) on the plant's physics (:mod:`auvsim.plant.physics`:
the MuJoCo vehicle's own ``dm_control.mujoco.Physics``, or any :class:`auvsim.plant.plants.Plant`
such as the eq. 13 and linearised plants through one adapter whose step is the control
sample). :func:`run_closed_loop` is one controller flying it and recording every sample; the
environment :func:`auvsim.suite.load` hands to other people's controllers is the same, with
the task's termination limits on.

At control sample k (time ``t_k = k Ts``) the task has made, once, its sample k (true state,
the water held over [t_k, t_k+1), the sensors' measurements; see :mod:`auvsim.sim.task`), and::

    step_k = controller.step(y_k, r_k, v[k..k+p], x_meas=x_k)
             (MATLAB semantics: without look-ahead the MPC holds the current r(k) over
             the horizon; with ``reference_preview`` it gets r[k+1..k+p], the toolbox's
             look-ahead; a controller whose config has no such key, the PID, gets
             r[k+1..k+p] as before)
    env.step(step_k.u)   the command held (ZOH) for Ts: Ts / dt physics steps; then sample k+1

A plant that diverges (a failure while stepping), or any other failure within a sample
(plant state, water, sensors, controller), ends the run: the result keeps every sample
recorded up to then and carries the error naming the stage and the time, so the caller can
still write it out.
"""

from __future__ import annotations

import math
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from auvsim.plant.physics import plant_physics
from auvsim.plant.plants import Plant
from auvsim.config.scenario import Scenario
from auvsim.sim.controller import Controller, LookAheadConfig, PredictionModel
from auvsim.sim.task import DepthTask, control_samples, make_environment, reference_depth  # noqa: F401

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
    #: the controller's own prediction model (None for a result read back from a run folder)
    prediction_model: PredictionModel | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return int(self.signals["t"].shape[0])


def _status_code(status: Any) -> int:
    """A stable integer for a status enum member: its position in the enum's definition."""
    enum_type: Any = type(status)
    members: list[Any] = list(enum_type)
    return members.index(status)


def run_closed_loop(
    scenario: Scenario,
    plant: Plant,
    controller: Controller,
    seed: int,
    on_sample: Callable[[int, RunResult], None] | None = None,
    flush_every: int = 0,
) -> RunResult:
    """Fly ``controller`` on ``plant`` through ``scenario`` for ``scenario.run.duration_s``.

    Args:
        scenario: the validated scenario (reference, disturbances, sensors, initial state).
        plant: any :class:`auvsim.plant.plants.Plant`, already built for the scenario's plant spec.
        controller: any :class:`auvsim.sim.controller.Controller`.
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
    N = control_samples(scenario, Ts)
    output_names = tuple(controller.model.output_names)
    ny = len(output_names)
    p = int(controller.config.p)
    preview = controller.config.reference_preview if isinstance(controller.config, LookAheadConfig) else True

    physics = plant_physics(plant, Ts)
    # no termination limits: only a failing plant ends the run early; no action bound: the
    # plant takes the controller's command as it is (the vehicle clamps it to its plane range)
    task = DepthTask(scenario, Ts, delta_limit_rad=math.inf, preview=p, seed=seed, limits=None)
    env = make_environment(task, physics)

    # Reference for every sample the preview can reach.
    r_depth = task.reference_depth_m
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

    measured_v = scenario.disturbance.measured
    nv = controller.model.Bv.shape[1] if controller.model.Bv is not None else 0
    # the controller's own prediction model, for replaying its predictions in the metrics
    prediction_model = PredictionModel.of(controller)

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
            prediction_model=prediction_model,
        )

    def failed(stage: str, k: int, exc: Exception) -> str:
        nonlocal error_stage, error_tb
        error_stage = stage
        error_tb = "".join(traceback.format_exception(exc)[-3:])[-2000:]
        return f"{stage} failed at t = {k * Ts:.3f} s (sample {k}): {type(exc).__name__}: {exc}"

    y = np.zeros(ny)
    action = np.zeros(1)
    error: str | None = None
    wall0 = time.perf_counter()
    k = 0
    try:
        env.reset()
    except Exception as exc:
        if task.stage == "start":  # the episode could not start: bad input, not a run's failure
            raise
        error = failed(task.stage, 0, exc)
    if error is None:
        assert task.sample is not None  # made by the episode's start
        controller.reset(u_prev=np.array([task.sample.state.delta]))
        u_prev = float(task.sample.state.delta)
    for k in range(N) if error is None else range(0):
        sample = task.sample
        assert sample is not None  # made by every step's observation
        s = sample.state
        current = sample.current_ned_mps
        z_meas, theta_meas = sample.depth_meas_m, sample.pitch_meas_rad
        try:
            if idx_z is not None:
                y[idx_z] = z_meas
            if idx_theta is not None:
                y[idx_theta] = theta_meas
            v_preview = None
            if nv:
                v_now = current[2] if measured_v else 0.0
                v_preview = np.full((p + 1, nv), v_now)
            c0 = time.perf_counter()
            r_k = r_out[k + 1 : k + 1 + p] if preview else r_out[k]
            step = controller.step(y, r_k, v_preview, x_meas=s.x())
            step_wall = time.perf_counter() - c0
            u = float(step.u[0])

            sig["t"][k] = k * Ts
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
            sig["pitch_rate_meas_rad_s"][k] = sample.pitch_rate_meas_rad_s
            sig["heave_meas_mps"][k] = sample.heave_meas_mps
            sig["epsilon"][k] = step.epsilon
            code = status_codes.get(step.status)
            if code is None:
                code = status_codes[step.status] = _status_code(step.status)
                status_names[code] = step.status.name
            sig["qp_status"][k] = code
            sig["qp_iterations"][k] = step.iterations
            sig["solve_time_s"][k] = step.solve_time_s
            sig["step_wall_s"][k] = step_wall
            sig["n_active"][k] = step.n_active
            sig["qp_polish"][k] = step.polish_status
            sig["kkt_residual"][k] = step.kkt_residual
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
            error = failed("controller", k, exc)
            break

        action[0] = u
        try:
            env.step(action)  # the interval, then sample k + 1 (its state, water, sensors)
        except Exception as exc:  # sample k + 1 failed: keep the samples up to k
            if task.stage == "action":  # the plant refused the command: the plant failed
                error = f"plant {plant.name!r} failed during [{k * Ts:.3f}, {k * Ts + Ts:.3f}] s: {exc}"
                error_stage = "plant"
            else:
                error = failed(task.stage, k + 1, exc)
            k += 1
            break
        if physics.failure is not None:  # a diverged plant ends the run, keeping what was recorded
            error = f"plant {plant.name!r} failed during [{k * Ts:.3f}, {k * Ts + Ts:.3f}] s: {physics.failure}"
            error_stage = "plant"
            k += 1
            break
        if on_sample is not None and flush_every and (k + 1) % flush_every == 0:
            on_sample(k + 1, partial(k + 1, None, time.perf_counter() - wall0))
    else:
        k = N if error is None else 0
    result = partial(k, error, time.perf_counter() - wall0)
    if on_sample is not None:
        on_sample(k, result)
    return result
