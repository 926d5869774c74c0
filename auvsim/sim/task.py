"""The depth-control task on dm_control: reference, water, sensors, reward, episode start, end.

:class:`DepthTask` is a ``dm_control.rl.control.Task``; :func:`make_environment` puts it in a
``dm_control.rl.control.Environment`` with a plant's physics (:mod:`auvsim.plant.physics`),
the environment stepping ``n_sub_steps = Ts / physics dt`` physics steps per control sample.
The project's runner (:func:`auvsim.sim.closed_loop.run_closed_loop`) is one controller driving
this environment; other people's controllers get it from :func:`auvsim.suite.load`.

At control sample k (``t_k = k Ts``) the task makes, once, :class:`Sample` ``k``::

    state_k   = physics.marine_state()                true state
    current_k = water.sample(t_k, state_k.position)   held over [t_k, t_k+1)
    accel_k   = water.acceleration(t_k, ...)          the water's acceleration, held likewise
    meas_k    = sensors(z, theta, q, w)               noise, bias, quantisation, delay, dropout

and the action (the plane command) is held over the interval with ``current_k`` and
``accel_k`` (zero-order hold). The same seed gives the same noise and currents whatever the
plant or controller (independent streams: sensors, then water).

Action: ``delta_cmd`` (1,) rad, bounded by the MPC's hard plane limit; a command beyond it is
clipped, as the actuator would. Actions must have shape (1,) exactly.
Observation (float64 arrays): ``depth_m`` (1,) m down, ``pitch_rad`` (1,) nose-up,
``pitch_rate_rad_s`` (1,), ``heave_mps`` (1,) relative to the water (the sensors' values), and
``reference_m`` (p,) the commanded depth at the next p samples.

Reward (a whole episode's return lies in [-1, 0])::

    cost_k   = min(((z_k - r_k) / depth_scale_m)^2 + (rho delta_cmd_k)^2, 1)
    reward_k = -cost_k / N                        (N samples per episode)

with the TRUE depth z (m) and reference r (m) at sample k. With rho = 0 and errors below
``depth_scale_m`` the return is ``-ISE / (depth_scale_m^2 * duration)``.

Episodes end (``StepType.LAST``) at the time limit (N samples, discount 1), or, discount 0,
when the plant fails (diverges) or, with :class:`Limits`, the vehicle breaches the surface
(true depth < 0 m), pitches beyond ``pitch_limit_rad`` or goes deeper than ``max_depth_m``;
the terminal reward adds the worst cost (1 / N) for every sample left, so ending early never
pays. The runner flies without limits: only the plant's failure ends its run early.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import dm_env
import numpy as np
from dm_env import specs

from auvsim.plant.disturbance import WaterMotion
from auvsim.plant.physics import MarinePhysics, n_sub_steps
from auvsim.plant.state import MarineState, positional_maker
from mpc.schema import whole_multiple
from auvsim.config.scenario import ReferenceSpec, Scenario, ScenarioError
from auvsim.plant.sensors import SensorSuite
from dm_control.rl import control  # after auvsim.plant.physics: it chose MUJOCO_GL


def reference_depth(spec: ReferenceSpec, t: np.ndarray) -> np.ndarray:
    """Depth reference r(t), m, of the piecewise-constant schedule at times ``t`` (s)."""
    t = np.asarray(t, dtype=float)
    r = np.full(t.shape, spec.initial_depth_m)
    for t_step, depth in spec.steps:
        r[t >= t_step - 1e-9] = depth
    return r


def control_samples(scenario: Scenario, Ts: float) -> int:
    """Number of control samples N of ``scenario.run.duration_s`` at ``Ts`` (s); a
    ScenarioError naming the key when the duration is not a whole number of them."""
    n = whole_multiple(scenario.run.duration_s, Ts)
    if n is None:
        raise ScenarioError(f"{scenario.source}: key 'run.duration_s' = {scenario.run.duration_s} is not a whole "
                            f"number of control samples Ts = {Ts}")
    return n


@dataclass(frozen=True)
class Limits:
    """Termination limits of an episode (see the module docstring).

    pitch_limit_rad: |theta| bound, rad, in (0, pi] (default 0.8 rad, about 46 degrees);
    max_depth_m: depth bound, m (None: the deepest reference plus 50 m).
    """

    pitch_limit_rad: float = 0.8
    max_depth_m: float | None = None

    def __post_init__(self) -> None:
        if not (0 < self.pitch_limit_rad <= math.pi):
            raise ValueError(f"pitch_limit_rad: must be in (0, pi] rad, got {self.pitch_limit_rad!r}")
        if self.max_depth_m is not None and not (self.max_depth_m > 0 and math.isfinite(self.max_depth_m)):
            raise ValueError(f"max_depth_m: must be a finite number > 0 m, got {self.max_depth_m!r}")


@dataclass(frozen=True, slots=True)
class Sample:
    """What the task made at control sample ``k``: the true state, the water held over the
    next interval (NED, m/s and m/s^2), and the measurements (m, rad, rad/s, m/s)."""

    k: int
    state: MarineState
    current_ned_mps: np.ndarray
    accel_ned_mps2: np.ndarray
    depth_meas_m: float
    pitch_meas_rad: float
    pitch_rate_meas_rad_s: float
    heave_meas_mps: float


_make_sample = positional_maker(Sample)  # Sample(k, state, ...), the fast way (one a sample)


class DepthTask(control.Task):
    """The scenario's depth-control episode (see the module docstring).

    Args:
        scenario: the validated scenario (reference, water, sensors, initial state).
        Ts: control sample, s.
        delta_limit_rad: |delta_cmd| bound of the action spec, rad (inf: none).
        preview: reference samples in the observation (p).
        seed: seeds sensor noise and water motion; every episode uses it (``seed`` may be
            reassigned between episodes).
        input_penalty: rho of the reward, 1/rad.
        depth_scale_m: depth error (m) that costs 1 per sample.
        limits: termination limits (None: only a failing plant ends an episode early).

    After each step :attr:`sample` is the sample the observation was made from, and
    :attr:`stage` the stage last entered ("start", "action", "plant state", "water",
    "sensors"), so
    that a failure can be named; :attr:`termination` says why an episode ended early.
    """

    def __init__(self, scenario: Scenario, Ts: float, delta_limit_rad: float, preview: int, seed: int = 0,
                 input_penalty: float = 0.0, depth_scale_m: float = 10.0, limits: Limits | None = None) -> None:
        if not (Ts > 0 and math.isfinite(Ts)):
            raise ValueError(f"Ts: must be a finite number > 0 s, got {Ts!r}")
        if not delta_limit_rad > 0:  # inf: no bound
            raise ValueError(f"delta_limit_rad: must be a number > 0 rad (inf: none), got {delta_limit_rad!r}")
        if preview < 1:
            raise ValueError(f"preview: must be >= 1 sample, got {preview!r}")
        if not (depth_scale_m > 0 and math.isfinite(depth_scale_m)):
            raise ValueError(f"depth_scale_m: must be a finite number > 0 m, got {depth_scale_m!r}")
        super().__init__()
        self.scenario, self.Ts = scenario, float(Ts)
        self.delta_limit_rad, self.preview = float(delta_limit_rad), int(preview)
        self.seed, self.input_penalty, self.depth_scale_m = int(seed), float(input_penalty), float(depth_scale_m)
        self.limits = limits
        deepest = max([scenario.reference.initial_depth_m] + [d for _, d in scenario.reference.steps])
        self.max_depth_m = (limits.max_depth_m if limits is not None and limits.max_depth_m is not None
                            else deepest + 50.0)
        self.n_samples = control_samples(scenario, self.Ts)
        #: r(t_k), m, for every sample a preview can reach (k = 0 .. N + p)
        self.reference_depth_m = reference_depth(scenario.reference,
                                                 np.arange(self.n_samples + self.preview + 1) * self.Ts)
        # read-only: the observation's reference_m is a view of it (fixed for the task's life)
        self.reference_depth_m.setflags(write=False)
        self._reference_floats: list[float] = self.reference_depth_m.tolist()  # r(t_k) for the reward
        self._k = 0
        self.sample: Sample | None = None
        self.stage: str = "start"
        self.termination: str | None = None
        self._reward = 0.0
        self._delta = 0.0
        self._obs: dict[str, np.ndarray] = {}
        self._state: MarineState | None = None

    # -- specs ------------------------------------------------------------------------------
    def action_spec(self, physics: MarinePhysics) -> specs.BoundedArray:
        lim = self.delta_limit_rad
        return specs.BoundedArray((1,), np.float64, -lim, lim, name="delta_cmd")

    def observation_spec(self, physics: MarinePhysics) -> dict[str, specs.Array]:
        one = {name: specs.Array((1,), np.float64, name=name)
               for name in ("depth_m", "pitch_rad", "pitch_rate_rad_s", "heave_mps")}
        return {**one, "reference_m": specs.Array((self.preview,), np.float64, name="reference_m")}

    # -- episode ----------------------------------------------------------------------------
    def initialize_episode(self, physics: MarinePhysics) -> None:
        """Seeded sensors and water; the plant level, trimmed, at the initial depth (plus the
        scenario's offsets), moving with the water it is in."""
        self.stage = "start"
        sensor_rng, water_rng = np.random.default_rng(self.seed).spawn(2)
        try:
            self._sensors = SensorSuite(self.scenario.sensors, self.Ts, sensor_rng)
        except ValueError as exc:
            raise ScenarioError(f"{self.scenario.source}: {exc}") from None
        self._water = WaterMotion(self.scenario.disturbance, self.Ts, water_rng)
        p = self.scenario.plant
        z0 = self.scenario.reference.initial_depth_m + p.initial_depth_offset_m
        x0 = np.array([p.initial_pitch_rad, 0.0, 0.0, z0])
        physics.start(x0, 0.0, self._water.peek(0.0, np.array([0.0, 0.0, x0[3]])))
        self._k = 0
        self.termination = None
        self.sample = None
        self._state = None

    def before_step(self, action: np.ndarray, physics: MarinePhysics) -> None:
        """Hold ``action`` (delta_cmd, (1,) rad, clipped to the bound) over the interval."""
        self.stage = "action"
        a = action if type(action) is np.ndarray else np.asarray(action, dtype=float)
        delta = float(a[0]) if a.shape == (1,) else math.nan
        if not math.isfinite(delta):
            raise ValueError(f"action: expected one finite plane command of shape (1,) (rad), got shape "
                             f"{a.shape}: {action!r}")
        lim = self.delta_limit_rad
        delta = lim if delta > lim else (-lim if delta < -lim else delta)
        s = self.sample
        assert s is not None  # made by the last observation
        e = (s.state.z - self._reference_floats[self._k]) / self.depth_scale_m
        self._reward = -min(e * e + (self.input_penalty * delta) ** 2, 1.0) / self.n_samples
        physics.set_inputs(delta, s.current_ned_mps, s.accel_ned_mps2)

    def after_step(self, physics: MarinePhysics) -> None:
        """The new true state, and whether it ends the episode."""
        self._k += 1
        if physics.failure is not None:
            self.termination = f"plant diverged: {physics.failure}"
            self._state = None
            return
        self.stage = "plant state"
        self._state = physics.marine_state()
        if self.limits is not None:
            self.termination = self.termination_reason(self._state)

    def get_reward(self, physics: MarinePhysics) -> float:
        if self.termination is not None:
            return self._reward - (self.n_samples - self._k) / self.n_samples
        return self._reward

    def get_observation(self, physics: MarinePhysics) -> dict[str, np.ndarray]:
        """The sensors' values at this sample (made once, kept in :attr:`sample`)."""
        if self._state is None:
            if self.sample is not None:  # the plant failed: the last observation stands
                return self._obs
            self.stage = "plant state"
            self._state = physics.marine_state()
        s, k, t = self._state, self._k, self._k * self.Ts
        self.stage = "water"
        current = self._water.sample(t, s.position_ned_m)
        accel = self._water.acceleration(t, s.position_ned_m)
        self.stage = "sensors"
        z, th, q, w = self._sensors.measure(s.z, s.theta, s.q, s.w)
        self.sample = _make_sample(k, s, current, accel, z, th, q, w)
        self._state = None
        # one fresh (4, 1) array a sample, its rows the measurements' entries; the reference
        # a view of the read-only schedule
        m = np.array(((z,), (th,), (q,), (w,)))
        self._obs = {"depth_m": m[0], "pitch_rad": m[1], "pitch_rate_rad_s": m[2], "heave_mps": m[3],
                     "reference_m": self.reference_depth_m[k + 1: k + 1 + self.preview]}
        return self._obs

    def get_termination(self, physics: MarinePhysics) -> float | None:
        if self.termination is not None:
            return 0.0
        if self._k >= self.n_samples:
            return 1.0  # the time limit: a truncation
        return None

    def termination_reason(self, s: MarineState) -> str | None:
        """Why the state ``s`` ends the episode under :attr:`limits` (None if it does not)."""
        if not (math.isfinite(s.z) and math.isfinite(s.theta)):
            return "state not finite"
        if s.z < 0.0:
            return f"surface breached (depth {s.z:.2f} m < 0)"
        lim = self.limits.pitch_limit_rad if self.limits is not None else math.pi
        if abs(s.theta) > lim:
            return f"pitch {s.theta:.2f} rad beyond +-{lim:g} rad"
        if s.z > self.max_depth_m:
            return f"depth {s.z:.1f} m beyond {self.max_depth_m:g} m"
        return None


def make_environment(task: DepthTask, physics: MarinePhysics) -> control.Environment:
    """``task`` on ``physics`` as a ``dm_env.Environment``: ``Ts / physics.timestep()`` physics
    steps per control sample (a whole number, checked here), episodes of ``task.n_samples``."""
    return control.Environment(physics, task, n_sub_steps=n_sub_steps(task.Ts, physics))


def is_last(ts: dm_env.TimeStep) -> bool:
    """Whether ``ts`` ends its episode."""
    return ts.step_type is dm_env.StepType.LAST
