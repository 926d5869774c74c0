"""Screenshot a recording's default view in the Rerun web viewer, in headless Chromium.

Usage::

    python docs/screenshot_recording.py RUN/recording.rrd --out docs/recording_default_view.png
        [--wait 40] [--size 1800x1100] [--chromium chromium]

Serves the web viewer (the ``rerun`` binary of rerun-sdk) and the ``.rrd`` file (HTTP) on
free ports of 127.0.0.1 only, opens it in headless Chromium (software WebGL, SwiftShader) through
the DevTools protocol, waits ``--wait`` seconds for the viewer to load and lay out, and
writes a PNG of what a user sees first. Needs ``chromium`` (``apt-get install chromium``).
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import http.server
import json
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from auvsim.results.recording import free_port, rerun_executable, web_viewer_url  # noqa: E402


def _serve_file(path: Path) -> http.server.ThreadingHTTPServer:
    """Serve ``path``'s folder on a free port of 127.0.0.1 (CORS open, for the web viewer)."""

    class Handler(http.server.SimpleHTTPRequestHandler):
        def __init__(self, *a: object, **k: object) -> None:
            super().__init__(*a, directory=str(path.resolve().parent), **k)  # type: ignore[arg-type]

        def end_headers(self) -> None:
            self.send_header("Access-Control-Allow-Origin", "*")
            super().end_headers()

        def log_message(self, *a: object) -> None:
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def _wait_http(url: str, timeout_s: float) -> str:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                return r.read().decode()
        except OSError:
            time.sleep(0.3)
    raise TimeoutError(f"nothing answers at {url}")


async def _capture(ws_url: str, page_url: str, wait_s: float, width: int, height: int) -> bytes:
    import websockets  # noqa: PLC0415  optional, not a project dependency: only this script's capture needs it

    async with websockets.connect(ws_url, max_size=None) as ws:
        n = 0

        async def call(method: str, **params: object) -> dict:
            nonlocal n
            n += 1
            await ws.send(json.dumps({"id": n, "method": method, "params": params}))
            while True:
                msg = json.loads(await ws.recv())
                if msg.get("id") == n:
                    if "error" in msg:
                        raise RuntimeError(f"{method}: {msg['error']}")
                    return msg.get("result", {})

        await call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False)
        await call("Page.enable")
        await call("Page.navigate", url=page_url)
        await asyncio.sleep(wait_s)
        shot = await call("Page.captureScreenshot", format="png")
        return base64.b64decode(shot["data"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("rrd", type=Path, help="the recording")
    ap.add_argument("--out", type=Path, required=True, help="PNG to write")
    ap.add_argument("--wait", type=float, default=40.0, help="seconds to let the viewer load")
    ap.add_argument("--size", default="1800x1100", help="window size WxH, pixels")
    ap.add_argument("--chromium", default="chromium", help="the Chromium executable")
    args = ap.parse_args(argv)
    if not args.rrd.is_file():
        print(f"error: {args.rrd}: recording not found", file=sys.stderr)
        return 2
    browser = shutil.which(args.chromium)
    if browser is None:
        print(f"error: --chromium {args.chromium}: not found (apt-get install chromium)", file=sys.stderr)
        return 2
    width, height = (int(v) for v in args.size.lower().split("x"))
    grpc, web, cdp = free_port(), free_port(), free_port()
    viewer = subprocess.Popen([rerun_executable(), "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc),
                               "--web-viewer-port", str(web)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    files = _serve_file(args.rrd)  # the .rrd over HTTP on 127.0.0.1, for the viewer's ?url=
    profile = tempfile.mkdtemp(prefix="chromium-profile-")
    chrome = None
    try:
        _wait_http(f"http://127.0.0.1:{web}/", 60)
        chrome = subprocess.Popen(
            [browser, "--headless=new", "--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader",
             "--enable-unsafe-swiftshader", f"--window-size={width},{height}", f"--user-data-dir={profile}",
             "--remote-debugging-address=127.0.0.1", f"--remote-debugging-port={cdp}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _wait_http(f"http://127.0.0.1:{cdp}/json/version", 60)
        targets = json.loads(_wait_http(f"http://127.0.0.1:{cdp}/json/list", 10))
        page = next(t for t in targets if t.get("type") == "page")
        page_url = web_viewer_url(web, f"http://127.0.0.1:{files.server_address[1]}/{args.rrd.name}")
        print(f"opening {page_url}")
        png = asyncio.run(_capture(page["webSocketDebuggerUrl"], page_url, args.wait, width, height))
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_bytes(png)
        print(f"wrote {args.out} ({len(png)} bytes)")
    finally:
        for proc in (chrome, viewer):
            if proc is not None and proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
        shutil.rmtree(profile, ignore_errors=True)
        files.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
