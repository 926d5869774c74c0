"""Flying runs: one run in a worker, and the executors that spread runs over workers.

:func:`execute_run` flies one :class:`~auvsim.study.plan.PlannedRun` and returns its
:class:`~auvsim.study.store.RunRecord` (it never raises for a bad run). Executors share one
interface, :class:`Executor`: ``run(specs)`` yields records as runs finish, in any order,
exactly one record per planned run unless interrupted; ``close()`` stops what is in flight.

* :class:`SerialExecutor` - in this process.
* :class:`PoolExecutor` - a local process pool (``forkserver``, the study modules
  preloaded). A worker process that dies (segfault, OOM killer) breaks the pool and every
  batch in flight with it: those runs are flown again one at a time in a one-worker pool,
  so only the run that kills its worker is recorded as failed; a fresh pool takes the rest.
  Workers ignore SIGINT (the driver stops them), die with their parent
  (``PR_SET_PDEATHSIG``) and watch the driver's pid, so none outlives a killed driver.
* :class:`DaskExecutor` - a Dask cluster (an address or a ``distributed.Client``). Every
  task carries what it needs (the planned runs and the small :class:`RunContext`, pickled
  with the task): nothing scattered that a dying worker could take with it. Tasks in flight
  are twice the threads connected *now* (re-read as runs finish and every second, at least
  ``min_in_flight``), so workers that join or leave and adaptive clusters that start
  empty are followed. A batch lost with its worker is split and its runs re-queued alone;
  a run whose worker dies (Dask's ``KilledWorker``: the scheduler already restarted it
  ``distributed.scheduler.allowed-failures`` times) is retried alone up to
  ``max_attempts`` times and then recorded as that run's failure; other task errors are
  retried the same bounded number of times. (The scheduler counts a death against every
  task assigned to the worker, queued ones too; a run that is not the one crashing is
  blamed only if it sat beside a crashing run in all max_attempts x (allowed-failures + 1)
  deaths.) Each task first checks that the worker runs the driver's
  version (:func:`auvsim.study.version.check_worker_version`); a mismatch stops the sweep
  with :class:`~auvsim.study.version.VersionMismatch`. A cluster with no worker connected
  for ``no_worker_timeout_s`` while runs remain stops the sweep with :class:`NoWorkers`
  (a ``ConnectionError``; the finished runs are stored, the same command resumes), with a
  warning after the first minute, instead of waiting forever.

Caches: each worker (thread) keeps built plants and controllers keyed by everything their
factories read. The plant key is the whole scenario except the sections no plant factory
reads (sensors, controller, run duration), so it includes the reference (the linearised
plant is linearised at the initial depth) and the water; the runner resets both at the start
of every run, and a plant whose run diverged is dropped. Threads of one worker process take
turns on MuJoCo plants (one compiled vehicle per process): run Dask workers with one thread
each (``dask worker ADDR --nthreads 1 --nworkers N``).
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import threading
import time
import traceback
import warnings
from collections import deque
from collections.abc import Callable, Generator, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Any, Protocol

from auvsim.results.run_folder import jsonable
from auvsim.study.plan import PlannedRun
from auvsim.study.store import RunRecord, RunStatus
from auvsim.study.version import ResultsVersion, VersionMismatch, check_worker_version
from auvsim.sim.factories import build_controller, build_plant, physical_bounds
from auvsim.results.metrics import run_metrics
import ctypes
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import FIRST_COMPLETED, wait
from concurrent.futures.process import BrokenProcessPool


@dataclass(frozen=True)
class RunContext:
    """What every run of a sweep shares, sent with every task.

    base: the study's base scenario (fixed overrides applied); trace_dt_s: spacing of the
    depth trace kept per run, s (0: none); cache: reuse built plants/controllers; version:
    the driver's version, stamped on each record and checked by Dask workers;
    crash_ids: test hook - these runs kill their worker process with SIGSEGV.
    """

    base: Any
    trace_dt_s: float = 1.0
    cache: bool = True
    version: ResultsVersion | None = None
    crash_ids: frozenset[str] = field(default_factory=frozenset)


# --------------------------------------------------------------------------- worker side
_local = threading.local()
_CACHE_MAX = 32
#: auvsim.plant.mujoco_plant keeps one compiled Vehicle per variant and process, shared by every
#: MujocoPlant built from it: threads of one process must not fly MuJoCo plants at once.
_MUJOCO_LOCK = threading.RLock()
_MUJOCO_PLANTS = ("mujoco", "linearized")
#: Scenario sections that no plant factory reads (auvsim.sim.factories.build_plant and what it
#: calls): the plant cache key is everything else, so a section a factory starts to read is
#: in the key already.
_NOT_PLANT_INPUTS = ("sensors", "controller", "name")


def _cache() -> dict[str, dict[str, Any]]:
    c = getattr(_local, "cache", None)
    if c is None:
        c = {"plant": {}, "controller": {}, "bounds": {}}
        _local.cache = c
    return c


def _key(obj: Any) -> str:
    return json.dumps(jsonable(obj), sort_keys=True)


def plant_key(scenario: Any, kind: str) -> str:
    """Cache key of the plant of ``kind`` for ``scenario`` (see module docstring)."""
    d = {k: v for k, v in scenario.to_dict().items() if k not in _NOT_PLANT_INPUTS}
    run = dict(d.get("run", {}))
    run.pop("duration_s", None)  # the runner's loop length, not the plant's
    d["run"] = run
    return _key({"kind": kind, "scenario": d, "source": scenario.source})


def controller_key(scenario: Any, kind: str) -> str:
    """Cache key of a controller: its kind, controller table and the measured-disturbance flag."""
    d = scenario.to_dict()
    return _key({"kind": kind, "controller": d.get("controller"),
                 "measured": d.get("disturbance", {}).get("measured"), "source": scenario.source})


def _get(kind: str, key: str, build: Callable[[], Any], use_cache: bool) -> Any:
    if not use_cache:
        return build()
    store = _cache()[kind]
    hit = store.get(key)
    if hit is None:
        hit = build()
        if len(store) >= _CACHE_MAX:
            store.pop(next(iter(store)))
        store[key] = hit
    return hit


def decimated_trace(result: Any, dt_s: float) -> dict[str, Any] | None:
    """The run's true depth and reference every ``dt_s`` s (None when ``dt_s`` is 0)."""
    if dt_s <= 0 or result.n_samples == 0:
        return None
    every = max(1, int(round(dt_s / result.Ts)))
    s = result.signals
    return {"dt_s": every * result.Ts, "depth_m": s["depth_m"][::every], "reference_depth_m":
            s["reference_depth_m"][::every]}


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _version_dict(ctx: RunContext) -> dict[str, Any]:
    return ctx.version.to_dict() if ctx.version is not None else {}


def execute_run(spec: PlannedRun, ctx: RunContext, attempts: int = 1) -> RunRecord:
    """Fly one run and return its record (never raises for a bad run)."""
    from auvsim.sim.closed_loop import run_closed_loop

    if spec.id in ctx.crash_ids:  # test hook: a segfault in this run
        os.kill(os.getpid(), signal.SIGSEGV)
    t0, c0 = time.perf_counter(), time.process_time()
    status, error, tb, metrics, trace = RunStatus.FAILED, None, None, None, None
    stage = "scenario"
    lock = _MUJOCO_LOCK if spec.plant in _MUJOCO_PLANTS else None
    if lock is not None:
        lock.acquire()
    try:
        scenario = ctx.base.with_values(spec.overrides_dict)
        stage = "plant"
        pkey = plant_key(scenario, spec.plant)
        plant = _get("plant", pkey, lambda: build_plant(scenario, spec.plant), ctx.cache)
        stage = "controller"
        controller = _get("controller", controller_key(scenario, spec.controller),
                          lambda: build_controller(scenario, spec.controller), ctx.cache)
        stage = "run"
        result = run_closed_loop(scenario, plant, controller, seed=spec.seed)
        stage = "metrics"
        bounds = _get("bounds", controller_key(scenario, "constrained") + repr(result.output_names),
                      lambda: physical_bounds(scenario, result.output_names), ctx.cache)
        metrics = jsonable(run_metrics(result, bounds))
        trace = jsonable(decimated_trace(result, ctx.trace_dt_s))
        if result.error is not None:
            # a plant that diverged is a result; a failure elsewhere (a bug, a bad input) is not
            status = RunStatus.DIVERGED if result.error_stage == "plant" else RunStatus.FAILED
            error, tb = result.error, result.traceback
            _cache()["plant"].pop(pkey, None)  # its internal state is not to be trusted
        else:
            status = RunStatus.OK
            iae = metrics.get("iae_depth")
            if iae is None or not math.isfinite(iae):
                status = RunStatus.DIVERGED
                error = "non-finite depth error (the state blew up without an exception)"
    except Exception as exc:  # a bad run is recorded and the sweep goes on
        status = RunStatus.FAILED
        error = f"{stage}: {type(exc).__name__}: {exc}"
        tb = "".join(traceback.format_exception(exc)[-3:])[-2000:]
    finally:
        if lock is not None:
            lock.release()
    return RunRecord(id=spec.id, plant=spec.plant, controller=spec.controller, overrides=jsonable(spec.overrides_dict),
                     seed=spec.seed, tags=spec.tags, status=status, error=error, traceback=tb, metrics=metrics,
                     trace=trace, wall_time_s=time.perf_counter() - t0, cpu_time_s=time.process_time() - c0,
                     worker=f"{socket.gethostname()}:{os.getpid()}",
                     finished_utc=_now(), attempts=attempts, version=_version_dict(ctx))


def failed_record(spec: PlannedRun, ctx: RunContext, reason: str, attempts: int) -> RunRecord:
    """The record of a run that could not be flown at all (its worker died)."""
    return RunRecord(id=spec.id, plant=spec.plant, controller=spec.controller, overrides=jsonable(spec.overrides_dict),
                     seed=spec.seed, tags=spec.tags, status=RunStatus.FAILED, error=reason, finished_utc=_now(),
                     attempts=attempts, version=_version_dict(ctx))


def run_batch(specs: Sequence[PlannedRun], ctx: RunContext, attempts: int = 1) -> list[RunRecord]:
    """Fly a batch of runs in this worker (after checking its version when ``ctx`` has one)."""
    if ctx.version is not None:
        check_worker_version(ctx.version)
    return [execute_run(s, ctx, attempts) for s in specs]


# --------------------------------------------------------------------------- executors
class Executor(Protocol):
    """Flies runs somewhere: ``run`` yields one record per planned run as runs finish."""

    def run(self, specs: Sequence[PlannedRun], ctx: RunContext) -> Iterator[RunRecord]: ...

    def close(self) -> None: ...


def _batches(specs: Sequence[PlannedRun], batch: int) -> list[list[PlannedRun]]:
    return [list(specs[i:i + batch]) for i in range(0, len(specs), batch)]


class SerialExecutor:
    """Runs in this process, in plan order."""

    def run(self, specs: Sequence[PlannedRun], ctx: RunContext) -> Iterator[RunRecord]:
        for s in specs:
            yield execute_run(s, ctx)

    def close(self) -> None:
        pass


def _set_parent_death_signal() -> None:
    """Linux: the kernel sends SIGKILL to this process when its parent dies."""
    try:

        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the pid watchdog below still holds
        pass


def _worker_init(driver_pid: int) -> None:
    """Pool worker start: ignore Ctrl-C (the driver stops the pool), die with the parent,
    and exit within 0.5 s of the driver's death (a watchdog thread polls its pid)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _set_parent_death_signal()
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(0.5)
            try:
                os.kill(driver_pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:
                pass
            if os.getppid() != parent:  # re-parented: the forkserver (or driver) is gone
                os._exit(1)

    threading.Thread(target=watch, name="driver-watchdog", daemon=True).start()


def _submit_next(ex: Any, pending: dict[Any, list[PlannedRun]], queue: list[list[PlannedRun]],
                 suspects: list[PlannedRun], isolate: bool, ctx: RunContext) -> None:
    """Submit the next task to pool ``ex``: the next suspect alone (its second attempt) when
    isolating, else the next batch of ``queue``; nothing when none is left."""
    if isolate:
        if suspects:
            b = [suspects.pop(0)]
            pending[ex.submit(run_batch, b, ctx, 2)] = b
    elif queue:
        b = queue.pop()
        pending[ex.submit(run_batch, b, ctx)] = b


def _lost_with_pool(b: list[PlannedRun], isolate: bool, suspects: list[PlannedRun], ctx: RunContext,
                    exc: BaseException) -> Iterator[RunRecord]:
    """A batch lost with its broken pool: flown alone, its run killed the worker (recorded as
    failed); else its runs become suspects, to fly one at a time."""
    if isolate:
        yield failed_record(b[0], ctx, f"worker: the worker process died while flying this run alone ({exc})", 2)
    else:
        suspects.extend(b)


class PoolExecutor:
    """A local process pool (see module docstring).

    Args:
        workers: worker processes.
        batch: runs per task.
    """

    def __init__(self, workers: int, batch: int = 1) -> None:
        self.workers = max(1, int(workers))
        self.batch = max(1, int(batch))
        self._pool: Any = None

    def _new_pool(self, n: int) -> Any:

        method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        mpctx = mp.get_context(method)
        if method == "forkserver":
            mpctx.set_forkserver_preload(["auvsim.study.execute", "auvsim.sim.factories", "auvsim.sim.closed_loop"])
        self._pool = ProcessPoolExecutor(max_workers=n, mp_context=mpctx, initializer=_worker_init,
                                         initargs=(os.getpid(),))
        return self._pool

    def run(self, specs: Sequence[PlannedRun], ctx: RunContext) -> Iterator[RunRecord]:

        queue = _batches(specs, self.batch)
        queue.reverse()  # pop() from the end keeps plan order
        suspects: list[PlannedRun] = []
        while queue or suspects:
            yield from self._one_pool(queue, suspects, ctx)

    def _one_pool(self, queue: list[list[PlannedRun]], suspects: list[PlannedRun],
                  ctx: RunContext) -> Iterator[RunRecord]:
        """One pool's life: batches from ``queue`` until it is empty or the pool breaks (the
        batches in flight then join ``suspects``), or, with only suspects left, each
        suspect alone in a one-worker pool."""
        isolate = not queue  # only suspects left: one at a time, so a crash names its run
        ex = self._new_pool(1 if isolate else min(self.workers, len(queue)))
        pending: dict[Any, list[PlannedRun]] = {}
        broken = False
        try:
            for _ in range(1 if isolate else 2 * self.workers):
                _submit_next(ex, pending, queue, suspects, isolate, ctx)
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    b = pending.pop(fut)
                    try:
                        records = fut.result()
                    except BrokenProcessPool as exc:
                        broken = True
                        yield from _lost_with_pool(b, isolate, suspects, ctx, exc)
                        continue
                    yield from records
                    if not broken:
                        _submit_next(ex, pending, queue, suspects, isolate, ctx)
        finally:
            self._stop(ex, pending)

    def _stop(self, ex: Any, pending: dict[Any, Any]) -> None:
        for fut in pending:
            fut.cancel()
        if pending:  # stopped early (interrupt): do not wait for the runs in flight
            self._kill(ex)
        ex.shutdown(wait=True, cancel_futures=True)
        self._pool = None

    @staticmethod
    def _kill(ex: Any) -> None:
        for p in list((getattr(ex, "_processes", None) or {}).values()):
            try:
                p.kill()
            except (OSError, AttributeError):
                pass

    def close(self) -> None:
        if self._pool is not None:
            self._kill(self._pool)
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


#: How long a Dask cluster may have no worker connected while runs remain, s (one hour: a
#: job queue may take that long to start workers; then :class:`NoWorkers`).
NO_WORKER_TIMEOUT_S = 3600.0


class NoWorkers(ConnectionError):
    """The Dask cluster had no worker connected for ``no_worker_timeout_s`` while runs remained."""


class _WorkerWatch:
    """Times how long a cluster has had no worker thread connected while tasks remain: a
    warning after ``warn_after_s``, :class:`NoWorkers` after ``timeout_s`` (None: never)."""

    warn_after_s = 60.0

    def __init__(self, timeout_s: float | None, scheduler: str) -> None:
        self.timeout_s = timeout_s
        self.scheduler = scheduler
        self._since = time.monotonic()    # the last moment a worker was seen connected
        self._warned = False

    def check(self, threads: int, n_left: int) -> None:
        now = time.monotonic()
        if threads > 0 or n_left == 0:
            self._since, self._warned = now, False
            return
        idle = now - self._since
        if self.timeout_s is not None and idle >= self.timeout_s:
            raise NoWorkers(f"no Dask worker connected to {self.scheduler} for {idle:.0f} s with {n_left} "
                            f"task(s) left (no_worker_timeout_s = {self.timeout_s:g}): the finished runs are "
                            f"stored; run the same command again once workers are connected")
        if not self._warned and idle >= min(self.warn_after_s, self.timeout_s or math.inf):
            self._warned = True
            warnings.warn(f"no Dask worker connected to {self.scheduler} for {idle:.0f} s; waiting"
                          + (f" (up to {self.timeout_s:g} s in all)" if self.timeout_s is not None else ""),
                          stacklevel=2)


class DaskExecutor:
    """A Dask cluster (see module docstring).

    Args:
        scheduler: a scheduler address (``tcp://host:8786``) or a ``distributed.Client``.
        batch: runs per task.
        max_attempts: times a run is started before its failure is recorded (>= 1).
        min_in_flight: tasks kept submitted even when no worker is connected (an adaptive
            cluster scales on pending tasks).
        connect_timeout_s: how long to wait for the scheduler.
        no_worker_timeout_s: how long the cluster may have no worker connected while runs
            remain before the sweep stops with :class:`NoWorkers` (None: wait forever). An
            adaptive cluster that starts empty, or a job queue still allocating workers,
            counts as none connected.
    """

    def __init__(self, scheduler: Any, batch: int = 1, max_attempts: int = 3, min_in_flight: int = 4,
                 connect_timeout_s: float = 10.0, no_worker_timeout_s: float | None = NO_WORKER_TIMEOUT_S) -> None:
        from distributed import Client

        self.batch = max(1, int(batch))
        self.max_attempts = max(1, int(max_attempts))
        self.min_in_flight = max(1, int(min_in_flight))
        if no_worker_timeout_s is not None and not no_worker_timeout_s > 0:
            raise ValueError(f"no_worker_timeout_s = {no_worker_timeout_s}: must be > 0 seconds, or None")
        self.no_worker_timeout_s = no_worker_timeout_s
        self._own = not isinstance(scheduler, Client)
        if self._own:
            try:
                self.client = Client(scheduler, timeout=connect_timeout_s)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ConnectionError(f"--scheduler {scheduler}: cannot reach the Dask scheduler within "
                                      f"{connect_timeout_s:g} s ({type(exc).__name__}: {exc})") from None
        else:
            self.client = scheduler
        self._futures: dict[Any, tuple[list[PlannedRun], int]] = {}
        self._threads_at = 0.0
        self._threads = 0
        #: the most tasks this executor had in flight at once (follows the workers connected)
        self.peak_in_flight = 0

    def threads_now(self) -> int:
        """Threads of the workers connected now (re-read at most every 0.5 s)."""
        if time.monotonic() - self._threads_at > 0.5:
            try:
                self._threads = int(sum(self.client.nthreads().values()))
            except Exception:  # noqa: BLE001 - a scheduler hiccup: keep the last count
                pass
            self._threads_at = time.monotonic()
        return self._threads

    def run(self, specs: Sequence[PlannedRun], ctx: RunContext) -> Iterator[RunRecord]:
        from distributed import wait

        queue: deque[tuple[list[PlannedRun], int]] = deque((b, 1) for b in _batches(specs, self.batch))
        futs = self._futures
        watch = _WorkerWatch(self.no_worker_timeout_s, self._scheduler_name())
        try:
            while queue or futs:
                self._fill(queue, ctx)
                watch.check(self.threads_now(), len(queue) + len(futs))
                try:  # wake at least once a second to follow the workers connected now
                    done = wait(list(futs), timeout=1.0, return_when="FIRST_COMPLETED").done
                except TimeoutError:
                    continue
                yield from self._collect(list(done), queue, ctx)
        finally:
            self._cancel()

    def _scheduler_name(self) -> str:
        """The scheduler's address, for messages."""
        addr = getattr(self.client.scheduler, "address", None)
        return str(addr) if addr else "the scheduler"

    def _fill(self, queue: deque[tuple[list[PlannedRun], int]], ctx: RunContext) -> None:
        """Submit from ``queue`` until twice the threads connected now are in flight (at
        least ``min_in_flight``)."""
        futs = self._futures
        window = max(self.min_in_flight, 2 * self.threads_now())
        while queue and len(futs) < window:
            b, attempt = queue.popleft()
            f = self.client.submit(run_batch, b, ctx, attempt, pure=False)
            futs[f] = (b, attempt)
        self.peak_in_flight = max(self.peak_in_flight, len(futs))

    def _collect(self, done: list[Any], queue: deque[tuple[list[PlannedRun], int]],
                 ctx: RunContext) -> Iterator[RunRecord]:
        """The records of the finished tasks ``done`` (fetched in one round trip); a lost
        task is re-queued or, out of attempts, recorded as failed. A version mismatch stops."""
        from distributed.scheduler import KilledWorker

        ok = [f for f in done if f.status == "finished"]
        fetched = dict(zip(ok, self.client.gather(ok, errors="skip"), strict=False)) if ok else {}  # one round trip
        for f in done:
            b, attempt = self._futures.pop(f)
            try:
                records = fetched[f] if f in fetched else f.result()
            except VersionMismatch:
                raise
            except KilledWorker as exc:
                yield from self._worker_died(b, attempt, queue, ctx, exc)
                continue
            except Exception as exc:  # noqa: BLE001 - a lost or cancelled task: bounded retries
                yield from self._task_failed(b, attempt, queue, ctx, exc)
                continue
            yield from records

    def _worker_died(self, b: list[PlannedRun], attempt: int, queue: deque[tuple[list[PlannedRun], int]],
                     ctx: RunContext, exc: BaseException) -> Iterator[RunRecord]:
        """Batch ``b`` lost with its worker: a batch is split into single runs (the death
        of a batch blames none of its runs, so the split does not spend an attempt); a
        single run is retried first, or recorded as failed after ``max_attempts``."""
        if len(b) > 1:
            queue.extendleft((([s], attempt) for s in reversed(b)))
        elif attempt < self.max_attempts:
            queue.appendleft((b, attempt + 1))
        else:
            yield failed_record(b[0], ctx, f"worker: the Dask worker process died while flying "
                                           f"this run, {attempt} times ({exc})", attempt)

    def _task_failed(self, b: list[PlannedRun], attempt: int, queue: deque[tuple[list[PlannedRun], int]],
                     ctx: RunContext, exc: BaseException) -> Iterator[RunRecord]:
        """Batch ``b``'s task failed otherwise (lost, cancelled): retried last, or each run
        recorded as failed after ``max_attempts``."""
        if attempt < self.max_attempts:
            queue.append((b, attempt + 1))
        else:
            for s in b:
                yield failed_record(s, ctx, f"worker: the Dask task failed {attempt} times "
                                            f"({type(exc).__name__}: {exc})", attempt)

    def _cancel(self) -> None:
        if self._futures:
            try:
                self.client.cancel(list(self._futures), force=True)
            except Exception:  # noqa: BLE001 - closing: the scheduler may be gone
                pass
            self._futures.clear()

    def close(self) -> None:
        self._cancel()
        if self._own:
            self.client.close()


def make_executor(workers: int | None, scheduler: Any, batch: int, n_todo: int,
                  connect_timeout_s: float = 10.0,
                  no_worker_timeout_s: float | None = NO_WORKER_TIMEOUT_S) -> Executor:
    """The executor for a sweep: Dask with a scheduler, else a pool (serial for one worker)."""
    if scheduler is not None:
        return DaskExecutor(scheduler, batch=batch, connect_timeout_s=connect_timeout_s,
                            no_worker_timeout_s=no_worker_timeout_s)
    n = max(1, int(workers if workers is not None else (os.cpu_count() or 1)))
    if n == 1 or n_todo <= 1:
        return SerialExecutor()
    return PoolExecutor(min(n, n_todo), batch)


def iter_records(executor: Executor, specs: Iterable[PlannedRun],
                 ctx: RunContext) -> Generator[RunRecord, None, None]:
    """``executor.run`` that always closes the executor (also on interrupt)."""
    try:
        yield from executor.run(list(specs), ctx)
    finally:
        executor.close()
