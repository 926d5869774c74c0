"""Compare finished runs: overlaid PNGs, one Rerun recording with every run, a metrics table.

Usage::

    python experiments/compare_runs.py RUN [RUN ...] --out DIR [--force] [--labels A,B,...] [--debug]

Each RUN is a run folder of ``experiments/depth_change.py`` (its main run is compared; for
a ``paper_reproduction.py`` folder each variant counts as a run). The first run is the
reference: it comes first in every legend and table, and the differences are first minus
each other run. Writes to ``--out`` (atomic, as every run folder): ``compare_*.png``,
``recording.rrd``, ``comparison.txt`` (the table printed) and ``comparison.json``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from auvsim.cli import ArgumentParser, ExitCode, InputError, add_common_args, script_main
from auvsim.results.metrics import Bounds, run_metrics
from auvsim.results.recording import Recorder
from auvsim.results.run_folder import RunFolder, RunStatus, config_text, jsonable, summary_table, write_json
from auvsim.results.runs import compare_figures, load_run


def build_parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(description=__doc__.split("\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path, help="run folders (the first is the reference)")
    ap.add_argument("--out", required=True, type=Path, help="folder to create")
    ap.add_argument("--force", action="store_true", help="replace an existing --out")
    ap.add_argument("--labels", default=None, help="comma-separated labels, one per run (default: folder names)")
    add_common_args(ap)
    return ap


def main(argv: list[str] | None = None) -> int:
    return script_main(build_parser, run, argv)


def run(args: argparse.Namespace, cmd: list[str]) -> int:
    RunFolder.check(args.out, args.force)
    loaded = [load_run(p) for p in args.runs]
    results, metrics = {}, {}
    for run_folder in loaded:
        for variant, result in run_folder.results.items():
            label = run_folder.path.name + (f"/{variant}" if variant else "")
            results[label] = result
            m = run_folder.metrics.get("metrics", run_folder.metrics.get(variant)) if variant == "" \
                else run_folder.metrics.get(variant)
            metrics[label] = m if isinstance(m, dict) else run_metrics(result)
    if not results:
        raise InputError(f"{', '.join(map(str, args.runs))}: no run with arrays to compare")
    if args.labels:
        labels = [s.strip() for s in args.labels.split(",")]
        if len(labels) != len(results) or len(set(labels)) != len(labels):
            raise InputError(f"--labels {args.labels}: needs {len(results)} distinct labels, one per run "
                             f"({', '.join(results)})")
        results = dict(zip(labels, results.values(), strict=False))
        metrics = dict(zip(labels, metrics.values(), strict=False))
    folder = RunFolder(args.out, args.force)
    folder.start({"compare_runs": {"runs": [str(p.resolve()) for p in args.runs], "labels": list(results)}}, 0, cmd)
    status = RunStatus.FAILED
    try:
        compare_figures(results, folder.path)
        prefixes = {label: ("" if i == 0 else f"run{i}_{_slug(label)}/") for i, label in enumerate(results)}
        first = next(iter(results.values()))
        rec = Recorder(folder.path / "recording.rrd", prefixes=list(prefixes.values()),
                       labels={p: lab for lab, p in prefixes.items()},
                       recording_name=f"compare_runs: {', '.join(results)}",
                       properties={"runs": ", ".join(str(p) for p in args.runs)},
                       duration_s=max(r.signals["t"][-1] + r.Ts for r in results.values() if r.n_samples),
                       first_manoeuvre_s=first.scenario.reference.first_manoeuvre_s)
        rec.log_config(config_text({"compare_runs": {"runs": [str(p) for p in args.runs]}}),
                       about="# compare_runs\n\nThe first run is the reference; the others are lighter and thinner.")
        for label, result in results.items():
            rec.log_static(None, Bounds(), prefix=prefixes[label])
            rec.log_samples(result, prefix=prefixes[label])
            rec.log_track(result, prefix=prefixes[label])
        rec.close()
        table = summary_table(metrics, Bounds(theta_rad=_theta_bound(loaded)))
        (folder.path / "comparison.txt").write_text(table + "\n")
        names = list(metrics)
        diffs = {n: {k: metrics[names[0]][k] - metrics[n][k] for k, v in metrics[n].items()
                     if isinstance(v, (int, float)) and not isinstance(v, bool)
                     and isinstance(metrics[names[0]].get(k), (int, float))} for n in names[1:]}
        runs = {n: str(p) for n, p in zip(names, args.runs, strict=False)}
        write_json(folder.path / "comparison.json", {"runs": runs,
                                                     "metrics": jsonable(metrics),
                                                     f"differences_{names[0]}_minus": diffs})
        status = RunStatus.COMPLETED
    finally:
        final = folder.finish(status)
    print(table)
    print(f"{status.value}: wrote {final}")
    return ExitCode.OK


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in label)[:40]


def _theta_bound(loaded) -> float | None:
    for run_folder in loaded:
        for c in run_folder.config.get("controllers", {}).values():
            y_max = c.get("y_max") if isinstance(c, dict) else None
            if isinstance(y_max, list) and len(y_max) == 2 and isinstance(y_max[1], float):
                return float(y_max[1])
    return None


if __name__ == "__main__":
    raise SystemExit(main())
