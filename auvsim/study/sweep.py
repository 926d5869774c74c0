"""Running a study into a folder: resume, versions, interruption, and the outputs.

:func:`run_sweep` flies every run of a study that the folder's current results generation
does not hold yet and then writes the outputs (:func:`write_outputs`)::

    OUT/
      config.toml, provenance.json   the resolved study + base scenario + tunings; seed,
                                     versions, git revision (auvsim.results.run_folder / provenance)
      resumes/<n>/provenance.json    one per later invocation that resumed the sweep
      study.toml                     a copy of the study file as given
      plan.csv                       every run of the study: id, plant, controller, seed, tags, overrides
      results/                       the run records, per generation (auvsim.study.store)
      runs.csv, summary.csv, comparison.csv, paired.csv, monte_carlo.csv, sobol.csv,
      attribution.csv/.md, ladder.csv/.md   tables (auvsim.study.tables)
      heatmap_<metric>_<plant>.png, recording.rrd, recording_index.csv   (auvsim.study.figures)

Order of checks: the plan is expanded (size guard) and ``--out`` checked (an existing
file is refused), the executor started (an unreachable Dask scheduler is refused) before
the folder is created; the folder is then locked (two sweeps never append to one store),
the results generation chosen (a different version is refused with
:class:`~auvsim.study.version.VersionMismatch` unless ``new_generation``), and only the
missing runs are flown. Each record is on disk (flushed) as soon as its run finishes, so an
interruption (Ctrl-C, SIGTERM via :func:`sigterm_as_interrupt`, SIGKILL) loses at most the
runs in flight; the same call resumes.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from auvsim.results.run_folder import drop_none, jsonable
from auvsim.study.execute import NO_WORKER_TIMEOUT_S, Executor, RunContext, iter_records, make_executor
from auvsim.study.plan import DEFAULT_MAX_RUNS, PlannedRun, Study
from auvsim.study.store import ResultStore, RunRecord, RunStatus
from auvsim.study.tables import (ATTRIBUTION_COLUMNS, attribution_markdown, attribution_rows, comparison_rows,
                                 ladder_markdown, ladder_rows, monte_carlo_rows, paired_rows, run_rows, sobol_rows,
                                 summary_rows, write_csv)
from auvsim.study.version import ResultsVersion, current_version
from auvsim.sim.factories import controller_config
from mpc.pid import PIDConfig
from auvsim.results.run_folder import start_run_folder
from auvsim.results.provenance import write_provenance
from dataclasses import replace
from auvsim.study.figures import write_heatmaps, write_recording
from auvsim.study.execute import execute_run
from collections import Counter
from auvsim.study.plan import plan_size
from tqdm import tqdm


class SweepError(RuntimeError):
    """The sweep cannot start as asked (named reason: the output folder, a held lock)."""


@dataclass(frozen=True)
class SweepReport:
    """What :func:`run_sweep` did: planned runs, already present, run now, by status."""

    out_dir: Path
    generation: str
    n_planned: int
    n_already_done: int
    n_run: int
    n_failed: int
    n_diverged: int
    n_quarantined: int
    complete: bool
    wall_time_s: float


def sigterm_as_interrupt() -> None:
    """Make SIGTERM stop this process the way Ctrl-C does (``KeyboardInterrupt``)."""
    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")

    signal.signal(signal.SIGTERM, handler)


def plan_rows(specs: Sequence[PlannedRun]) -> list[dict[str, Any]]:
    """Rows of plan.csv: the expanded study."""
    return [{"index": i, "id": s.id, "plant": s.plant, "controller": s.controller, "seed": s.seed,
             "tags": ";".join(s.tags), "overrides": json.dumps(jsonable(s.overrides_dict), sort_keys=True)}
            for i, s in enumerate(specs)]


def _sweep_config(study: Study, n_runs: int) -> dict[str, Any]:

    controllers: dict[str, Any] = {}
    for kind in study.all_controllers:
        if kind == "pid":
            controllers[kind] = PIDConfig.from_mapping(study.base.controller.pid, source="[controller.pid]"
                                                       ).with_plane_limits(controller_config(study.base, "constrained")
                                                                           ).to_mapping()
        else:
            variant = "unconstrained" if kind == "mpc_unconstrained" else None
            controllers[kind] = controller_config(study.base, variant).to_mapping()
    return {
        "experiment": "mismatch_sweep",
        "study_file": study.source,
        "study_file_text": Path(study.source).read_text() if Path(study.source).is_file() else "",
        "study": {"name": study.name, "plants": list(study.all_plants), "controllers": list(study.all_controllers),
                  "seeds": list(study.seeds), "n_runs": n_runs, "base_digest": study.base_digest},
        "base_scenario": study.base.to_dict(),
        "controllers": jsonable(controllers),
    }


def check_out_dir(out: Path) -> None:
    """``--out`` must be a folder or not exist yet."""
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out}: exists and is not a folder (a sweep folder holds many files)")
    parent = out.parent if not out.exists() else out
    while not parent.exists():
        parent = parent.parent
    if not os.access(parent, os.W_OK):
        raise SweepError(f"--out {out}: cannot write in {parent}")


def lock_folder(out: Path) -> io.TextIOBase:
    """An exclusive lock on the sweep folder: two sweeps appending to one store would interleave."""
    import fcntl

    fh = open(out / ".sweep.lock", "w")
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise SweepError(f"{out}: another sweep is running in this folder (lock {out / '.sweep.lock'})") from None
    return fh


def run_sweep(
    study: Study,
    out_dir: Path | str,
    workers: int | None = None,
    scheduler: Any = None,
    max_runs: int | None = None,
    on_result: Callable[[RunRecord, int], None] | None = None,
    progress: bool = True,
    retry_failed: bool = False,
    batch: int = 1,
    cache: bool = True,
    outputs: bool = True,
    argv: list[str] | None = None,
    new_generation: bool = False,
    max_plan: int | None = DEFAULT_MAX_RUNS,
    crash_ids: frozenset[str] = frozenset(),
    specs: Sequence[PlannedRun] | None = None,
    connect_timeout_s: float = 10.0,
    executor: Any = None,
    no_worker_timeout_s: float | None = NO_WORKER_TIMEOUT_S,
) -> SweepReport:
    """Run (or resume) ``study`` into ``out_dir`` and write its outputs.

    Args:
        study: a loaded :class:`~auvsim.study.plan.Study`.
        out_dir: the sweep folder; created, or resumed.
        workers: local worker processes (default: all cores); 1 runs in this process.
            Ignored with ``scheduler``.
        scheduler: a Dask scheduler address (``tcp://host:8786``) or a ``distributed.Client``.
        max_runs: run at most this many of the missing runs now (>= 0; a partial sweep).
        on_result: called as ``on_result(record, n_written_now)`` after each record is on
            disk; an exception from it stops the sweep.
        retry_failed: run again the ids whose recorded status is ``failed``.
        batch: runs per task (>= 1; raise for short runs to cut scheduling overhead).
        cache: let workers reuse built plants and controllers.
        outputs: write tables, maps and the recording when the sweep is complete.
        argv: the command line for provenance (default ``sys.argv``).
        new_generation: start a new results generation instead of refusing a folder whose
            results another version produced.
        max_plan: size guard of the plan (None: none).
        crash_ids: test hook, see :class:`~auvsim.study.execute.RunContext`.
        specs: the expanded plan when the caller has it already.
        connect_timeout_s: how long to wait for a Dask scheduler given as an address.
        executor: an :class:`~auvsim.study.execute.Executor` to use instead of the one
            ``workers`` / ``scheduler`` make (closed at the end).
        no_worker_timeout_s: with ``scheduler``, how long the cluster may have no worker
            connected while runs remain before the sweep stops with
            :class:`~auvsim.study.execute.NoWorkers` (None: wait forever).

    Returns:
        A :class:`SweepReport`. Interruptions (``KeyboardInterrupt`` or an exception from
        ``on_result``) propagate after the results are closed and the workers stopped.
    """
    t_start = time.perf_counter()
    _check_sweep_args(batch, max_runs)
    out = Path(out_dir)
    specs = list(specs) if specs is not None else study.expand(max_runs=max_plan)
    check_out_dir(out)
    version = current_version(study.controller_files)
    if executor is None:
        executor = make_executor(workers, scheduler, batch, len(specs), connect_timeout_s, no_worker_timeout_s)
    lock, created = _open_folder(out, executor)
    try:
        store = ResultStore(out, writable=True)
        generation = _open_generation(store, version, new_generation, executor, out, lock, created)
        done, todo = _missing(store, specs, retry_failed, max_runs)
        _write_provenance(study, out, specs, argv)
        ctx = RunContext(base=study.base, trace_dt_s=study.output.trace_dt_s, cache=cache, version=version,
                         crash_ids=frozenset(crash_ids))
        n_run, n_failed, n_div = _fly_missing(executor, todo, ctx, store, study.name, progress, on_result)
        all_done = store.done()
        complete = all(s.id in all_done for s in specs)
        if outputs and complete:
            write_outputs(study, out, specs)
        return SweepReport(out_dir=out, generation=generation, n_planned=len(specs),
                           n_already_done=len(done & {s.id for s in specs}), n_run=n_run, n_failed=n_failed,
                           n_diverged=n_div, n_quarantined=store.n_quarantined, complete=complete,
                           wall_time_s=time.perf_counter() - t_start)
    finally:
        lock.close()


def _check_sweep_args(batch: int, max_runs: int | None) -> None:
    if batch < 1:
        raise ValueError(f"batch = {batch}: must be >= 1")
    if max_runs is not None and max_runs < 0:
        raise ValueError(f"max_runs = {max_runs}: must be >= 0")


def _open_folder(out: Path, executor: Executor) -> tuple[io.TextIOBase, bool]:
    """Create (when missing) and lock the sweep folder: (the lock, whether this call created
    it). On failure the executor is closed and a folder this call created removed."""
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        return lock_folder(out), created
    except BaseException:
        executor.close()
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise


def _open_generation(store: ResultStore, version: ResultsVersion, new_generation: bool, executor: Executor,
                     out: Path, lock: io.TextIOBase, created: bool) -> str:
    """The results generation of ``version`` (see :meth:`ResultStore.open_generation`). On
    failure the executor is closed and a folder this sweep created unlocked and removed."""
    try:
        return store.open_generation(version, new_generation)
    except BaseException:
        executor.close()
        if created:
            lock.close()
            shutil.rmtree(out, ignore_errors=True)
        raise


def _missing(store: ResultStore, specs: Sequence[PlannedRun], retry_failed: bool,
             max_runs: int | None) -> tuple[set[str], list[PlannedRun]]:
    """(ids already done, the runs to fly now: missing ones, failed ones too with
    ``retry_failed``, at most ``max_runs``)."""
    existing = store.done()
    done = {i for i, st in existing.items() if not (retry_failed and st is RunStatus.FAILED)}
    todo = [s for s in specs if s.id not in done]
    if max_runs is not None:
        todo = todo[:max_runs]
    return done, todo


def _fly_missing(executor: Executor, todo: Sequence[PlannedRun], ctx: RunContext, store: ResultStore, name: str,
                 progress: bool, on_result: Callable[[RunRecord, int], None] | None) -> tuple[int, int, int]:
    """Fly ``todo`` and append each record as it comes; (runs, failed, diverged) written.
    The workers are stopped and the store closed however it ends."""
    n_run = n_failed = n_div = 0
    bar = tqdm(total=len(todo), desc=name, unit="run", file=sys.stderr, disable=not progress,
               dynamic_ncols=True, smoothing=0.05)
    results = iter_records(executor, todo, ctx)
    try:
        for rec in results:
            store.append(rec)
            n_run += 1
            n_failed += rec.status is RunStatus.FAILED
            n_div += rec.status is RunStatus.DIVERGED
            bar.update(1)
            if n_failed or n_div:
                bar.set_postfix(failed=n_failed, diverged=n_div, refresh=False)
            if on_result is not None:
                on_result(rec, n_run)
    finally:
        results.close()  # stops the workers if we stopped early
        bar.close()
        store.close()
    return n_run, n_failed, n_div


def _write_provenance(study: Study, out: Path, specs: Sequence[PlannedRun], argv: list[str] | None) -> None:

    config = _sweep_config(study, len(specs))
    seed = study.monte_carlo.seed if study.monte_carlo is not None else study.seeds[0]
    argv = list(sys.argv if argv is None else argv)
    if not (out / "provenance.json").exists():
        start_run_folder(out, config, seed, argv)
    else:
        n = len(list((out / "resumes").glob("*"))) if (out / "resumes").exists() else 0
        write_provenance(out / "resumes" / f"{n + 1:03d}", drop_none(config), seed, argv)
    if Path(study.source).is_file():
        (out / "study.toml").write_text(Path(study.source).read_text())
    write_csv(out / "plan.csv", plan_rows(specs))


def load_records(out_dir: Path | str, specs: Sequence[PlannedRun] | None = None, writable: bool = False,
                 generation: str | None = None) -> list[RunRecord]:
    """The records of a sweep folder's generation (default: current), in plan order when
    ``specs`` is given (others dropped; each carries the plan's tags)."""

    recs = ResultStore(out_dir, writable=writable).latest(generation)
    if specs is None:
        return list(recs.values())
    out = []
    for s in specs:
        r = recs.get(s.id)
        if r is not None:
            out.append(replace(r, tags=s.tags))  # a run shared by sections carries all their tags
    return out


def write_outputs(study: Study, out_dir: Path | str, specs: Sequence[PlannedRun] | None = None,
                  recording: bool = True, generation: str | None = None) -> dict[str, Any]:
    """Write every table and figure from the stored records (works on a partial sweep, an
    empty one, or one with damaged lines: they are skipped with a warning)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    specs = list(specs) if specs is not None else study.expand(max_runs=None)
    records = load_records(out, specs, generation=generation)
    written: dict[str, Any] = {}
    written["runs"] = write_csv(out / "runs.csv", run_rows(records))
    summary = summary_rows(records)
    written["summary"] = write_csv(out / "summary.csv", summary)
    written["comparison"] = write_csv(out / "comparison.csv", comparison_rows(summary))
    written["paired"] = write_csv(out / "paired.csv", paired_rows(records))

    written["heatmaps"] = write_heatmaps(study, records, out)
    sobol = sobol_rows(study, records)
    if study.monte_carlo is not None:
        written["monte_carlo"] = write_csv(out / "monte_carlo.csv", monte_carlo_rows(records))
        if sobol:
            written["sobol"] = write_csv(out / "sobol.csv", sobol)
    if study.attribution is not None or study.ladder is not None or sobol:
        rows = attribution_rows(study, records)
        if study.attribution is not None or sobol:
            written["attribution"] = write_csv(out / "attribution.csv", rows, ATTRIBUTION_COLUMNS)
            (out / "attribution.md").write_text(attribution_markdown(study, [r for r in rows if r["kind"] != "ladder"],
                                                                     sobol))
            written["attribution_md"] = out / "attribution.md"
        if study.ladder is not None:
            lrows = ladder_rows(study, records)
            written["ladder"] = write_csv(out / "ladder.csv", lrows)
            (out / "ladder.md").write_text(ladder_markdown(study, lrows) + "\n" +
                                           attribution_markdown(study, [r for r in rows if r["kind"] == "ladder"],
                                                                title="Ladder rungs"))
    if recording:
        written["recording"] = write_recording(study, specs, {r.id: r for r in records}, out)
    return written


def estimate_wall_time(study: Study, specs: Sequence[PlannedRun], workers: int) -> tuple[float, dict[str, float]]:
    """(estimated wall time of ``specs`` on ``workers`` cores, s; seconds per simulated
    second of each plant/controller pair): the first planned run of each pair is flown here
    once to time it (its build included, as in a fresh worker)."""

    ctx = RunContext(base=study.base, trace_dt_s=0.0, cache=False)
    rate: dict[str, float] = {}
    firsts: dict[str, PlannedRun] = {}
    for s in specs:
        firsts.setdefault(f"{s.plant}/{s.controller}", s)
    for pair, s in firsts.items():
        rec = execute_run(s, ctx)
        dur = study.base.with_values(s.overrides_dict).run.duration_s
        rate[pair] = rec.wall_time_s / dur
    total = 0.0
    dur_memo: dict[float, float] = {}
    for s in specs:
        d = dict(s.overrides).get("run.duration_s", study.base.run.duration_s)
        total += rate[f"{s.plant}/{s.controller}"] * dur_memo.setdefault(d, float(d))
    return total / max(1, workers), rate


def dry_run_text(study: Study, specs: Sequence[PlannedRun], out: Path, workers: int | None, scheduler: Any) -> str:
    """What ``--dry-run`` prints: the plan's size by section and kind, what the folder holds
    already, and the estimated wall time. Creates nothing."""


    by_sec = Counter(t.split("/")[0] for s in specs for t in s.tags)
    by_kind = Counter(f"{s.plant}/{s.controller}" for s in specs)
    lines = [f"{study.name}: {len(specs):,} runs (bound before merging shared and deterministic runs: "
             f"{plan_size(study):,})",
             "  by section: " + ", ".join(f"{k} {v:,}" for k, v in sorted(by_sec.items())),
             "  by plant/controller: " + ", ".join(f"{k} {v:,}" for k, v in sorted(by_kind.items()))]
    done = 0
    if Path(out).is_dir():
        try:
            ids = ResultStore(out).done()
            done = sum(s.id in ids for s in specs)
        except Exception as exc:  # noqa: BLE001 - a dry run reports, it does not fail on the folder
            lines.append(f"  {out}: cannot read the stored results ({exc})")
    lines.append(f"  already in {out}: {done:,}; to fly: {len(specs) - done:,}")
    n = workers or os.cpu_count() or 1
    if scheduler is not None:
        lines.append("  (estimate below for this machine's cores; a Dask cluster divides it by its own cores)")
    todo = [s for s in specs]
    if len(specs) - done > 0:
        t0 = time.perf_counter()
        est, rate = estimate_wall_time(study, todo, n)
        frac = (len(specs) - done) / len(specs)
        lines.append(f"  estimated wall time on {n} core(s): {est * frac / 60:.1f} min "
                     f"(timed one run per plant/controller in {time.perf_counter() - t0:.1f} s: "
                     + ", ".join(f"{k} {1e3 * v:.1f} ms per simulated s" for k, v in rate.items()) + ")")
    return "\n".join(lines)
