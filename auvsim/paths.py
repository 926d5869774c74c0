"""The repository's folders and shipped files: the one place that knows where they are.

Every module, script, benchmark and test that needs a path of the checkout takes it from
here (``Path(__file__).parents[...]`` arithmetic breaks each time a module moves).
"""

from __future__ import annotations

from pathlib import Path

#: The repository root (the folder holding ``pyproject.toml``, ``models/``, ``experiments/``).
REPO_ROOT: Path = Path(__file__).resolve().parents[1]
#: One folder per vehicle (``models/<name>/``: scene.xml, MJCF, hydro.toml, README).
MODELS_DIR: Path = REPO_ROOT / "models"
#: The top-level scene of ``models/`` (the default world: its ``<option gravity>`` is the water's g).
MODELS_SCENE: Path = MODELS_DIR / "scene.xml"
#: The experiment scripts.
EXPERIMENTS_DIR: Path = REPO_ROOT / "experiments"
#: The shipped scenarios and the controller tuning (``controller.toml``).
CONFIG_DIR: Path = EXPERIMENTS_DIR / "configs"
#: The shipped study files.
STUDY_CONFIG_DIR: Path = CONFIG_DIR / "studies"
#: The MPC tuning every experiment uses.
CONTROLLER_TOML: Path = CONFIG_DIR / "controller.toml"


def config_file(name: str) -> Path:
    """A shipped configuration file, ``experiments/configs/<name>`` (not checked for existence)."""
    return CONFIG_DIR / name
