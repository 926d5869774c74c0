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
from mpc.types import ControlStep
from auvsim.sim.task import DepthTask, Sample, control_samples, make_environment, reference_depth  # noqa: F401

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


#: Marks that no controller status has been seen yet (a status of None must not match it).
_NO_STATUS = object()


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


class _Recorder:
    """The arrays of one run (N planned samples at ``Ts`` s), filled one sample at a time.

    The scalar signals are the rows of one (len(SIGNALS), N) table, written a column (one
    sample, a tuple in :data:`SIGNALS` order) at a time; a result's ``signals`` are views of
    its rows up to the samples completed.
    """

    def __init__(self, N: int, Ts: float, p: int, ny: int, nx: int, measured_v: bool) -> None:
        self.Ts, self.measured_v = Ts, measured_v
        self.table = np.full((len(SIGNALS), N), np.nan)
        self.pos = np.full((N, 3), np.nan)
        self.quat = np.full((N, 4), np.nan)
        self.y_pred = np.full((N, p, ny), np.nan)
        self.x_est = np.full((N, nx), np.nan)
        self.d_est: list[np.ndarray] = []
        self.innov = np.full((N, ny), np.nan)
        self.status_names: dict[int, str] = {}
        self._status_codes: dict[Any, int] = {}
        self._last_status: Any = _NO_STATUS  # None is a status to report, not 'none yet'
        self._last_code = -1

    def status_code(self, status: Any) -> int:
        """:func:`_status_code` of ``status``, remembered, its name kept for the result."""
        if status is self._last_status:  # enum members are singletons: the usual case
            return self._last_code
        code = self._status_codes.get(status)
        if code is None:
            code = self._status_codes[status] = _status_code(status)
            self.status_names[code] = status.name
        self._last_status, self._last_code = status, code
        return code

    def write(self, k: int, sample: Sample, r_k: float, step: ControlStep, u: float, u_prev: float,
              step_wall: float) -> None:
        """Sample ``k``: what the task made, the reference r(t_k) (m), the controller's step, the
        command ``u`` and the one before (rad), the step's wall time (s)."""
        s = sample.state
        c_down = sample.current_ned_mps[2]
        self.table[:, k] = (  # in SIGNALS order
            k * self.Ts, r_k, s.z, s.theta, s.w, s.q, s.u, u, s.delta, (u - u_prev) / self.Ts,
            sample.depth_meas_m, sample.pitch_meas_rad, sample.pitch_rate_meas_rad_s, sample.heave_meas_mps,
            step.epsilon, self.status_code(step.status), step.iterations, step.solve_time_s, step_wall,
            step.n_active, step.polish_status, step.kkt_residual, c_down, c_down if self.measured_v else 0.0,
            s.thrust_N, s.propeller_rpm)
        self.pos[k] = s.position_ned_m
        self.quat[k] = s.quat_nb_wxyz
        self.y_pred[k] = step.y_pred
        self.x_est[k] = step.x_est
        self.d_est.append(np.asarray(step.d_est, dtype=float))
        self.innov[k] = step.innovation

    def signals(self, k_end: int) -> dict[str, np.ndarray]:
        """Each signal's samples up to ``k_end`` (exclusive), views of the table."""
        return {name: row[:k_end] for name, row in zip(SIGNALS, self.table, strict=True)}

    def d_est_array(self, k_end: int) -> np.ndarray:
        """(k_end, nd) disturbance estimates."""
        return np.array(self.d_est[:k_end]) if self.d_est else np.zeros((k_end, 0))


class _Run:
    """One controller flying one scenario on one plant: the task, its environment, the
    recorder, and the failure a run ended on (see :func:`run_closed_loop`)."""

    def __init__(self, scenario: Scenario, plant: Plant, controller: Controller, seed: int) -> None:
        self.scenario, self.plant, self.controller = scenario, plant, controller
        self.Ts = Ts = float(controller.Ts)
        self.N = N = control_samples(scenario, Ts)
        self.output_names = names = tuple(controller.model.output_names)
        p = self.p = int(controller.config.p)
        config = controller.config
        self.preview = config.reference_preview if isinstance(config, LookAheadConfig) else True
        self.physics = plant_physics(plant, Ts)
        # no termination limits: only a failing plant ends the run early; no action bound: the
        # plant takes the controller's command as it is (the vehicle clamps it to its plane range)
        self.task = DepthTask(scenario, Ts, delta_limit_rad=math.inf, preview=p, seed=seed, limits=None)
        self.env = make_environment(self.task, self.physics)
        # the reference for every sample the preview can reach, in the controller's outputs
        self.r_depth = self.task.reference_depth_m
        self.r_out = np.zeros((N + p + 1, len(names)))
        self.idx_z = names.index("z") if "z" in names else None
        self.idx_theta = names.index("theta") if "theta" in names else None
        if self.idx_z is not None:
            self.r_out[:, self.idx_z] = self.r_depth
        model = controller.model
        nx = len(model.state_names) if model.state_names else model.A.shape[0]
        self.measured_v = scenario.disturbance.measured
        self.nv = model.Bv.shape[1] if model.Bv is not None else 0
        self.rec = _Recorder(N, Ts, p, len(names), nx, self.measured_v)
        # the controller's own prediction model, for replaying its predictions in the metrics
        self.prediction_model = PredictionModel.of(controller)
        self.y = np.zeros(len(names))
        self.action = np.zeros(1)
        self.u_prev = 0.0
        self.error_stage: str | None = None
        self.error_tb: str | None = None
        self.wall0 = time.perf_counter()

    def result(self, k_end: int, error: str | None) -> RunResult:
        """The run's record up to sample ``k_end`` (exclusive), ending on ``error`` if set."""
        rec = self.rec
        return RunResult(
            scenario=self.scenario, plant_name=self.plant.name, controller_name=type(self.controller).__name__,
            Ts=self.Ts, output_names=self.output_names, status_names=dict(rec.status_names),
            signals=rec.signals(k_end), position_ned_m=rec.pos[:k_end], quat_nb_wxyz=rec.quat[:k_end],
            y_pred=rec.y_pred[:k_end], x_est=rec.x_est[:k_end], d_est=rec.d_est_array(k_end),
            innovation=rec.innov[:k_end], wall_time_s=time.perf_counter() - self.wall0, error=error,
            error_stage=self.error_stage if error else None, traceback=self.error_tb if error else None,
            prediction_model=self.prediction_model,
        )

    def failed(self, stage: str, k: int, exc: BaseException) -> str:
        """The error of a sample ``k`` that failed at ``stage`` (its traceback kept)."""
        self.error_stage = stage
        self.error_tb = "".join(traceback.format_exception(exc)[-3:])[-2000:]
        return f"{stage} failed at t = {k * self.Ts:.3f} s (sample {k}): {type(exc).__name__}: {exc}"

    def plant_failed(self, k: int, exc: BaseException) -> str:
        """The error of a plant that failed over the interval after sample ``k``."""
        self.error_stage = "plant"
        Ts = self.Ts
        return f"plant {self.plant.name!r} failed during [{k * Ts:.3f}, {k * Ts + Ts:.3f}] s: {exc}"

    def start(self) -> str | None:
        """The episode's start (sample 0) and the controller's reset; the error if sample 0
        failed (a ScenarioError or the like, raised, if the episode could not start)."""
        task = self.task
        try:
            self.env.reset()
        except Exception as exc:
            if task.stage == "start":  # the episode could not start: bad input, not a run's failure
                raise
            return self.failed(task.stage, 0, exc)
        assert task.sample is not None  # made by the episode's start
        self.u_prev = delta0 = float(task.sample.state.delta)
        self.controller.reset(u_prev=np.array([delta0]))
        return None

    def control(self, k: int) -> float:
        """Sample ``k``: the controller's step on the task's measurements, recorded; its command (rad)."""
        sample = self.task.sample
        assert sample is not None  # made by every step's observation
        y = self.y
        if self.idx_z is not None:
            y[self.idx_z] = sample.depth_meas_m
        if self.idx_theta is not None:
            y[self.idx_theta] = sample.pitch_meas_rad
        v_preview = None
        if self.nv:
            v_now = sample.current_ned_mps[2] if self.measured_v else 0.0
            v_preview = np.full((self.p + 1, self.nv), v_now)
        r_k = self.r_out[k + 1: k + 1 + self.p] if self.preview else self.r_out[k]
        c0 = time.perf_counter()
        step = self.controller.step(y, r_k, v_preview, x_meas=sample.state.x())
        step_wall = time.perf_counter() - c0
        u = float(step.u[0])
        self.rec.write(k, sample, self.r_depth[k], step, u, self.u_prev, step_wall)
        self.u_prev = u
        return u

    def advance(self, k: int, u: float) -> str | None:
        """The interval after sample ``k`` with the command ``u`` (rad) held, and sample k + 1;
        the error if the plant or that sample failed."""
        self.action[0] = u
        task = self.task
        try:
            self.env.step(self.action)  # the interval, then sample k + 1 (its state, water, sensors)
        except Exception as exc:  # sample k + 1 failed: keep the samples up to k
            if task.stage == "action":  # the plant refused the command: the plant failed
                return self.plant_failed(k, exc)
            return self.failed(task.stage, k + 1, exc)
        if self.physics.failure is not None:  # a diverged plant ends the run, keeping what was recorded
            return self.plant_failed(k, self.physics.failure)
        return None

    def fly(self, on_sample: Callable[[int, RunResult], None] | None, flush_every: int) -> tuple[int, str | None]:
        """Samples 0 .. N-1; (the samples completed, the error that ended the run or None);
        ``on_sample`` called every ``flush_every`` samples (0: never)."""
        control, advance = self.control, self.advance
        every = flush_every if on_sample is not None else 0
        for k in range(self.N):
            try:
                u = control(k)
            except Exception as exc:  # any failure ends the run, keeping the samples before it
                return k, self.failed("controller", k, exc)
            error = advance(k, u)
            if error is not None:
                return k + 1, error
            if every and (k + 1) % every == 0:
                assert on_sample is not None
                on_sample(k + 1, self.result(k + 1, None))
        return self.N, None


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
    run = _Run(scenario, plant, controller, seed)
    run.wall0 = time.perf_counter()
    error = run.start()
    k_end, error = (0, error) if error is not None else run.fly(on_sample, flush_every)
    result = run.result(k_end, error)
    if on_sample is not None:
        on_sample(k_end, result)
    return result
