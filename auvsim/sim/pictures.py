"""Pictures of the vehicle for a run folder: the MuJoCo scene rendered off-screen at the
start and the end of a run (``vehicle_start.png``, ``vehicle_end.png``).

Where no off-screen OpenGL backend works (``MUJOCO_GL``: see :mod:`auvsim.plant.physics`),
no picture is written and one warning line says why; plants without a MuJoCo scene (eq. 13,
linearised) have no picture.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.image

from auvsim.plant.physics import VehiclePhysics, render_or_none
from auvsim.plant.plants import Plant
from auvsim.config.scenario import Scenario
from auvsim.sim.task import DepthTask


def vehicle_picture(plant: Plant, path: Path, start_of: tuple[Scenario, float] | None = None,
                    height: int = 360, width: int = 640) -> Path | None:
    """Write a PNG of ``plant``'s vehicle as it is now, or, with ``start_of = (scenario, Ts)``,
    as that scenario's run starts (the episode's own start: trimmed, level, at the initial
    depth; every run resets the vehicle, so this leaves later runs unchanged). Returns the
    path written, or None (no MuJoCo scene, or no OpenGL backend: a warning)."""
    physics = getattr(plant, "physics", None)
    if not isinstance(physics, VehiclePhysics):
        return None
    if start_of is not None:
        scenario, Ts = start_of
        DepthTask(scenario, Ts, delta_limit_rad=float("inf"), preview=1).initialize_episode(physics)
    img = render_or_none(physics, height=height, width=width)
    if img is None:
        return None
    matplotlib.image.imsave(path, img)
    return path
