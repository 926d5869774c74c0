"""Robustness study: grids, Monte Carlo, attribution and the plant ladder over scenario values.

Usage::

    python experiments/mismatch_sweep.py --config experiments/configs/studies/smoke.toml --out runs/smoke
        [--workers N | --scheduler tcp://HOST:8786 [--connect-timeout S] [--no-worker-timeout S]] [--batch B]
        [--max-runs K] [--retry-failed] [--new-generation] [--max-plan N]
        [--dry-run] [--summarize-only] [--no-progress]

Flies every run of the study (auvsim/study/plan.py documents the file) that ``--out`` does
not hold yet, on a local process pool with all cores (``--workers``) or on a Dask cluster
(``--scheduler``), storing one record per finished run under ``OUT/results/``; then writes
the tables, heatmaps and a Rerun recording of a few runs (auvsim/study/sweep.py lists the
files). The whole plan is validated before anything runs. Interrupt it at any time
(Ctrl-C, SIGTERM, kill): the same command resumes where it stopped. A folder whose results
another code/package/model/tuning version produced is refused unless ``--new-generation``.

``--dry-run`` prints the plan's size and an estimated wall time (one run per plant and
controller is flown to time it) and creates nothing. ``--max-plan N`` raises the size
guard (default 200,000 runs). ``--summarize-only`` rewrites the outputs from the stored
records and never flies a run.

Exit status: 0 complete, 2 bad input (study, options, output folder, scheduler, version)
or a Dask cluster with no worker connected for ``--no-worker-timeout`` seconds (default an
hour; the finished runs are stored), 3 incomplete (``--max-runs``), 130 interrupted by
SIGINT, 143 by SIGTERM.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from auvsim.study import StudyError, SweepError, VersionMismatch, load_study
from auvsim.study.execute import NO_WORKER_TIMEOUT_S
from auvsim.study.plan import DEFAULT_MAX_RUNS
from auvsim.study.store import StoreError
from auvsim.study.sweep import dry_run_text, run_sweep, sigterm_as_interrupt, write_outputs


def _int_at_least(lo: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"{v} must be >= {lo}")
        return v
    return parse


def _seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"{v} must be > 0")
    return v


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True, type=Path, help="study TOML (experiments/configs/studies/*.toml)")
    ap.add_argument("--out", required=True, type=Path, help="sweep folder (created, or resumed)")
    ap.add_argument("--workers", type=_int_at_least(1), default=None,
                    help="local worker processes (default: all cores)")
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://127.0.0.1:8786")
    ap.add_argument("--connect-timeout", type=_seconds, default=10.0, help="seconds to wait for the scheduler")
    ap.add_argument("--no-worker-timeout", type=_seconds, default=NO_WORKER_TIMEOUT_S,
                    help="with --scheduler: stop (resumable) after this many seconds with no worker connected")
    ap.add_argument("--max-runs", type=_int_at_least(0), default=None, help="run at most this many missing runs now")
    ap.add_argument("--retry-failed", action="store_true", help="run again the runs recorded as failed")
    ap.add_argument("--new-generation", action="store_true",
                    help="fly the study again into a new results generation when the version changed")
    ap.add_argument("--batch", type=_int_at_least(1), default=1, help="runs per task (default 1)")
    ap.add_argument("--max-plan", type=_int_at_least(1), default=None,
                    help="size guard: refuse plans with more runs (default 200000)")
    ap.add_argument("--dry-run", action="store_true", help="print the plan's size and estimated time, fly nothing")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--summarize-only", action="store_true", help="only rewrite the outputs from the stored records")
    return ap.parse_args(argv)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
    print(f"warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    warnings.showwarning = _show_warning

    sigterm_as_interrupt()
    cmd = [sys.argv[0], *(sys.argv[1:] if argv is None else argv)]
    max_plan = args.max_plan or DEFAULT_MAX_RUNS
    try:
        study = load_study(args.config)
        if args.summarize_only:
            if not args.out.is_dir():
                raise SweepError(f"--out {args.out}: no sweep folder to summarize")
            written = write_outputs(study, args.out, study.expand(max_runs=None))
            print(f"wrote outputs of {args.out} ({', '.join(k for k, v in written.items() if v)})")
            return 0
        specs = study.expand(max_runs=max_plan)
        if args.dry_run:
            print(dry_run_text(study, specs, args.out, args.workers, args.scheduler))
            return 0
        report = run_sweep(study, args.out, workers=args.workers, scheduler=args.scheduler, max_runs=args.max_runs,
                           progress=not args.no_progress, retry_failed=args.retry_failed, batch=args.batch, argv=cmd,
                           new_generation=args.new_generation, max_plan=max_plan, specs=specs,
                           connect_timeout_s=args.connect_timeout, no_worker_timeout_s=args.no_worker_timeout)
    except (StudyError, SweepError, VersionMismatch, StoreError, ConnectionError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        sig = str(exc)
        print(f"\ninterrupted{' by ' + sig if sig else ''}: finished runs are stored in {args.out / 'results'}; "
              f"run the same command again to resume", file=sys.stderr)
        return 143 if "SIGTERM" in sig else 130
    print(f"{study.name}: {report.n_planned} runs planned, {report.n_already_done} already done, "
          f"{report.n_run} run now ({report.n_failed} failed, {report.n_diverged} diverged) "
          f"in {report.wall_time_s:.1f} s -> {args.out} (results {report.generation})")
    if report.n_quarantined:
        print(f"{report.n_quarantined} damaged result line(s) quarantined and their runs flown again", file=sys.stderr)
    if not report.complete:
        print("incomplete: run the same command again to resume", file=sys.stderr)
        return 3
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
