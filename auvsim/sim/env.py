"""The depth-control plant as a ``dm_env.Environment``: for controllers that are not ours.

An agent (a learned policy, another MPC, a hand-written autopilot) commands the stern plane
at the control rate and sees what the vehicle's sensors report, exactly as the MPC does in
:func:`auvsim.sim.closed_loop.run_closed_loop`: the same plant, sensor and water models, the
same seeded random streams and the same timing. Flying the MPC through this environment
reproduces the runner's trajectory sample for sample (tests/test_env.py).

Action: ``delta_cmd`` (1,) rad, the stern-plane command held for one control interval,
bounded by the MPC's hard plane limit from the controller tuning.
Observation (each a float64 array):

    depth_m (1,)            measured depth, m, positive down
    pitch_rad (1,)          measured pitch, rad, nose-up positive
    pitch_rate_rad_s (1,)   measured pitch rate (gyro), rad/s
    heave_mps (1,)          measured heave velocity relative to water (DVL), m/s
    reference_m (p,)        commanded depth at the next p samples, m (the MPC's preview)

Reward (scaled, so that a whole episode's return lies in [-1, 0])::

    cost_k   = min(((z_k - r_k) / depth_scale_m)^2 + (rho delta_cmd_k)^2, 1)
    reward_k = -cost_k / N                        (N samples per episode)

with the TRUE depth z (m), the reference r (m), ``depth_scale_m`` (default 10 m, a typical
depth step) and ``rho`` (rad^-1, default 0). The return is minus the time-averaged,
clipped, normalised squared error: with rho = 0 and errors below ``depth_scale_m`` it is
``-ISE / (depth_scale_m^2 * duration)``.

Episodes end (``StepType.LAST``):

* at the time limit (``N`` samples): a truncation, discount 1;
* on termination, discount 0, when the vehicle breaches the surface (true depth < 0 m),
  pitches beyond ``pitch_limit_rad`` (default 0.8 rad, about 46 degrees), goes deeper than
  ``max_depth_m`` (default: the deepest reference plus 50 m), or the plant diverges. The
  terminal reward adds the worst cost (1 / N) for every sample left, so ending an episode
  early never pays.

Actions must have shape (1,) exactly (a (1, 1) array or a scalar is an error).
"""

from __future__ import annotations

import math

import dm_env
import numpy as np
from dm_env import specs

from auvsim.sim.closed_loop import reference_depth, start_run
from auvsim.plant.plants import Plant, PlantState
from auvsim.config.scenario import Scenario, ScenarioError


class DepthControlEnv(dm_env.Environment):
    """Episodes of ``scenario.run.duration_s`` at control step ``Ts`` (see module docstring).

    Args:
        scenario: the validated scenario (reference, water, sensors, initial state).
        plant: the plant to fly (``auvsim.sim.factories.build_plant(scenario)``).
        Ts: control step, s (the MPC's by default in :func:`make_env`).
        delta_limit_rad: |delta_cmd| bound of the action spec, rad.
        preview: number of reference samples in the observation.
        seed: seeds sensor noise and water motion; episode i uses the same seed, so every
            episode sees the same noise (reset(seed=...) to change it).
        input_penalty: rho of the reward, 1/rad.
        depth_scale_m: depth error (m) that costs 1 per sample (the reward's scale).
        pitch_limit_rad, max_depth_m: termination limits (see the module docstring).
    """

    def __init__(self, scenario: Scenario, plant: Plant, Ts: float, delta_limit_rad: float,
                 preview: int = 50, seed: int = 0, input_penalty: float = 0.0, depth_scale_m: float = 10.0,
                 pitch_limit_rad: float = 0.8, max_depth_m: float | None = None) -> None:
        if not (Ts > 0 and math.isfinite(Ts)):
            raise ValueError(f"Ts: must be a finite number > 0 s, got {Ts!r}")
        if not (delta_limit_rad > 0 and math.isfinite(delta_limit_rad)):
            raise ValueError(f"delta_limit_rad: must be a finite number > 0 rad, got {delta_limit_rad!r}")
        if preview < 1:
            raise ValueError(f"preview: must be >= 1 sample, got {preview!r}")
        self.scenario, self.plant, self.Ts = scenario, plant, float(Ts)
        self.delta_limit_rad = float(delta_limit_rad)
        self.preview, self.seed, self.input_penalty = int(preview), int(seed), float(input_penalty)
        if not (depth_scale_m > 0 and math.isfinite(depth_scale_m)):
            raise ValueError(f"depth_scale_m: must be a finite number > 0 m, got {depth_scale_m!r}")
        if not (0 < pitch_limit_rad <= math.pi):
            raise ValueError(f"pitch_limit_rad: must be in (0, pi] rad, got {pitch_limit_rad!r}")
        self.depth_scale_m, self.pitch_limit_rad = float(depth_scale_m), float(pitch_limit_rad)
        deepest = max([scenario.reference.initial_depth_m] + [d for _, d in scenario.reference.steps])
        self.max_depth_m = float(max_depth_m) if max_depth_m is not None else deepest + 50.0
        n = round(scenario.run.duration_s / Ts)
        if not math.isclose(n * Ts, scenario.run.duration_s, rel_tol=0, abs_tol=1e-9 * max(1.0, n * Ts)):
            raise ScenarioError(f"{scenario.source}: run.duration_s = {scenario.run.duration_s} is not a whole "
                                f"number of control samples Ts = {Ts}")
        self.n_samples = int(n)
        self._r = reference_depth(scenario.reference, np.arange(self.n_samples + self.preview + 1) * self.Ts)
        self._k = 0
        self._done = True

    # ------------------------------------------------------------------ specs
    def action_spec(self) -> specs.BoundedArray:
        lim = self.delta_limit_rad
        return specs.BoundedArray((1,), np.float64, -lim, lim, name="delta_cmd")

    def observation_spec(self) -> dict[str, specs.Array]:
        one = {name: specs.Array((1,), np.float64, name=name)
               for name in ("depth_m", "pitch_rad", "pitch_rate_rad_s", "heave_mps")}
        return {**one, "reference_m": specs.Array((self.preview,), np.float64, name="reference_m")}

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int | None = None) -> dm_env.TimeStep:
        """Start an episode (the runner's start: level, trimmed, at the initial depth)."""
        if seed is not None:
            self.seed = int(seed)
        self._sensors, self._water = start_run(self.scenario, self.plant, self.Ts, self.seed)
        self._k = 0
        self._done = False
        self.last_termination: str | None = None
        return dm_env.restart(self._observe())

    def step(self, action: np.ndarray) -> dm_env.TimeStep:
        """Hold ``action`` (delta_cmd, (1,) rad) for one control interval."""
        if self._done:
            return self.reset()
        a = np.asarray(action, dtype=float)
        if a.shape != (1,) or not math.isfinite(a[0]):
            raise ValueError(f"action: expected one finite plane command of shape (1,) (rad), got shape "
                             f"{a.shape}: {action!r}")
        delta = float(np.clip(a[0], -self.delta_limit_rad, self.delta_limit_rad))
        s = self._state
        e = (s.z - self._r[self._k]) / self.depth_scale_m
        reward = -min(e * e + (self.input_penalty * delta) ** 2, 1.0) / self.n_samples
        self._k += 1
        try:
            self.plant.advance(delta, self.Ts, self._current, self._accel)
            obs = self._observe()
            ended = self.termination_reason(self._state)
        except Exception as exc:  # a diverged plant ends the episode as a terminal state
            obs, ended = self._last_obs, f"plant diverged: {exc}"
        if ended is not None:
            self._done = True
            self.last_termination = ended
            return dm_env.termination(reward - (self.n_samples - self._k) / self.n_samples, obs)
        if self._k >= self.n_samples:
            self._done = True
            return dm_env.truncation(reward, obs)
        return dm_env.transition(reward, obs)

    def termination_reason(self, s: PlantState) -> str | None:
        """Why the state ``s`` ends the episode (None if it does not): the stated limits."""
        if not (math.isfinite(s.z) and math.isfinite(s.theta)):
            return "state not finite"
        if s.z < 0.0:
            return f"surface breached (depth {s.z:.2f} m < 0)"
        if abs(s.theta) > self.pitch_limit_rad:
            return f"pitch {s.theta:.2f} rad beyond +-{self.pitch_limit_rad:g} rad"
        if s.z > self.max_depth_m:
            return f"depth {s.z:.1f} m beyond {self.max_depth_m:g} m"
        return None

    def _observe(self) -> dict[str, np.ndarray]:
        s = self.plant.state()
        self._state = s
        self._current = self._water.sample(self._k * self.Ts, s.position_ned_m)
        self._accel = self._water.acceleration(self._k * self.Ts, s.position_ned_m)
        z, th, q, w = self._sensors.measure(s.z, s.theta, s.q, s.w)
        k = self._k
        self._last_obs = {"depth_m": np.array([z]), "pitch_rad": np.array([th]), "pitch_rate_rad_s": np.array([q]),
                          "heave_mps": np.array([w]), "reference_m": self._r[k + 1: k + 1 + self.preview].copy()}
        return self._last_obs


def make_env(scenario: Scenario, seed: int = 0, input_penalty: float = 0.0, **limits: float) -> DepthControlEnv:
    """The environment of ``scenario`` with the MPC's sample time, horizon and plane limit
    (``limits``: ``depth_scale_m``, ``pitch_limit_rad``, ``max_depth_m`` of :class:`DepthControlEnv`)."""
    from auvsim.sim.factories import build_plant, controller_config

    cfg = controller_config(scenario)
    lo, hi = cfg.expand("u_min", 1)[0, 0], cfg.expand("u_max", 1)[0, 0]
    hard = cfg.expand("u_min_ecr", 1)[0, 0] == 0 and cfg.expand("u_max_ecr", 1)[0, 0] == 0
    # the MPC's HARD plane bound (a soft one the runner does not clip); without one, a right
    # angle (no plane turns further)
    limit = float(min(abs(lo), abs(hi))) if hard and math.isfinite(lo) and math.isfinite(hi) else math.pi / 2
    return DepthControlEnv(scenario, build_plant(scenario), cfg.Ts, limit, preview=cfg.p, seed=seed,
                           input_penalty=input_penalty, **limits)
