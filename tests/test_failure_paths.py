"""Every failure path of issue 12, as a user meets it: the run folder, live sinks, signals,
a full disk and bad input. Scripts run as subprocesses where the signal, stderr or exit
status is what is tested."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path
import errno
import importlib.util

import numpy as np
import pytest
from rerun.chunk import RrdReader

from auvsim.paths import CONFIG_DIR, EXPERIMENTS_DIR, REPO_ROOT
from auvsim.results import recording
SCRIPT = EXPERIMENTS_DIR / "depth_change.py"
PAPER = CONFIG_DIR / "paper_reproduction.toml"


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(MUJOCO_GL="disable", **extra)
    return env


def _run(*args: str, timeout: float = 240, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=timeout,
                          env=env or _env(), cwd=REPO_ROOT)


def _digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def _samples(rrd: Path, entity: str = "/plots/depth/actual") -> int:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sum(c.num_rows for c in RrdReader(rrd).stream() if str(c.entity_path) == entity and not c.is_static)


def _no_traceback(text: str) -> None:
    assert "Traceback" not in text, text


def _listening(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return True
    except OSError:
        return False


@pytest.fixture(scope="module")
def good_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("good") / "run"
    r = _run("--out", str(out), "--plant", "paper", "--scenario", str(PAPER), "--duration", "20", "--seed", "5",
             "--headless")
    assert r.returncode == 0, r.stderr
    return out


# ------------------------------------------------------------------ the run folder
def test_existing_out_is_refused_with_a_named_error(good_run: Path) -> None:
    before = _digest(good_run)
    r = _run("--out", str(good_run), "--plant", "paper", "--duration", "10", "--headless")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--out" in lines[0] and "--force" in lines[0] and str(good_run) in lines[0]
    assert _digest(good_run) == before
    assert not list(good_run.parent.glob(".run.*"))  # no temporary folder left behind


# SIGTERM is out of the default run (75 s on two busy cores; the same stop path as SIGINT, and
# SIGTERM handling is also checked by the --serve test): ``pytest -m slow tests/test_failure_paths.py``.
@pytest.mark.parametrize("sig", [signal.SIGINT, pytest.param(signal.SIGTERM, marks=pytest.mark.slow)])
def test_an_interrupted_run_keeps_what_ran_and_never_touches_the_good_folder(good_run: Path, sig: int) -> None:
    """Ctrl-C / SIGTERM while a --force run streams: the earlier good folder is untouched,
    OUT.incomplete holds the samples so far (recording and metrics), exit 130, no traceback."""
    before = _digest(good_run)
    proc = subprocess.Popen([sys.executable, str(SCRIPT), "--out", str(good_run), "--force", "--plant", "paper",
                             "--scenario", str(PAPER), "--duration", "40000", "--headless", "--no-comparison"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), cwd=REPO_ROOT)
    try:
        t_end = time.time() + 120
        while time.time() < t_end:  # wait until samples reach the partial folder's recording
            rrds = list(good_run.parent.glob(".run.*.partial/recording.rrd"))
            if rrds and rrds[0].stat().st_size > 100_000:
                break
            time.sleep(0.2)
        else:
            raise AssertionError("the run never streamed")
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=240)  # the outputs of what ran are written first
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    _no_traceback(err)
    assert _digest(good_run) == before
    inc = good_run.with_name("run.incomplete")
    prov = json.loads((inc / "provenance.json").read_text())
    assert prov["status"] == "interrupted" and prov["wall_time_s"] > 0 and prov["cwd"] == str(REPO_ROOT)
    metrics = json.loads((inc / "metrics.json").read_text())
    n = metrics["metrics"]["n_samples"]
    assert 0 < n < 40000 / 0.2 and metrics["status"] == "interrupted"
    assert _samples(inc / "recording.rrd") == n  # every sample that ran reached the file
    assert len(np.load(inc / "arrays.npz")["signal_depth_m"]) == n
    assert "interrupted" in out
    shutil.rmtree(inc)


def test_force_replaces_a_folder_only_when_the_run_completes(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert _run("--out", str(out), "--plant", "paper", "--duration", "6", "--seed", "1", "--headless",
                "--no-comparison").returncode == 0
    r = _run("--out", str(out), "--force", "--plant", "paper", "--duration", "6", "--seed", "2", "--headless",
             "--no-comparison")
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "provenance.json").read_text())["seed"] == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_unwritable_out_is_one_line(tmp_path: Path) -> None:
    blocker = tmp_path / "file.txt"
    blocker.write_text("not a folder")
    r = _run("--out", str(blocker / "run"), "--plant", "paper", "--duration", "6", "--headless")
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "--out" in r.stderr
    _no_traceback(r.stderr)


# ------------------------------------------------------------------ live sinks
def test_a_viewer_that_cannot_start_is_a_warning_and_everything_is_written(tmp_path: Path) -> None:
    """No --headless and no display: Rerun's default (spawn a viewer) cannot work here."""
    out = tmp_path / "run"
    r = _run("--out", str(out), "--plant", "paper", "--duration", "10", "--no-comparison")
    assert r.returncode == 0, r.stderr
    warn = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(warn) == 1 and warn[0].startswith("warning:") and "recording.rrd" in warn[0]
    assert _samples(out / "recording.rrd") == 50
    for name in ("metrics.json", "arrays.npz", "fig06_depth.png", "config.toml", "provenance.json"):
        assert (out / name).exists(), name


def test_an_unreachable_server_is_a_warning_and_everything_is_written(tmp_path: Path, free_port) -> None:
    out = tmp_path / "run"
    t0 = time.time()
    r = _run("--out", str(out), "--plant", "paper", "--duration", "10", "--no-comparison", "--connect",
             "--url", f"rerun+http://127.0.0.1:{free_port()}/proxy")
    assert r.returncode == 0, r.stderr
    warn = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(warn) == 1 and "no Rerun server answers" in warn[0]
    assert _samples(out / "recording.rrd") == 50 and (out / "metrics.json").exists()
    assert time.time() - t0 < 120


def test_serve_chooses_free_ports_and_sigterm_leaves_no_rerun_process(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, str(SCRIPT), "--out", str(out), "--plant", "paper", "--duration", "10",
                             "--no-comparison", "--serve"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env(), cwd=REPO_ROOT)
    lines: list[str] = []
    try:
        t_end = time.time() + 180
        while time.time() < t_end:
            line = proc.stderr.readline()
            if not line:
                break
            lines.append(line)
            if "until Ctrl-C" in line:
                break
        url = next(ln for ln in lines if ln.startswith("web viewer:"))
        web, grpc = (int(x) for x in re.findall(r"127\.0\.0\.1:(\d+)", url)[:2])
        assert _listening(web) and _listening(grpc)
        children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
        assert children, "no rerun server child"
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0  # the run had completed; SIGTERM ends the serving like Ctrl-C
    time.sleep(0.5)
    assert not _listening(web) and not _listening(grpc)
    for pid in children:
        assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text(), pid
    assert _samples(out / "recording.rrd") == 50  # the file is written while serving too


def test_a_busy_port_is_named(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        monkeypatch.setattr(recording, "free_port", lambda: port)
        rec = recording.Recorder(tmp_path / "r.rrd", live=recording.LiveSink("serve"))
        try:
            assert rec.live is None and rec.process is None
            assert any(f"port {port}" in w and "busy" in w for w in rec.warnings), rec.warnings
        finally:
            rec.shutdown()
    assert (tmp_path / "r.rrd").stat().st_size > 0


# ------------------------------------------------------------------ full disk
def _can_mount_tmpfs(tmp: Path) -> bool:
    if shutil.which("unshare") is None:
        return False
    r = subprocess.run(["unshare", "-rm", "sh", "-c", f"mount -t tmpfs -o size=64k tmpfs {tmp}"],
                       capture_output=True, timeout=30)
    return r.returncode == 0


# A full disk used to hang the run under CPU load: Rerun's FileSink writer thread exits on a
# write error and leaves a flush queued behind the failing write unanswered, so the next flush
# without a timeout (``disconnect``, Rerun's own at exit) waited for ever; the more the writer
# lagged (load), the likelier a flush was queued. The recorder now gives the sink a pipe that
# it drains into the file itself (auvsim.results.recording._FileWriter), so the sink never sees the disk.
def test_a_full_disk_is_a_named_error_not_a_hang(tmp_path: Path) -> None:
    disk = tmp_path / "disk"
    disk.mkdir()
    if not _can_mount_tmpfs(disk):
        pytest.skip("needs unshare -rm and tmpfs (user namespaces)")
    cmd = (f"mount -t tmpfs -o size=400k tmpfs {disk} && "
           f"timeout -s KILL 200 {sys.executable} {SCRIPT} --out {disk}/run "
           f"--plant paper --scenario {PAPER} --duration 6000 --headless --no-comparison; echo rc=$?; ls {disk}")
    t0 = time.time()
    # a private matplotlib config dir: in the user namespace the shared font-cache lock can stall
    r = subprocess.run(["unshare", "-rm", "sh", "-c", cmd], capture_output=True, text=True, timeout=300,
                       env=_env(MPLCONFIGDIR=str(tmp_path / "mpl"), HOME=str(tmp_path / "home"),
                                XDG_CACHE_HOME=str(tmp_path / "cache"), XDG_CONFIG_HOME=str(tmp_path / "config"),
                                XDG_DATA_HOME=str(tmp_path / "data")),
                       cwd=REPO_ROOT, stdin=subprocess.DEVNULL)
    assert time.time() - t0 < 300
    assert "rc=1" in r.stdout, r.stdout + r.stderr
    assert "run.incomplete" in r.stdout
    assert "disk full" in r.stdout and "recording.rrd" in r.stdout
    _no_traceback(r.stderr)


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize(("toml", "extra", "needle"), [
    ("name = 'x'\n[plant\n", [], "not valid TOML"),
    ("name = 'x'\n[plant]\nkind = 'paper'\nspeeed_mps = 3.0\n", [], "speeed_mps"),
    ("name = 'x'\n[plant]\nkind = 'paper'\nspeed_mps = 'fast'\n", [], "plant.speed_mps"),
    (None, [], "scenario file not found"),
    ("name = 'x'\n[plant]\nkind = 'mujoco'\nspeed_mps = 0.5\nexcess_weight_N = 500.0\n", [], "cannot fly level"),
    ("name = 'x'\n[plant]\nkind = 'paper'\n", ["--duration", "0"], "--duration"),
    ("name = 'x'\n[plant]\nkind = 'paper'\n", ["--duration", "0.3"], "--duration 0.3: must be a whole number"),
    ("name = 'x'\n[plant]\nkind = 'paper'\n[controller]\nconfig = 'nope.toml'\n", [], "controller.config"),
])
def test_bad_input_is_one_line_naming_file_and_key(tmp_path: Path, capsys: pytest.CaptureFixture, toml: str | None,
                                                   extra: list[str], needle: str, scenario_file,
                                                   experiment_script) -> None:
    mod = experiment_script("depth_change", "depth_change_bad")
    scenario = scenario_file(toml) if toml is not None else tmp_path / "missing.toml"
    out = tmp_path / "run"
    try:
        rc = mod.main(["--out", str(out), "--scenario", str(scenario), "--headless", *extra])
    except SystemExit as exc:  # argparse's own checks (e.g. --duration 0)
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and needle in lines[0], err
    if "--duration" not in needle:
        assert str(scenario) in lines[0]
    else:
        assert str(scenario) not in lines[0]  # the option is blamed, not the file
    _no_traceback(err)
    assert not out.exists() and not list(tmp_path.glob(".run.*"))  # nothing was started


def test_debug_shows_the_traceback_and_help_lists_exit_codes(tmp_path: Path, scenario_file) -> None:
    r = _run("--out", str(tmp_path / "r"), "--scenario", str(scenario_file("[plant\n")), "--debug", "--headless")
    assert r.returncode == 2 and "Traceback" in r.stderr and r.stderr.strip().splitlines()[-1].startswith("error:")
    h = _run("--help")
    assert h.returncode == 0
    text = " ".join(h.stdout.split())
    for code in ("0 done", "1 the run failed", "2 bad input", "3 the plant diverged", "130 interrupted"):
        assert code in text, code
    for opt in ("--headless", "--connect", "--serve", "--save", "--url", "--stdout", "--force", "--debug"):
        assert opt in text, opt


def test_other_experiment_scripts_give_one_line_errors(tmp_path: Path) -> None:
    """compare_linearization.py and calibrate_vehicle.py run under auvsim.cli.guarded."""
    script = EXPERIMENTS_DIR / "compare_linearization.py"
    r = subprocess.run([sys.executable, str(script), "--out", str(tmp_path / "cl"), "--scene",
                        str(tmp_path / "missing.xml")], capture_output=True, text=True, timeout=120, env=_env())
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "missing.xml" in lines[0]
    _no_traceback(r.stderr)
    r = subprocess.run([sys.executable, str(script), "--out", str(tmp_path / "cl"), "--scene",
                        str(tmp_path / "missing.xml"), "--debug"], capture_output=True, text=True, timeout=120,
                       env=_env())
    assert r.returncode == 2 and "Traceback" in r.stderr


def test_a_failing_file_write_is_named_and_nothing_waits_for_ever(tmp_path: Path) -> None:
    """/dev/full fails every write with ENOSPC: the flush names the disk, close() and the
    interpreter's exit (Rerun's atexit disconnect) return at once, in a process of its own."""
    if not Path("/dev/full").exists():
        pytest.skip("needs /dev/full")
    code = textwrap.dedent("""
        import sys, time
        import numpy as np
        import rerun as rr
        from auvsim.results.recording import Recorder, RecordingError
        rec = Recorder("/dev/full", duration_s=10.0)
        rec.log_config("a = 1")
        t = np.arange(1000) * 0.01
        rec._cols("plots/depth/actual", [rr.TimeColumn("time", duration=t)], rr.Scalars.columns(scalars=t))
        t0 = time.monotonic()
        for call in (rec.flush, rec.close):
            try:
                call()
                print(call.__name__, "no error")
            except RecordingError as exc:
                print(call.__name__, "error:", exc)
        print(f"took {time.monotonic() - t0:.1f} s")
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=_env(),
                       cwd=REPO_ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("flush error: /dev/full: disk full"), r.stdout
    assert lines[1].startswith("close error: /dev/full: disk full"), r.stdout
    assert float(lines[2].split()[1]) < 20.0
    _no_traceback(r.stderr)


def test_a_recording_that_cannot_start_fails_the_run_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """The recording's file cannot even be opened (here: no pipe can be made for it): exit 1,
    one error line naming it, OUT.incomplete/ with the configuration, no traceback."""
    def no_pipe(*_a: object, **_k: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(recording.os, "mkfifo", no_pipe)
    spec = importlib.util.spec_from_file_location("depth_change_norec", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "run"
    rc = mod.main(["--out", str(out), "--plant", "paper", "--scenario", str(PAPER), "--duration", "2",
                   "--headless", "--no-comparison"])
    captured = capsys.readouterr()
    assert rc == 1, captured.out + captured.err
    _no_traceback(captured.err)
    assert "disk full" in captured.out + captured.err and "recording.rrd" in captured.out + captured.err
    assert not out.exists() and (tmp_path / "run.incomplete" / "config.toml").is_file()
