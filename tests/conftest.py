"""Shared pytest set-up: headless rendering for MuJoCo/dm_control, and the
fixtures several test files use (experiment scripts as modules, scenario files, free ports,
an injected vehicle divergence)."""

from __future__ import annotations

import importlib.util
import socket
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest

from auvsim.paths import EXPERIMENTS_DIR
from auvsim.plant.vehicle import Vehicle, VehicleDiverged


def load_experiment(name: str, module_name: str | None = None) -> ModuleType:
    """``experiments/<name>.py`` loaded as a fresh module (registered in ``sys.modules`` under
    ``module_name``, default ``name``, so that its dataclasses and pickles resolve)."""
    module_name = module_name or name
    spec = importlib.util.spec_from_file_location(module_name, EXPERIMENTS_DIR / f"{name}.py")
    assert spec is not None and spec.loader is not None, f"experiments/{name}.py not found"
    mod = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def experiment_script() -> Callable[..., ModuleType]:
    """:func:`load_experiment`: ``experiment_script("depth_change").main([...])`` runs a script
    in the test process (its command line, its exit code)."""
    return load_experiment


@pytest.fixture
def scenario_file(tmp_path: Path) -> Callable[[str], Path]:
    """Writes TOML text to ``tmp_path/s.toml`` and returns the path."""

    def write(text: str) -> Path:
        p = tmp_path / "s.toml"
        p.write_text(text)
        return p

    return write


@pytest.fixture
def free_port() -> Callable[[], int]:
    """A TCP port on 127.0.0.1 that is free now (the OS's choice)."""

    def port() -> int:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            return int(s.getsockname()[1])

    return port


#: Simulated time (s) at which :func:`diverging_vehicle` makes the MuJoCo vehicle diverge.
DIVERGE_AT_S = 12.0


@pytest.fixture
def diverging_vehicle(monkeypatch: pytest.MonkeyPatch) -> float:
    """Make every MuJoCo vehicle diverge (``VehicleDiverged``) once its clock passes
    ``DIVERGE_AT_S``: a fault injected at the vehicle's own divergence check, so that the run
    folder's diverged path is tested independently of which physical input would blow up a
    given vehicle model (a real free surface no longer lets an upwelling throw it out)."""
    step = Vehicle.step

    def diverging_step(self: Vehicle, n: int = 1) -> None:
        step(self, n)
        if self.data.time >= DIVERGE_AT_S:
            raise VehicleDiverged(self.data.time, "injected by the test: vehicle left the water above the surface")

    monkeypatch.setattr(Vehicle, "step", diverging_step)
    return DIVERGE_AT_S
