"""Reading run folders back: :func:`load_run` returns what a run recorded.

A run folder (``experiments/depth_change.py --out``, ``paper_reproduction.py``) holds
``config.toml``, ``provenance.json``, ``metrics.json`` and ``arrays.npz`` (or one
``arrays_<variant>.npz`` per variant). :func:`load_run` gives them back as plain data and
each variant as a :class:`auvsim.sim.closed_loop.RunResult` (to re-plot or re-record it).
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from auvsim.cli import InputError
from auvsim.sim.closed_loop import SIGNALS, RunResult
from auvsim.config.scenario import Scenario, ScenarioError, scenario_from_mapping


@dataclass(frozen=True)
class LoadedRun:
    """A run folder read back.

    path: the folder; config: ``config.toml`` (the resolved configuration); metrics:
    ``metrics.json``; provenance: ``provenance.json`` (status, seed, versions, revision);
    arrays: per variant (``""`` for ``arrays.npz``, else the ``<variant>`` of
    ``arrays_<variant>.npz``) the arrays by name (SI units, see ``units``); units: per
    array name its unit; scenario: the scenario the run flew.
    """

    path: Path
    config: Mapping[str, Any]
    metrics: Mapping[str, Any]
    provenance: Mapping[str, Any]
    arrays: Mapping[str, Mapping[str, np.ndarray]]
    units: Mapping[str, str]
    scenario: Scenario
    results: Mapping[str, RunResult] = field(repr=False)

    @property
    def status(self) -> str:
        return str(self.provenance.get("status", "unknown"))


def _read(path: Path, what: str) -> Any:
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError(f"{path}: {what} not found (is {path.parent} a run folder?)") from None
    try:
        return tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not valid {path.suffix[1:].upper()}: {exc}") from None


def _result(arrays: Mapping[str, np.ndarray], scenario: Scenario, name: str) -> RunResult:
    names = tuple(str(v) for v in arrays["output_names"]) if "output_names" in arrays else ("z", "theta")
    status = {int(k): v for k, v in json.loads(str(arrays["status_names"])).items()} if "status_names" in arrays else {}
    return RunResult(
        scenario=scenario, plant_name=scenario.plant.kind, controller_name=scenario.controller.kind,
        Ts=float(arrays["Ts_s"]), output_names=names, status_names=status,
        signals={k: arrays[f"signal_{k}"] for k in SIGNALS if f"signal_{k}" in arrays},
        position_ned_m=arrays["position_ned_m"], quat_nb_wxyz=arrays["quat_nb_wxyz"], y_pred=arrays["y_pred"],
        x_est=arrays["x_est"], d_est=arrays["d_est"], innovation=arrays["innovation"], wall_time_s=float("nan"),
        extras={"variant": name})


def load_run(path: Path | str) -> LoadedRun:
    """The configuration, metrics, provenance and arrays of the run folder ``path``.

    Raises :class:`auvsim.cli.InputError` naming the file when the folder is not a run
    folder or a file is unreadable. Folders written before arrays carried ``Ts_s`` cannot
    be turned into results (their ``results`` is empty).
    """
    folder = Path(path)
    if not folder.is_dir():
        raise InputError(f"{folder}: not a run folder (no such folder)")
    config = _read(folder / "config.toml", "config.toml")
    metrics = _read(folder / "metrics.json", "metrics.json")
    provenance = _read(folder / "provenance.json", "provenance.json")
    try:
        scenario = scenario_from_mapping(config["scenario"], source=f"{folder / 'config.toml'} [scenario]")
    except (KeyError, ScenarioError) as exc:
        raise InputError(f"{folder / 'config.toml'}: no valid [scenario] table: {exc}") from None
    arrays: dict[str, dict[str, np.ndarray]] = {}
    units: dict[str, str] = {}
    for f in sorted(folder.glob("arrays*.npz")):
        name = "" if f.stem == "arrays" else f.stem.removeprefix("arrays_")
        with np.load(f) as z:
            arrays[name] = {k: z[k] for k in z.files}
        if "units" in arrays[name]:
            units.update(json.loads(str(arrays[name]["units"])))
    if not arrays:
        raise InputError(f"{folder}: no arrays.npz (is it a run folder?)")
    results = {k: _result(a, scenario, k) for k, a in arrays.items() if "Ts_s" in a}
    return LoadedRun(folder, config, metrics, provenance, arrays, units, scenario, results)


#: (file name, signal, y label) of the overlaid comparison figures
COMPARE_FIGURES: tuple[tuple[str, str, str], ...] = (
    ("compare_depth.png", "depth_m", "depth z [m], down +"),
    ("compare_delta.png", "delta_rad", "plane angle delta [rad]"),
    ("compare_pitch.png", "pitch_rad", "pitch theta [rad], nose-up +"),
    ("compare_heave.png", "heave_mps", "heave w [m/s]"),
)


def compare_figures(results: Mapping[str, RunResult], out_dir: Path | str) -> list[Path]:
    """Overlaid PNGs of the labelled runs (the first drawn solid and on top); depth axis down."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    paths = []
    for fname, sig, ylabel in COMPARE_FIGURES:
        fig, ax = plt.subplots(figsize=(8, 3.6), dpi=110)
        for i, (label, res) in enumerate(results.items()):
            s = res.signals
            ax.plot(s["t"], s[sig], color=f"C{i}", lw=2.0 if i == 0 else 1.2, ls="-" if i == 0 else "--",
                    label=label, zorder=10 - i)
            if i == 0 and sig == "depth_m":
                ax.plot(s["t"], s["reference_depth_m"], "k:", lw=1.0, label="reference r")
        if sig == "depth_m":
            ax.invert_yaxis()
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
        fig.tight_layout()
        fig.savefig(out / fname)
        plt.close(fig)
        paths.append(out / fname)
    return paths


def recording_of(path: Path | str) -> tuple[Path, float | None]:
    """The ``.rrd`` of a run folder (or the file itself) and the time of the first
    manoeuvre (s, the first reference step of the run's scenario; None when the run has
    no step or no readable ``config.toml`` beside the file).

    Raises :class:`auvsim.cli.InputError` naming the path when there is no recording.
    """
    p = Path(path)
    rrd = p if p.suffix == ".rrd" else p / "recording.rrd"
    if not rrd.is_file():
        raise InputError(f"{rrd}: no recording (expected a run folder with recording.rrd, or an .rrd file)")
    config_path = rrd.parent / "config.toml"
    if not config_path.is_file():
        return rrd, None
    table = _read(config_path, "config.toml").get("scenario")
    if not isinstance(table, Mapping):
        return rrd, None
    try:
        reference = scenario_from_mapping(table, source=f"{config_path} [scenario]").reference
    except ScenarioError as exc:
        raise InputError(f"{config_path}: no valid [scenario] table: {exc}") from None
    return rrd, reference.first_manoeuvre_s
