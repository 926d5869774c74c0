"""Figures of a study: robustness heatmaps and the Rerun recording of chosen runs.

Heatmaps (``heatmap_<metric>_<plant>.png``): one panel per controller over the two
heatmap axes, cells the mean over the completed runs at that point (seeds and any other
grid keys). A cell whose runs completed but never settled (the metric is undefined, e.g.
the steady offset or settling time) is hatched grey and labelled ``never settled``; a cell
with failed or diverged runs keeps the value of the runs that completed and is annotated
with the count (``2 failed``, ``1 div``); a cell with no completed run is drawn with a red
cross. The colour bar carries the metric's unit.

Recording: up to ``output.record_runs`` runs are re-flown in the driver with their seed
and overrides (deterministic, so they are the sweep's runs) and overlaid on one timeline:
for an attribution study one run per role (nominal, each source, all: the first
controller's first seed), else runs spread evenly over the plan; plus the worst run (largest IAE) of each
controller.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvsim.study.plan import METRIC_UNITS, PlannedRun, Study
from auvsim.study.store import RunRecord, RunStatus
from auvsim.study.tables import scalar_metrics, write_csv
from auvsim.results.run_folder import config_text
from auvsim.sim.factories import build_controller, build_plant
from auvsim.results.metrics import run_metrics
from auvsim.results.recording import write_runs
from auvsim.sim.factories import physical_bounds


def heatmap_grids(study: Study, records: Sequence[RunRecord], metric: str, plant: str
                  ) -> tuple[list[Any], list[Any], dict[str, dict[str, np.ndarray]]]:
    """(x values, y values, {controller: {"mean", "n_ok", "n_failed", "n_diverged", "n_unsettled"}})
    where each array is (ny, nx)."""
    assert study.output.heatmap_axes is not None
    kx, ky = study.output.heatmap_axes
    xs = list(dict(study.grid)[kx])
    ys = list(dict(study.grid)[ky])
    jx = {json.dumps(v, sort_keys=True): i for i, v in enumerate(xs)}
    jy = {json.dumps(v, sort_keys=True): i for i, v in enumerate(ys)}
    sums: dict[str, dict[str, np.ndarray]] = {}
    for r in records:
        if r.plant != plant or "grid" not in r.tags:
            continue
        o = r.overrides
        if kx not in o or ky not in o:
            continue
        i, j = jx.get(json.dumps(o[kx], sort_keys=True)), jy.get(json.dumps(o[ky], sort_keys=True))
        if i is None or j is None:
            continue
        g = sums.setdefault(r.controller, {k: np.zeros((len(ys), len(xs))) for k in
                                           ("sum", "n_val", "n_ok", "n_failed", "n_diverged", "n_unsettled")})
        if r.status is RunStatus.FAILED:
            g["n_failed"][j, i] += 1
            continue
        if r.status is RunStatus.DIVERGED:
            g["n_diverged"][j, i] += 1
            continue
        g["n_ok"][j, i] += 1
        s = scalar_metrics(r)
        v = s[metric]
        if math.isnan(v):
            g["n_unsettled"][j, i] += s["unsettled"] == 1.0
        else:
            g["sum"][j, i] += v
            g["n_val"][j, i] += 1
    out = {}
    for c, g in sums.items():
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(g["n_val"] > 0, g["sum"] / np.maximum(g["n_val"], 1), np.nan)
        out[c] = {"mean": mean, **{k: g[k] for k in ("n_ok", "n_failed", "n_diverged", "n_unsettled")}}
    return xs, ys, out


def _tick(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def write_heatmaps(study: Study, records: Sequence[RunRecord], out: Path) -> list[Path]:
    """heatmap_<metric>_<plant>.png: one panel per controller, a shared colour scale."""
    if study.output.heatmap_axes is None:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for plant in study.all_plants:
        for metric in study.output.heatmap_metrics:
            xs, ys, grids = heatmap_grids(study, records, metric, plant)
            ctrls = [c for c in study.all_controllers if c in grids]
            if not ctrls:
                continue
            fig = _heatmap_figure(plt, study, plant, metric, xs, ys, [(c, grids[c]) for c in ctrls])
            path = out / f"heatmap_{metric}_{plant}.png"
            fig.savefig(path, dpi=110)
            plt.close(fig)
            paths.append(path)
    return paths


def _color_range(panels: Sequence[tuple[str, Mapping[str, np.ndarray]]]) -> tuple[float, float]:
    """(vmin, vmax) of the finite cell means of every panel ((0, 1) without any; never equal)."""
    finite = np.concatenate([g["mean"][np.isfinite(g["mean"])] for _, g in panels])
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if vmax == vmin:
        vmax = vmin + 1e-12
    return vmin, vmax


def _heatmap_figure(plt: Any, study: Study, plant: str, metric: str, xs: Sequence[Any], ys: Sequence[Any],
                    panels: Sequence[tuple[str, Mapping[str, np.ndarray]]]) -> Any:
    """The figure of ``metric`` on ``plant``: one panel per (controller, grid), a shared
    colour bar with the metric's unit."""
    assert study.output.heatmap_axes is not None
    kx, ky = study.output.heatmap_axes
    vmin, vmax = _color_range(panels)
    fig, axes = plt.subplots(1, len(panels), figsize=(4.4 * len(panels) + 1.4, 4.0), squeeze=False,
                             constrained_layout=True)
    im = None
    for ax, (c, g) in zip(axes[0], panels, strict=False):
        im = _heatmap_panel(ax, g, xs, ys, (kx, ky), f"{c} on {plant}", (vmin, vmax))
    unit = METRIC_UNITS.get(metric, "")
    assert im is not None  # ctrls is never empty (a study names at least one controller)
    fig.colorbar(im, ax=axes[0].tolist(), label=f"{metric} [{unit}]" if unit else metric)
    fig.suptitle(f"{study.name}: {metric} on {plant} (mean over completed runs)\nhatched: completed but never "
                 "settled (undefined); 'N failed' / 'N div': runs not completed, left out of the value; "
                 "red x: no run completed", fontsize=8)
    return fig


def _heatmap_panel(ax: Any, g: Mapping[str, np.ndarray], xs: Sequence[Any], ys: Sequence[Any],
                   axis_keys: tuple[str, str], title: str, vrange: tuple[float, float]) -> Any:
    """One controller's panel: the cell means as an image, every cell annotated; returns the image."""
    vmin, vmax = vrange
    im = ax.imshow(g["mean"], origin="lower", aspect="auto", cmap="viridis", vmin=vmin, vmax=vmax)
    ax.set_xticks(range(len(xs)), [_tick(v) for v in xs])
    ax.set_yticks(range(len(ys)), [_tick(v) for v in ys])
    ax.set_xlabel(axis_keys[0])
    ax.set_ylabel(axis_keys[1])
    ax.set_title(title)
    for j in range(len(ys)):
        for i in range(len(xs)):
            _annotate_cell(ax, g, i, j, vrange)
    return im


def _cell_notes(g: Mapping[str, np.ndarray], i: int, j: int) -> list[str]:
    """The runs of cell (i, j) left out of its value: ``N failed``, ``N div``."""
    notes = []
    if g["n_failed"][j, i]:
        notes.append(f"{int(g['n_failed'][j, i])} failed")
    if g["n_diverged"][j, i]:
        notes.append(f"{int(g['n_diverged'][j, i])} div")
    return notes


def _annotate_cell(ax: Any, g: Mapping[str, np.ndarray], i: int, j: int, vrange: tuple[float, float]) -> None:
    """Label cell (i, j): its value, or hatched ``never settled``, a red cross (no run
    completed) or ``n/a``; with the runs left out."""
    v = g["mean"][j, i]
    notes = _cell_notes(g, i, j)
    if np.isfinite(v):
        text = f"{v:.3g}"
        color = "white" if v < 0.5 * (vrange[0] + vrange[1]) else "black"
    elif g["n_unsettled"][j, i]:
        from matplotlib.patches import Rectangle

        ax.add_patch(Rectangle((i - 0.5, j - 0.5), 1, 1, facecolor="0.8", hatch="///", edgecolor="0.45", linewidth=0))
        text, color = "never\nsettled", "black"
    elif g["n_ok"][j, i] == 0 and notes:
        ax.plot(i, j, marker="x", color="red", markersize=14, markeredgewidth=2.5)
        text, color = "", "red"
    else:
        text, color = "n/a", "0.4"
    if notes:
        text = (text + "\n" if text else "") + ", ".join(notes)
        color = "red" if not np.isfinite(v) else color
    ax.text(i, j, text, ha="center", va="center", color=color, fontsize=6.5)


def choose_recorded(study: Study, specs: Sequence[PlannedRun], records: Mapping[str, RunRecord]) -> list[int]:
    """Indices (into ``specs``) of the runs to re-fly into the recording (see module docstring)."""
    cap = study.output.record_runs
    if cap <= 0:
        return []
    usable = [i for i, s in enumerate(specs)
              if s.id in records and records[s.id].status in (RunStatus.OK, RunStatus.DIVERGED)]
    chosen = _one_per_attribution_role(study, specs, usable) if study.attribution is not None else []
    if not chosen:
        chosen = _spread(usable, cap)
    worst = _worst_per_controller(study, specs, records, usable)
    picked = list(dict.fromkeys(chosen[: max(0, cap - len(worst))] + worst + chosen))[:cap]
    return sorted(picked)


def _one_per_attribution_role(study: Study, specs: Sequence[PlannedRun], usable: Sequence[int]) -> list[int]:
    """One run per attribution role (nominal, each source, all): the first controller's
    first seed; sorted indices."""
    order = {c: k for k, c in enumerate(study.all_controllers)}
    seen: set[str] = set()
    chosen: list[int] = []
    for i in sorted(usable, key=lambda i: (order.get(specs[i].controller, 99), specs[i].seed, i)):
        for t in specs[i].tags:
            if t.startswith("attribution/") and t not in seen:
                seen.add(t)
                chosen.append(i)
    return sorted(set(chosen))


def _spread(usable: Sequence[int], cap: int) -> list[int]:
    """At most ``cap`` of ``usable``, spread evenly over it (first and last included)."""
    if len(usable) <= cap:
        return list(usable)
    return [usable[int(round(k * (len(usable) - 1) / max(1, cap - 1)))] for k in range(cap)]


def _worst_per_controller(study: Study, specs: Sequence[PlannedRun], records: Mapping[str, RunRecord],
                          usable: Sequence[int]) -> list[int]:
    """The run of largest IAE of each controller (none for a controller without a value)."""
    worst: list[int] = []
    for ctrl in study.all_controllers:
        cand = [(scalar_metrics(records[specs[i].id])["iae_depth"], i) for i in usable if specs[i].controller == ctrl]
        cand = [(v, i) for v, i in cand if not math.isnan(v)]
        if cand:
            worst.append(max(cand)[1])
    return worst


def write_recording(study: Study, specs: Sequence[PlannedRun], records: Mapping[str, RunRecord],
                    out: Path) -> Path | None:
    """Re-fly the chosen runs and overlay them in ``recording.rrd``; index in recording_index.csv."""
    from auvsim.sim.closed_loop import run_closed_loop

    idx = choose_recorded(study, specs, records)
    if not idx:
        return None
    try:  # the vehicle's shapes for the 3D view (any plant: they show the attitude)
        from auvsim.plant.mujoco_plant import vehicle_drawing

        drawing = vehicle_drawing()
    except Exception:  # MuJoCo unavailable: plots only
        drawing = None
    results, bounds, rows, drawings = {}, {}, [], {}
    for i in idx:
        s = specs[i]
        scenario = study.base.with_values(s.overrides_dict)
        base_row = {"index": i, "id": s.id, "plant": s.plant, "controller": s.controller, "seed": s.seed,
                    "overrides": json.dumps(s.overrides_dict, sort_keys=True)}
        try:
            result = run_closed_loop(scenario, build_plant(scenario, s.plant), build_controller(scenario, s.controller),
                                     seed=s.seed)
        except Exception as exc:  # recorded in the index, the recording goes on
            rows.append({"prefix": "", **base_row, "reproduced": False, "note": f"re-run failed: {exc}"})
            continue
        prefix = f"runs/{i:04d}/"
        b = physical_bounds(scenario, result.output_names)
        results[prefix], bounds[prefix], drawings[prefix] = result, b, drawing
        m = run_metrics(result, b)
        stored = (records[s.id].metrics or {}).get("iae_depth")
        same = stored is not None and math.isclose(m["iae_depth"], stored, rel_tol=1e-9, abs_tol=1e-12)
        rows.append({"prefix": prefix, **base_row, "reproduced": same, "note": ";".join(s.tags)})
    write_csv(out / "recording_index.csv", rows)
    if not results:
        return None
    text = config_text({"recording": {"study": study.name, "runs": {r["prefix"]: {
        "id": r["id"], "plant": r["plant"], "controller": r["controller"], "seed": r["seed"],
        "overrides": r["overrides"]} for r in rows if r["prefix"]}}})
    return write_runs(out / "recording.rrd", results, text, drawings, bounds)
