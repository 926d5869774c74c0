"""The run folder: what a run writes (config.toml, provenance.json, metrics.json, arrays.npz,
PNGs, recording.rrd), how it ends (:class:`RunStatus`) and how it is never lost or mixed
(:class:`RunFolder`); plus the plain-data helpers and the summary table the scripts share.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from auvsim.cli import InputError
from auvsim.config.scenario import Scenario
from auvsim.results.metrics import Bounds
from auvsim.results.provenance import dumps_toml, update_provenance, write_provenance
from auvsim.sim.closed_loop import RunResult
from mpc import MPCConfig


def jsonable(obj: Any, finite_only: bool = True) -> Any:
    """Plain data: numpy -> Python, tuples -> lists; NaN/inf -> None when ``finite_only``
    (JSON has neither; TOML has both: :func:`tomlable`)."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v, finite_only) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v, finite_only) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist(), finite_only)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) or not finite_only else None
    return obj


def tomlable(obj: Any) -> Any:
    """Plain TOML data: as :func:`jsonable`, with infinities and NaN kept."""
    return jsonable(obj, finite_only=False)


def write_json(path: Path | str, data: Any) -> Path:
    """JSON with NaN/inf written as null (strict JSON readers reject NaN)."""
    Path(path).write_text(json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n")
    return Path(path)


@dataclass(frozen=True)
class RunFiles:
    """Paths a run folder holds."""

    folder: Path
    metrics: Path
    recording: Path | None
    figures: tuple[Path, ...]


#: Unit of each array ``save_arrays`` writes (``signal_<name>`` for the per-sample signals).
ARRAY_UNITS: dict[str, str] = {
    "t": "s", "reference_depth_m": "m", "depth_m": "m", "pitch_rad": "rad", "heave_mps": "m/s",
    "pitch_rate_rad_s": "rad/s", "surge_mps": "m/s", "delta_cmd_rad": "rad", "delta_rad": "rad",
    "delta_rate_rad_s": "rad/s", "depth_meas_m": "m", "pitch_meas_rad": "rad", "pitch_rate_meas_rad_s": "rad/s",
    "heave_meas_mps": "m/s", "epsilon": "1", "qp_status": "code", "qp_iterations": "count", "solve_time_s": "s",
    "step_wall_s": "s", "n_active": "count", "current_down_mps": "m/s", "v_measured_mps": "m/s",
    "position_ned_m": "m (N, E, D)", "quat_nb_wxyz": "1 (w, x, y, z), body FRD -> NED",
    "y_pred": "output units (m for z, rad for theta)", "x_est": "state units (rad, m/s, rad/s, m)",
    "d_est": "disturbance channel units", "innovation": "output units (m for z, rad for theta)",
}


def save_arrays(path: Path | str, result: RunResult) -> Path:
    """The run's arrays as a compressed .npz (for analysis and tests), with ``Ts_s`` (the
    sample time, s), ``output_names``, ``units`` (a JSON object: array name -> unit) and
    ``status_names`` (JSON: status code -> name). :func:`auvsim.results.runs.load_run` reads it back."""
    arrays: dict[str, Any] = {f"signal_{k}": v for k, v in result.signals.items()}
    arrays.update(position_ned_m=result.position_ned_m, quat_nb_wxyz=result.quat_nb_wxyz, y_pred=result.y_pred,
                  x_est=result.x_est, d_est=result.d_est, innovation=result.innovation)
    units = {k: ARRAY_UNITS.get(k.removeprefix("signal_"), "") for k in arrays}
    np.savez_compressed(path, **arrays, Ts_s=np.float64(result.Ts), output_names=np.array(result.output_names),
                        units=np.array(json.dumps(units)),
                        status_names=np.array(json.dumps({str(k): v for k, v in result.status_names.items()})))
    return Path(path)


def truncate_result(result: RunResult, n: int) -> RunResult:
    """The first ``n`` samples of ``result`` (to compare runs on the same window)."""
    if n >= result.n_samples:
        return result
    return dataclasses.replace(
        result, signals={k: v[:n] for k, v in result.signals.items()}, position_ned_m=result.position_ned_m[:n],
        quat_nb_wxyz=result.quat_nb_wxyz[:n], y_pred=result.y_pred[:n], x_est=result.x_est[:n],
        d_est=result.d_est[:n], innovation=result.innovation[:n])


def run_status(result: RunResult) -> "RunStatus":
    """How a run ended: completed, diverged (the plant) or failed (anything else)."""
    if result.error is None:
        return RunStatus.COMPLETED
    return RunStatus.DIVERGED if result.error_stage == "plant" else RunStatus.FAILED


def _cell(v: Any, fmt: str = ".3g") -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else format(v, fmt)
    return str(v)


def summary_table(columns: Mapping[str, Mapping[str, Any]], bounds: Bounds, window_s: float | None = None,
                  model_error: Mapping[str, Any] | None = None) -> str:
    """A plain-text table of the standard metrics of each run (one column per run, the first
    the main run), then the differences first minus each other run."""
    names = list(columns)
    rows: list[tuple[str, list[str]]] = []

    def steps(m: Mapping[str, Any], key: str) -> str:
        vals = [st.get(key) for st in m.get("steps", [])]
        return ", ".join(_cell(v, ".1f" if key == "settling_time_s" else ".2f") for v in vals) or "n/a"

    def add(label: str, key: str | None = None, fn: Any = None, fmt: str = ".3g", diff: bool = True) -> None:
        cells = [(_cell(m.get(key), fmt) if key else fn(m)) for m in columns.values()]
        for other in names[1:]:
            a, b = columns[names[0]].get(key) if key else None, columns[other].get(key) if key else None
            if (diff and isinstance(a, (int, float)) and isinstance(b, (int, float))
                    and math.isfinite(a) and math.isfinite(b)):
                cells.append(format(a - b, "+" + fmt))
            else:
                cells.append("")
        rows.append((label, cells))

    add("samples", "n_samples", fmt="d")
    add("IAE depth [m s]", "iae_depth", fmt=".2f")
    add("max |depth error| [m]", "max_abs_depth_error_m", fmt=".3f")
    add("overshoot, worst step [m]", "overshoot_m", fmt=".3f")
    add("overshoot per step [m]", fn=lambda m: steps(m, "overshoot_m"))
    add("settling per step [s]", fn=lambda m: steps(m, "settling_time_s"))
    add("max |delta| plane [rad]", "max_abs_delta_rad", fmt=".3f")
    add("max |delta rate| cmd [rad/s]", "max_abs_delta_rate_rad_s", fmt=".3f")
    add("max |theta| [rad]", "max_abs_theta_rad", fmt=".3f")
    if bounds.theta_rad is not None:
        add(f"samples |theta| > {bounds.theta_rad:g} rad (soft)",
            fn=lambda m: _count_pct(m.get("constraint_violations", {}).get("theta"), m.get("n_samples")))
    add("max slack epsilon [-]", "max_epsilon", fmt=".2g")
    add("status per sample", fn=lambda m: ", ".join(f"{k} {v}" for k, v in (m.get("qp_status_counts") or {}).items())
        or "n/a")
    add("solve time median / p99 [ms]",
        fn=lambda m: f"{_cell(m.get('solve_time_ms_median'), '.2f')} / {_cell(m.get('solve_time_ms_p99'), '.2f')}")
    header = names + [f"{names[0]} - {n}" for n in names[1:]]
    rows = [(label, cells + [""] * (len(header) - len(cells))) for label, cells in rows]
    width = max(len(r[0]) for r in rows) + 2
    colw = [max([len(h) + 2] + [len(cells[i]) + 2 for _, cells in rows]) for i, h in enumerate(header)]
    rows_out = []
    head = ["".ljust(width)] + [n.rjust(w) for n, w in zip(header, colw, strict=False)]
    rows_out.append("".join(head))
    for label, cells in rows:
        rows_out.append(label.ljust(width) + "".join(c.rjust(w) for c, w in zip(cells, colw, strict=False)))
    if window_s is not None:
        rows_out.append(f"(all columns on the same window: 0 to {window_s:.1f} s)")
    if model_error:
        rows_out.append("MPC model error (model replayed with the applied inputs), RMS: " + ", ".join(
            f"{k} {_cell(v)}" for k, v in model_error.items()))
    return "\n".join(rows_out)


def _count_pct(count: Any, n: Any) -> str:
    if count is None or not n:
        return "n/a"
    return f"{int(count)} ({100.0 * count / n:.1f} %)"


def config_record(scenario: Scenario, controllers: Mapping[str, MPCConfig | Any],
                  extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The resolved configuration of a run: scenario and every controller's settings."""
    rec: dict[str, Any] = {"scenario": scenario.to_dict()}
    rec["controllers"] = {
        name: (tomlable(c.to_mapping()) if hasattr(c, "to_mapping") else {"type": type(c).__name__})
        for name, c in controllers.items()
    }
    if extra:
        rec.update(extra)
    return rec


def config_text(config: Mapping[str, Any]) -> str:
    """TOML text of a resolved configuration (what ``config.toml`` holds)."""
    return dumps_toml(drop_none(config))


def drop_none(obj: Any) -> Any:
    """The mapping without None values (TOML has no null), recursively."""
    if isinstance(obj, Mapping):
        return {k: drop_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list):
        return [drop_none(v) for v in obj if v is not None]
    return obj


class RunStatus(str, enum.Enum):
    """How a run ended (``provenance.json`` key ``status``)."""

    RUNNING = "running"
    COMPLETED = "completed"
    #: the plant diverged: a result (the scenario is beyond what the vehicle survives)
    DIVERGED = "diverged"
    #: a controller, sink or disk failure: the folder is left as OUT.incomplete/
    FAILED = "failed"
    INTERRUPTED = "interrupted"


class RunFolderError(InputError):
    """``--out`` cannot be used (exists without ``--force``, not writable, not a folder)."""


def incomplete_path(out: Path | str) -> Path:
    """Where a failed or interrupted run into ``out`` leaves what it recorded."""
    out = Path(out)
    return out.with_name(out.name + ".incomplete")


class RunFolder:
    """A run folder that is never lost or mixed.

    Everything is written into a temporary folder beside ``out`` (same file system), which
    :meth:`finish` renames into place: ``out`` for a completed (or diverged) run,
    ``out.incomplete`` for a failed or interrupted one. An existing ``out`` is refused
    unless ``force`` (it is then replaced only when the new run completes); an earlier
    good folder is never touched by a run that fails.

    Args:
        out: the run folder to create (the ``--out`` option; named in errors).
        force: replace an existing ``out`` when this run completes.
        option: the option name used in messages.
    """

    @staticmethod
    def check(out: Path | str, force: bool = False, option: str = "--out") -> None:
        """Refuse ``out`` before any work if it cannot be used (see the class docstring)."""
        out = Path(out)
        if out.exists() and not out.is_dir():
            raise RunFolderError(f"{option} {out}: exists and is not a folder")
        if out.exists() and not force:
            raise RunFolderError(f"{option} {out}: already exists (an earlier run); choose another folder "
                                 f"or add --force to replace it")
        parent = out.absolute().parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        if not os.access(parent, os.W_OK | os.X_OK):
            raise RunFolderError(f"{option} {out}: cannot write in {parent}: Permission denied")

    def __init__(self, out: Path | str, force: bool = False, option: str = "--out") -> None:
        self.out = Path(out)
        self.force = force
        self.check(self.out, force, option)
        parent = self.out.absolute().parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self.path = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.", suffix=".partial", dir=parent))
        except OSError as exc:
            raise RunFolderError(f"{option} {self.out}: cannot write in {parent}: {exc.strerror}") from None
        self._t0 = time.perf_counter()
        self.final: Path | None = None

    def start(self, config: Mapping[str, Any], seed: int, argv: list[str] | None = None) -> Path:
        """Write ``config.toml`` and ``provenance.json`` (status ``running``) first."""
        write_provenance(self.path, drop_none(tomlable(config)), seed, argv)
        update_provenance(self.path, status=RunStatus.RUNNING.value, out=str(self.out))
        return self.path

    def finish(self, status: RunStatus, **fields: Any) -> Path:
        """Record the end status and wall time, and rename the folder into place; returns it."""
        try:
            update_provenance(self.path, status=status.value, wall_time_s=round(time.perf_counter() - self._t0, 3),
                              ended_utc=datetime.now(timezone.utc).isoformat(timespec="seconds"), **jsonable(fields))
        except OSError as exc:  # a full disk: the folder is still moved where it belongs
            print(f"warning: {self.path / 'provenance.json'}: end status not written: {exc.strerror}",
                  file=sys.stderr)
        if status in (RunStatus.COMPLETED, RunStatus.DIVERGED):
            target = self.out
            if target.exists():  # --force: swap, then drop the old folder
                old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".replaced", dir=self.path.parent))
                os.replace(target, old / target.name)
                os.replace(self.path, target)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(self.path, target)
        else:
            target = incomplete_path(self.out)
            if target.exists():  # an earlier incomplete attempt at the same folder
                shutil.rmtree(target)
            os.replace(self.path, target)
        self.final = target
        return target


def start_run_folder(out_dir: Path | str, config: Mapping[str, Any], seed: int, argv: list[str] | None = None) -> Path:
    """Create the run folder in place and write config.toml and provenance.json first
    (for the sweep's per-run folders; the experiment scripts use :class:`RunFolder`)."""
    out = Path(out_dir)
    write_provenance(out, drop_none(tomlable(config)), seed, argv)
    return out
