"""Building blocks the experiment scripts share: factories and the run folder.

* :func:`build_controller` - the controller a scenario names, on the eq. 13 model.
* :func:`build_plant` - the plant a scenario names: ``paper`` (eq. 13 itself),
  ``linearized`` (the MuJoCo vehicle's own linearisation at the scenario's trim) or
  ``mujoco`` (the full vehicle).
* :func:`write_run` - metrics.json, PNGs, recording.rrd, config.toml and provenance.json.

The controller always uses eq. 13 (that is the point of the study); only the plant changes.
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
from pathlib import Path
from typing import Any

import numpy as np

from auvsim.closed_loop import RunResult
from auvsim.plant.timing import whole_multiple
from auvsim.metrics import Bounds
from auvsim.plants import LinearPlant, Plant
from datetime import datetime, timezone

from auvsim.cli import InputError
from auvsim.provenance import REPO_ROOT, dumps_toml, update_provenance, write_provenance
from auvsim.scenario import Scenario, ScenarioError
from mpc import MPCConfig, load_controller_configs, paper_model

CONFIG_DIR = REPO_ROOT / "experiments" / "configs"


def resolve_config_path(scenario: Scenario, name: str) -> Path:
    """A file named by a scenario: beside the scenario file first, then experiments/configs."""
    candidates = []
    if scenario.source and not scenario.source.startswith("<"):
        candidates.append(Path(scenario.source).parent / name)
    candidates.append(CONFIG_DIR / name)
    for c in candidates:
        if c.is_file():
            return c
    raise ScenarioError(f"{scenario.source}: key 'controller.config' = {name!r}: file not found in "
                        f"{', '.join(str(c.parent) for c in candidates)}")


def controller_config(scenario: Scenario, variant: str | None = None) -> MPCConfig:
    """The MPC tuning of ``scenario`` (its controller file, variant table and overrides)."""
    spec = scenario.controller
    path = resolve_config_path(scenario, spec.config)
    configs = load_controller_configs(str(path))
    cfg = configs[variant or spec.variant]
    if spec.overrides:
        merged = {**cfg.to_mapping(), **dict(spec.overrides)}
        cfg = MPCConfig.from_mapping(merged, source=f"{scenario.source} [controller.overrides]")
    return cfg


def controller_bounds(cfg: MPCConfig, output_names: tuple[str, ...]) -> Bounds:
    """The symmetric physical bounds of a config, for metrics and plots (None if unbounded)."""

    def sym(lo: Any, hi: Any, j: int = 0) -> float | None:
        lo_v = float(np.ravel(lo)[j] if np.ndim(lo) else lo)
        hi_v = float(np.ravel(hi)[j] if np.ndim(hi) else hi)
        if math.isinf(hi_v) and math.isinf(lo_v):
            return None
        return min(abs(lo_v), abs(hi_v))

    theta = None
    if "theta" in output_names:
        j = output_names.index("theta")
        theta = sym(cfg.y_min, cfg.y_max, j) if np.ndim(cfg.y_max) <= 1 else None
    return Bounds(delta_rad=sym(cfg.u_min, cfg.u_max), delta_rate_rad_s=sym(cfg.rate_min, cfg.rate_max),
                  theta_rad=theta)


def build_controller(scenario: Scenario, kind: str | None = None, variant: str | None = None) -> Any:
    """The controller of ``scenario`` (``kind`` / ``variant`` override the scenario's)."""
    from mpc import MPC, AnalyticMPC

    kind = kind or scenario.controller.kind
    model = paper_model(outputs=("z", "theta"), measured_disturbance=scenario.disturbance.measured)
    if kind == "mpc":
        return MPC(model, controller_config(scenario, variant))
    if kind == "mpc_unconstrained":
        return AnalyticMPC(model, controller_config(scenario, "unconstrained"))
    if kind == "pid":
        from mpc.pid import CascadedPID

        # The PID samples at the MPC's Ts unless its table says otherwise.
        table = {"Ts": controller_config(scenario).Ts, **dict(scenario.controller.pid)}
        return CascadedPID.from_mapping(table, model=model, source=f"{scenario.source} [controller.pid]")
    raise ScenarioError(f"{scenario.source}: key 'controller.kind' = {kind!r} is not mpc, mpc_unconstrained or pid")


def paper_plant() -> LinearPlant:
    """Eq. 13 itself as the plant (U = 5 m/s, from its last row dz/dt = -U theta + w)."""
    model = paper_model(outputs=("z",))
    A = np.asarray(model.A)
    return LinearPlant(A, np.asarray(model.B)[:, 0], speed_mps=-A[3, 0], name="paper")


def build_plant(scenario: Scenario, kind: str | None = None, physics_dt_s: float | None = None) -> Plant:
    """The plant of ``scenario`` (``kind`` overrides ``plant.kind``)."""
    kind = kind or scenario.plant.kind
    if kind == "paper":
        return paper_plant()
    from auvsim.trim import TrimError

    try:
        if kind == "linearized":
            from auvsim.mujoco_plant import linearized_plant

            return linearized_plant(scenario)
        if kind == "mujoco":
            from auvsim.mujoco_plant import MujocoPlant

            plant = MujocoPlant.from_scenario(scenario, physics_dt_s=physics_dt_s)
            # a scenario the vehicle cannot trim in is rejected here, before any run
            plant.vehicle.trim(scenario.plant.speed_mps, scenario.reference.initial_depth_m
                               + scenario.plant.initial_depth_offset_m)
            return plant
    except TrimError as exc:
        p = scenario.plant
        keys = ", ".join(f"plant.{k} = {getattr(p, k)}" for k in ("speed_mps", "buoyancy_offset_N", "cg_cb_distance_m")
                         if getattr(p, k) is not None)
        raise ScenarioError(
            f"{scenario.source}: the vehicle cannot fly level with keys {keys} at depth "
            f"{scenario.reference.initial_depth_m + p.initial_depth_offset_m} m: {' '.join(str(exc).split())}") from None
    raise ScenarioError(f"{scenario.source}: key 'plant.kind' = {kind!r} is not paper, linearized or mujoco")


def vehicle_drawing(name: str | None = None) -> Any:
    """The shapes of vehicle ``name`` (default: the default vehicle) for the Rerun 3D view."""
    from auvsim.mujoco_plant import vehicle_drawing as drawing

    return drawing() if name is None else drawing(name)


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
    ``status_names`` (JSON: status code -> name). :func:`auvsim.runs.load_run` reads it back."""
    arrays = {f"signal_{k}": v for k, v in result.signals.items()}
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


def fly(scenario: Scenario, plant: Plant, controller: Any, seed: int, recorder: Any = None, prefix: str = "",
        stop: Any = None, batch: int = 50, send_every: int = 250) -> RunResult:
    """:func:`run_closed_loop` with its samples streamed to ``recorder`` as the run goes and a
    stop request (``stop.requested``, polled every ``batch`` samples) honoured.

    Samples are sent in batches of ``send_every`` (fewer, larger column batches cost less
    per sample) and flushed to the file at most every 0.2 s of wall time; at a stop,
    everything recorded so far is sent first. An exception raised while streaming (a
    stop, a full disk) or a second Ctrl-C carries the samples so far as its ``result``.
    """
    from auvsim.cli import Interrupted
    from auvsim.closed_loop import run_closed_loop

    sent = [0]
    last: list[RunResult | None] = [None]

    def send(partial: RunResult, k_end: int) -> None:
        if recorder is not None and k_end > sent[0]:
            recorder.log_samples(partial, sent[0], k_end, prefix=prefix)
            sent[0] = k_end
            recorder.flush(every_s=0.2)  # on disk within 0.2 s of wall time

    def on_sample(k_end: int, partial: RunResult) -> None:
        last[0] = partial
        try:
            stopping = stop is not None and stop.requested
            if stopping or k_end - sent[0] >= send_every or k_end == partial.n_samples and partial.error:
                send(partial, k_end)
            if stopping:
                raise Interrupted(stop.signal_name)
        except BaseException as exc:
            exc.result = partial  # type: ignore[attr-defined]
            raise

    try:
        result = run_closed_loop(scenario, plant, controller, seed=seed, on_sample=on_sample, flush_every=batch)
        send(result, result.n_samples)
    except BaseException as exc:
        if getattr(exc, "result", None) is None and last[0] is not None:
            exc.result = last[0]  # type: ignore[attr-defined]
        if recorder is not None and getattr(exc, "result", None) is not None:
            try:
                send(exc.result, exc.result.n_samples)  # type: ignore[attr-defined]
                recorder.log_track(exc.result, prefix=prefix)  # type: ignore[attr-defined]
            except Exception:
                pass
        raise
    if recorder is not None:
        recorder.log_track(result, prefix=prefix)
    return result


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
            cells.append(format(a - b, "+" + fmt) if diff and isinstance(a, (int, float)) and isinstance(b, (int, float))
                         and math.isfinite(a) and math.isfinite(b) else "")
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
    head = ["".ljust(width)] + [n.rjust(w) for n, w in zip(header, colw)]
    rows_out.append("".join(head))
    for label, cells in rows:
        rows_out.append(label.ljust(width) + "".join(c.rjust(w) for c, w in zip(cells, colw)))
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


def config_record(scenario: Scenario, controllers: Mapping[str, MPCConfig | Any], extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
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


def load_run_scenario(path: Path | str) -> tuple[Scenario, int | None]:
    """A scenario TOML, or a run folder's ``config.toml`` (then with the recorded seed).

    From a ``config.toml`` the recorded controller settings are applied as overrides, so
    the run is re-flown with the tuning it had, whatever ``controller.toml`` says now.
    """
    from auvsim.scenario import load_scenario, read_toml, scenario_from_mapping

    data = read_toml(path, ScenarioError, "scenario")
    if "scenario" not in data or "controllers" not in data:
        return load_scenario(path), None
    sc = dict(data["scenario"])
    ctrl = dict(sc.get("controller", {}))
    kind = ctrl.get("kind", "mpc")
    recorded = data["controllers"].get(kind)
    if isinstance(recorded, Mapping) and "type" not in recorded:
        ctrl["pid" if kind == "pid" else "overrides"] = dict(recorded)
    sc["controller"] = ctrl
    seed = data.get("seed")
    return scenario_from_mapping(sc, source=f"{path} [scenario]"), int(seed) if isinstance(seed, int) else None


def apply_options(scenario: Scenario, values: Mapping[str, Any], keys: Mapping[str, str]) -> Scenario:
    """``scenario`` with command-line ``values`` (by option, None = not given) set at their
    scenario ``keys``; a bad value is an :class:`InputError` naming the option."""
    for option, value in values.items():
        if value is None:
            continue
        try:
            scenario = scenario.with_values({keys[option]: value})
        except ScenarioError as exc:
            msg = str(exc)
            if msg.startswith(f"{scenario.source}: "):
                msg = msg[len(scenario.source) + 2:]
            raise InputError(f"{option} {value}: {msg}") from None
    return scenario


def check_duration(scenario: Scenario, Ts: float, option: str | None = None) -> None:
    """The run's duration must be a whole number of control samples ``Ts`` (s)."""
    d = scenario.run.duration_s
    n = whole_multiple(d, Ts)
    if n is None or n < 1:
        where = f"{option} {d:g}" if option else f"{scenario.source}: key 'run.duration_s' = {d:g}"
        raise InputError(f"{where}: must be a whole number (>= 1) of control samples Ts = {Ts:g} s")


def controller_bounds_of(scenario: Scenario, controller: Any) -> tuple[Any, Bounds]:
    """The configuration and physical bounds of the controller that flies (MPC or PID)."""
    kind = scenario.controller.kind
    if kind == "pid":
        cfg = controller.config
        return cfg, Bounds(delta_rad=cfg.delta_limit_rad, delta_rate_rad_s=cfg.delta_rate_limit_rad_s,
                           theta_rad=cfg.pitch_limit_rad)
    cfg = controller_config(scenario, "unconstrained" if kind == "mpc_unconstrained" else None)
    return cfg, controller_bounds(cfg, tuple(controller.model.output_names))
