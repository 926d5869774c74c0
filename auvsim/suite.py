"""Suite-style loader: the depth-control task of a shipped or user scenario as a ``dm_env``
environment, for other people's controllers (as ``dm_control.suite.load(domain, task)``)::

    from auvsim import suite
    env = suite.load("depth_change")                      # experiments/configs/depth_change.toml
    env = suite.load("path/to/scenario.toml", plant="paper", seed=3)
    ts = env.reset()
    while not ts.last():
        ts = env.step(policy(ts.observation))             # delta_cmd (1,) rad

Action, observation, reward and episode ends: :mod:`auvsim.sim.task`. ``env.physics`` is the
plant's physics (for the MuJoCo vehicle a ``dm_control.mujoco.Physics``: ``env.physics.render``,
named accessors), ``env.task`` the task (its ``sample`` holds the true state).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dm_control.rl import control

from auvsim.sim.env import make_env
from auvsim.paths import CONFIG_DIR
from auvsim.config.scenario import Scenario, ScenarioError, load_scenario

#: The shipped scenarios :func:`load` accepts by name: ``experiments/configs/<name>.toml``.
SCENARIOS: tuple[str, ...] = ("depth_change", "paper_reproduction")


def load(scenario: str | Path | Scenario, plant: str | None = None, seed: int = 0,
         overrides: dict[str, Any] | None = None, **env_kwargs: Any) -> control.Environment:
    """The environment of ``scenario``: a shipped name (:data:`SCENARIOS`), a TOML path or a
    :class:`auvsim.config.scenario.Scenario`; ``plant`` ("paper", "linearized", "mujoco") overrides
    ``plant.kind``, ``overrides`` any scenario key (dotted names); ``env_kwargs`` go to
    :func:`auvsim.sim.env.make_env` (``input_penalty``, ``depth_scale_m``, ``pitch_limit_rad``,
    ``max_depth_m``). Unknown names are a ScenarioError listing the shipped ones."""
    if isinstance(scenario, Scenario):
        sc = scenario
    else:
        path = Path(scenario)
        if not path.suffix:
            if str(scenario) not in SCENARIOS:
                raise ScenarioError(f"unknown scenario {str(scenario)!r}: shipped ones are {', '.join(SCENARIOS)} "
                                    "(or give a TOML path)")
            path = CONFIG_DIR / f"{scenario}.toml"
        sc = load_scenario(path)
    values = dict(overrides or {})
    if plant is not None:
        values["plant.kind"] = plant
    if values:
        sc = sc.with_values(values)
    return make_env(sc, seed=seed, **env_kwargs)
