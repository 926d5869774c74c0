"""The depth-control plant as a ``dm_env.Environment``: for controllers that are not ours.

An agent (a learned policy, another MPC, a hand-written autopilot) commands the stern plane
at the control rate and sees what the vehicle's sensors report, exactly as the MPC does in
:func:`auvsim.sim.closed_loop.run_closed_loop`: it is the same environment (the task of
:mod:`auvsim.sim.task` in ``dm_control.rl.control.Environment``), with the task's termination
limits on. Action, observation, reward and episode ends: :mod:`auvsim.sim.task`.
:func:`auvsim.suite.load` is the suite-style entry point.
"""

from __future__ import annotations

import math

from dm_control.rl import control

from auvsim.sim.factories import build_plant, controller_config
from auvsim.plant.physics import plant_physics
from auvsim.config.scenario import Scenario
from auvsim.sim.task import DepthTask, Limits, make_environment


def plane_limit_rad(cfg) -> float:
    """The MPC's HARD plane bound |delta| (rad) of ``cfg`` (an ``mpc.MPCConfig``); a soft one
    the runner does not clip, so without a hard one a right angle (no plane turns further)."""
    lo, hi = cfg.expand("u_min", 1)[0, 0], cfg.expand("u_max", 1)[0, 0]
    hard = cfg.expand("u_min_ecr", 1)[0, 0] == 0 and cfg.expand("u_max_ecr", 1)[0, 0] == 0
    return float(min(abs(lo), abs(hi))) if hard and math.isfinite(lo) and math.isfinite(hi) else math.pi / 2


def make_env(scenario: Scenario, seed: int = 0, input_penalty: float = 0.0, depth_scale_m: float = 10.0,
             pitch_limit_rad: float = 0.8, max_depth_m: float | None = None) -> control.Environment:
    """The environment of ``scenario`` with the MPC's sample time, horizon (the reference
    preview) and hard plane limit (the action bound); ``seed`` seeds sensor noise and water
    (``env.task.seed`` may be changed between episodes); ``input_penalty`` (1/rad) and
    ``depth_scale_m`` (m) shape the reward; ``pitch_limit_rad`` and ``max_depth_m`` are the
    termination limits (:class:`auvsim.sim.task.Limits`)."""
    cfg = controller_config(scenario)
    task = DepthTask(scenario, cfg.Ts, plane_limit_rad(cfg), preview=cfg.p, seed=seed, input_penalty=input_penalty,
                     depth_scale_m=depth_scale_m, limits=Limits(pitch_limit_rad, max_depth_m))
    return make_environment(task, plant_physics(build_plant(scenario), cfg.Ts))
