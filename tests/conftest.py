"""Shared pytest set-up: repository paths, fault injection (MUJOCO_GL: auvsim.plant.physics)."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """Absolute path of the repository root."""
    return REPO_ROOT


#: Simulated time (s) at which :func:`diverging_vehicle` makes the MuJoCo vehicle diverge.
DIVERGE_AT_S = 12.0


@pytest.fixture
def diverging_vehicle(monkeypatch: pytest.MonkeyPatch) -> float:
    """Make every MuJoCo vehicle diverge (``VehicleDiverged``) once its clock passes
    ``DIVERGE_AT_S``: a fault injected at the vehicle's own divergence check, so that the run
    folder's diverged path is tested independently of which physical input would blow up a
    given vehicle model (a real free surface no longer lets an upwelling throw it out)."""
    from auvsim.vehicle import Vehicle, VehicleDiverged

    step = Vehicle.step

    def diverging_step(self: Vehicle, n: int = 1) -> None:
        step(self, n)
        if self.data.time >= DIVERGE_AT_S:
            raise VehicleDiverged(self.data.time, "injected by the test: vehicle left the water above the surface")

    monkeypatch.setattr(Vehicle, "step", diverging_step)
    return DIVERGE_AT_S
