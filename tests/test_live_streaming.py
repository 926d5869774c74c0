"""Live Rerun sinks: streaming to a running server, and serving bound to loopback only."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path
import signal
import warnings

import pytest
import numpy as np
from rerun.chunk import RrdReader

from auvsim.results.recording import LiveSink, Recorder, rerun_executable



def _listeners(port: int) -> list[str]:
    out = subprocess.run(["ss", "-ltnH"], capture_output=True, text=True, check=True).stdout
    return [line.split()[3] for line in out.splitlines() if line.split()[3].endswith(f":{port}")]


def _wait_listening(port: int, timeout: float = 20.0) -> list[str]:
    t_end = time.time() + timeout
    while time.time() < t_end:
        found = _listeners(port)
        if found:
            return found
        time.sleep(0.2)
    raise AssertionError(f"nothing listens on {port}")


@pytest.mark.skipif(subprocess.run(["which", "ss"], capture_output=True).returncode != 0, reason="needs ss")
def test_serve_binds_loopback_only(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "r.rrd", prefixes=[""], live=LiveSink("serve"))
    proc = rec.process
    try:
        assert proc is not None and rec.url and rec.web_url
        grpc = int(rec.url.split(":")[2].split("/")[0])
        web = int(rec.web_url.split(":")[2].split("/")[0])
        for port in (grpc, web):
            addrs = _wait_listening(port)
            assert all(a.startswith("127.0.0.1:") for a in addrs), addrs
        rec.log_config("a = 1\n")
    finally:
        rec.shutdown()
    assert proc.poll() is not None  # the server is stopped with the recorder
    assert (tmp_path / "r.rrd").stat().st_size > 0


def test_connect_streams_a_run_to_a_running_server(tmp_path: Path, free_port, experiment_script) -> None:
    """depth_change --connect streams the whole run to a gRPC server started beforehand; the
    server (rerun --save) writes what it received, which is read back and checked."""
    port = free_port()
    received = tmp_path / "received.rrd"
    server = subprocess.Popen([rerun_executable(), "--save", str(received), "--bind", "127.0.0.1",
                               "--port", str(port)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_listening(port)
        mod = experiment_script("depth_change", "depth_change_live")
        out = tmp_path / "live"
        rc = mod.main(["--out", str(out), "--plant", "paper", "--duration", "20",
                       "--connect", "--url", f"rerun+http://127.0.0.1:{port}/proxy"])
        assert rc == 0
        assert (out / "metrics.json").exists() and (out / "recording.rrd").stat().st_size > 0  # the file too
    finally:
        # let the server drain the stream: wait until the file stops growing
        size, t_end = -1, time.time() + 30
        while time.time() < t_end:
            now = received.stat().st_size if received.exists() else 0
            if now == size and now > 0:
                break
            size = now
            time.sleep(0.5)
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a streamed file has no footer
        chunks = list(RrdReader(received).stream())
    depth = [c for c in chunks if str(c.entity_path) == "/plots/depth/actual" and not c.is_static]
    n = sum(c.num_rows for c in depth)
    arrays = np.load(out / "arrays.npz")
    assert n == len(arrays["signal_depth_m"]) == 100  # every sample of the 20 s run at Ts = 0.2 s
    assert "/world/vehicle/body/hull" in {str(c.entity_path) for c in chunks}
