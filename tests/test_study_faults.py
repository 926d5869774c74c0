"""Faults a cluster-scale sweep survives: dead and added Dask workers, crashing runs, an
adaptive cluster that starts empty, a worker of another version, a killed or terminated driver.

The Dask tests start real worker processes (a few seconds each to import the stack); the
driver tests run the real command line. The slow ones (about 100 s together: every crash
restarts a worker) are marked ``slow``: run them with
``.venv/bin/python -m pytest -q -m slow tests/test_study_faults.py``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
import warnings
from dataclasses import replace
from pathlib import Path

import pytest

from auvsim.study import ResultStore, RunStatus, VersionMismatch, load_study, run_sweep
from auvsim.study.execute import DaskExecutor, NoWorkers, RunContext, _WorkerWatch, execute_run

from auvsim.paths import EXPERIMENTS_DIR, REPO_ROOT
from auvsim.study.version import current_version

from study_files import STUDY, write_study


def _study(tmp: Path, seeds: int = 2, duration: float = 8.0) -> Path:
    return write_study(tmp, STUDY.replace("seeds = [0, 1]", f"seeds = {{first = 0, count = {seeds}}}"),
                       duration=duration)


def _stored(out: Path) -> list:
    """Every stored record line of the current generation (duplicates kept)."""
    return list(ResultStore(out).records())


def _comparable(r) -> dict:
    m = {k: v for k, v in (r.metrics or {}).items() if not k.startswith(("solve_time", "controller_step", "wall_time"))}
    return {"status": r.status, "metrics": m, "trace": r.trace}


@pytest.fixture()
def dask_config():
    dask = pytest.importorskip("dask")
    pytest.importorskip("distributed")
    # One retry by the scheduler per lost task (default 3): the executor adds its own bound.
    # LocalCluster (a SpecCluster) hard-closes a worker's nanny for good when, 15 s
    # (``distributed.deploy.lost-worker-timeout``) after the worker left the scheduler, no
    # worker of that name is connected at that instant: with workers segfaulting again and
    # again, a restart is often in progress then, so the cluster dwindles to no worker at all
    # and the sweep would wait for one forever (seen in CI; reproduced with two workers and a
    # segfaulting task, stuck after 6 to 19 tasks, never in 203 with the timeout raised).
    # That is the local cluster's bookkeeping, not what the tests are about: keep the nannies.
    with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                          "distributed.deploy.lost-worker-timeout": "1h"}):
        yield


@pytest.mark.slow
def test_dask_worker_killed_and_added_mid_sweep_with_crashing_runs(tmp_path: Path, dask_config) -> None:
    """Kill a worker and add two mid-sweep while two runs segfault their workers: every run
    is recorded once, exactly the two crashing runs as failed, the rest as flown serially."""
    import distributed  # noqa: PLC0415  optional here: the dask_config fixture skips without it

    study = load_study(_study(tmp_path, seeds=4, duration=20.0))
    specs = study.expand()
    crash = frozenset({specs[3].id, specs[20].id})
    ref_ctx = RunContext(base=study.base, trace_dt_s=study.output.trace_dt_s)
    ref = {s.id: execute_run(s, ref_ctx) for s in specs if s.id not in crash}
    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40) as cluster, distributed.Client(cluster) as client:
        state = {"killed": False}

        def chaos(rec, n: int) -> None:
            if n == 3 and not state["killed"]:
                state["killed"] = True
                pids = client.run(os.getpid)
                os.kill(next(iter(pids.values())), signal.SIGKILL)  # a worker dies mid-sweep
                cluster.scale(3)  # and two join

        ex = DaskExecutor(client, batch=2, max_attempts=2, min_in_flight=1)
        report = run_sweep(study, out, executor=ex, progress=False, outputs=False, on_result=chaos, crash_ids=crash)
    recs = _stored(out)
    assert sorted(r.id for r in recs) == sorted(s.id for s in specs)  # none lost, none duplicated
    failed = {r.id for r in recs if r.status is RunStatus.FAILED}
    assert failed == crash and report.n_failed == 2 and report.complete
    assert all("worker process died" in r.error for r in recs if r.id in crash)
    for r in recs:
        if r.id not in crash:
            assert _comparable(r) == _comparable(ref[r.id])
            assert r.version["fingerprint"]  # every record carries its version
    # in flight: 2 tasks per thread connected at the time, so more once the workers joined
    assert ex.peak_in_flight >= 4
    assert len({r.worker for r in recs if r.worker}) >= 3


@pytest.mark.slow
def test_adaptive_dask_cluster_that_starts_empty(tmp_path: Path, dask_config) -> None:
    import distributed  # noqa: PLC0415  optional here: the dask_config fixture skips without it

    study = load_study(_study(tmp_path, seeds=1))
    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=0, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40) as cluster:
        cluster.adapt(minimum=0, maximum=2, interval="200ms", wait_count=50)
        with distributed.Client(cluster) as client:
            report = run_sweep(study, out, scheduler=client, progress=False, outputs=False)
    assert report.complete and report.n_run == len(study.expand()) == 8 and report.n_failed == 0


def test_dask_worker_of_another_version_refuses_to_run(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    study = load_study(_study(tmp_path, seeds=1))
    v = current_version(study.controller_files)
    other = replace(v, packages=tuple((k, "0.0" if k == "numpy" else ver) for k, ver in v.packages))
    ctx = RunContext(base=study.base, version=other)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) \
            as cluster, distributed.Client(cluster) as client:
        ex = DaskExecutor(client)
        with pytest.raises(VersionMismatch, match="numpy: 0.0 ->"):
            list(ex.run(study.expand(), ctx))
        ex.close()


def test_a_cluster_without_workers_stops_the_sweep_resumably(tmp_path: Path) -> None:
    """No worker connected for no_worker_timeout_s: NoWorkers (a ConnectionError naming the
    scheduler and the timeout) after about that time, the folder kept; the same study then
    resumes and completes elsewhere."""
    distributed = pytest.importorskip("distributed")
    study = load_study(_study(tmp_path, seeds=1, duration=4.0))
    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        ex = DaskExecutor(client, no_worker_timeout_s=1.5)
        t0 = time.monotonic()
        with pytest.raises(NoWorkers, match=r"no Dask worker connected to \S+://\S+ for \d+ s with \d+ task\(s\) "
                                            r"left \(no_worker_timeout_s = 1.5\)"):
            run_sweep(study, out, executor=ex, progress=False, outputs=False)
        waited = time.monotonic() - t0
    assert 1.5 <= waited < 15.0
    assert issubclass(NoWorkers, ConnectionError)  # the command line's exit status 2
    assert out.is_dir() and not _stored(out)
    report = run_sweep(study, out, workers=1, progress=False, outputs=False)
    assert report.complete and report.n_run == len(study.expand())
    with pytest.raises(ValueError, match="no_worker_timeout_s = 0"):
        DaskExecutor(client, no_worker_timeout_s=0)


def test_waiting_for_workers_warns_once_per_outage() -> None:
    watch = _WorkerWatch(None, "tcp://h:8786")       # no timeout: waits forever, but says so
    watch.warn_after_s = 0.0
    with pytest.warns(UserWarning, match=r"no Dask worker connected to tcp://h:8786 for \d+ s; waiting$"):
        watch.check(0, 3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        watch.check(0, 3)                            # once per outage
        watch.check(2, 3)                            # a worker: the outage is over
    with pytest.warns(UserWarning):
        watch.check(0, 3)                            # the next outage warns again


def test_unreachable_scheduler_is_a_named_error_before_the_folder_exists(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    study = load_study(_study(tmp_path, seeds=1))
    out = tmp_path / "out"
    t0 = time.monotonic()
    with pytest.raises(ConnectionError, match="cannot reach the Dask scheduler"):
        run_sweep(study, out, scheduler="tcp://127.0.0.1:9", progress=False, connect_timeout_s=1.0)
    assert not out.exists() and time.monotonic() - t0 < 20


def _session_members(sid: int) -> list[int]:
    """Pids of live processes in session ``sid`` (zombies excluded)."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2:].split()
        if fields[0] != "Z" and int(fields[3]) == sid:
            pids.append(int(d.name))
    return pids


def _start_cli(study_path: Path, out: Path) -> subprocess.Popen:
    cmd = [sys.executable, str(EXPERIMENTS_DIR / "mismatch_sweep.py"), "--config", str(study_path), "--out",
           str(out), "--workers", "2", "--no-progress"]
    return subprocess.Popen(cmd, cwd=REPO_ROOT, env={**os.environ, "MUJOCO_GL": "disable"}, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True)


def _wait_for_runs(out: Path, n: int, timeout: float = 90.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        lines = sum(len(p.read_bytes().splitlines()) for p in out.glob("results/gen-*/part-*.jsonl"))
        if lines >= n:
            return
        time.sleep(0.05)
    raise AssertionError(f"fewer than {n} runs stored after {timeout} s")


def test_no_child_outlives_a_killed_driver(tmp_path: Path) -> None:
    """SIGKILL the driver mid-sweep: within 5 s no process of its session is left and its
    stdout reaches end of file (a caller capturing output does not hang)."""
    study_path = _study(tmp_path, seeds=4, duration=60.0)
    out = tmp_path / "out"
    proc = _start_cli(study_path, out)
    _wait_for_runs(out, 2)
    assert len(_session_members(proc.pid)) >= 3  # driver, forkserver, workers
    eof = threading.Event()
    threading.Thread(target=lambda: (proc.stdout.read(), eof.set()), daemon=True).start()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 5.0
    while _session_members(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = _session_members(proc.pid)
    for pid in left:  # clean up before failing
        os.kill(pid, signal.SIGKILL)
    assert not left, f"processes alive 5 s after the driver was killed: {left}"
    assert eof.wait(1.0), "the driver's stdout is still held open"


@pytest.mark.slow
def test_sigterm_stops_like_ctrl_c_and_the_sweep_resumes(tmp_path: Path) -> None:
    study_path = _study(tmp_path, seeds=4, duration=60.0)
    out = tmp_path / "out"
    proc = _start_cli(study_path, out)
    _wait_for_runs(out, 2)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143 and b"interrupted by signal SIGTERM" in err and b"Traceback" not in err, err
    assert not _session_members(proc.pid)
    n_before = len(ResultStore(out).done())
    done = subprocess.run([sys.executable, str(EXPERIMENTS_DIR / "mismatch_sweep.py"), "--config",
                           str(study_path), "--out", str(out), "--workers", "2", "--no-progress"], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    ids = [r.id for r in _stored(out)]
    assert len(ids) == 32 == len(set(ids)) and f"{n_before} already done" in done.stdout
