"""Rerun recordings of closed-loop runs. The only module that imports ``rerun``.

Entity layout of one run (prefixed by ``<run>/`` for every run after the main one; the
world is NED, x north, y east, z down)::

    world/vehicle                   position per sample (translation NED; the chase camera's frame)
    world/vehicle/body              attitude per sample (body FRD -> NED)
    world/vehicle/body/<geom>       hull and fins from the MJCF, static, body FRD
    world/vehicle/body/stern_plane/deflection      rotation by the actual plane angle per sample
    world/track                     the path flown (static, coloured and labelled per run)
    world/reference                 the commanded depth, a plane that follows the vehicle
    world/prediction                the MPC's predicted path over its horizon, per sample
    track_view/<run>/path           the path flown with depth exaggerated (see TRACK_VIEW)
    plots/<group>/<series>          time series, one unit per group (see SERIES)
    config                          the resolved configuration (TOML text), static

Timeline ``time`` is simulated time (a duration, s); the j-step predictions are drawn at
the time they predict, clipped to the run's planned duration. Samples are sent with
``rr.send_columns`` in batches as the run goes and flushed to the file, so an interrupted
run's recording holds its samples (benchmarks/bench_closed_loop.py measures the cost).

Sinks: the ``.rrd`` file is always written (:class:`Recorder`); a live viewer (spawned,
served on 127.0.0.1 or connected to) is a second, independent stream whose failure is a
one-line warning. Every flush has a timeout; a full disk is a :class:`RecordingError`.
Depth is plotted as ``-z`` so that a dive goes down as in the PNGs (the view says so).
"""

from __future__ import annotations

import argparse
import array
import atexit
import ctypes
import errno
import fcntl
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import termios
import threading
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal
from urllib.parse import urlparse

import numpy as np

# Rerun's own log lines (several per failed flush) would bury the one-line warnings and
# errors this module reports itself; RUST_LOG=warn (or any value) set by the user wins.
os.environ.setdefault("RUST_LOG", "off")
import rerun as rr  # noqa: E402
import rerun.blueprint as rrb  # noqa: E402

from auvsim.plant import frames
from auvsim.cli import InputError, RunFailed
from auvsim.sim.closed_loop import RunResult
from auvsim.results.metrics import Bounds
from auvsim.plant.drawing import Shape, ShapeKind, VehicleDrawing  # noqa: F401  (drawn here)

TIMELINE = "time"
APP_ID = "auv_depth_mpc"
#: seconds any flush may wait (a stalled sink or a full disk must not hang the run)
FLUSH_TIMEOUT_S = 10.0


def rerun_executable() -> str:
    """The ``rerun`` viewer/server binary of this environment (it ships in the rerun-sdk wheel).

    The binary itself, not the ``bin/rerun`` Python wrapper: a process started from the
    wrapper leaves the real server running, orphaned, when it is terminated.
    """
    try:
        import rerun_cli

        binary = Path(rerun_cli.__file__).parent / "rerun"
        if binary.exists():
            return str(binary)
    except ImportError:
        pass
    beside = Path(sys.executable).parent / "rerun"
    found = str(beside) if beside.exists() else shutil.which("rerun")
    if found is None:
        raise FileNotFoundError("the rerun CLI (from rerun-sdk) is not on PATH nor beside the Python executable")
    return found


def _rgba8(rgba: Sequence[float]) -> list[int]:
    return [int(round(255 * c)) for c in rgba]


class RecordingError(RunFailed):
    """The recording file could not be written (a full disk, a stalled writer)."""


# ----------------------------------------------------------------------------- styles
#: Colours of the runs in a recording (tracks, predicted paths, the main series' shade):
#: the main run first, then comparison runs.
RUN_COLORS: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189), (140, 86, 75), (227, 119, 194),
)

#: entity suffix -> (legend name with unit, colour of the main run). Bounds are grey.
SERIES: dict[str, tuple[str, tuple[int, int, int]]] = {
    "plots/depth/actual": ("z [m]", (31, 119, 180)),
    "plots/depth/reference": ("r [m]", (214, 39, 40)),
    "plots/depth/measured": ("measured [m]", (170, 170, 170)),
    "plots/depth/predicted_1_step": ("1-step pred. [m]", (44, 160, 44)),
    "plots/depth/predicted_p_step": ("p-step pred. [m]", (148, 103, 189)),
    "plots/delta/command": ("command [rad]", (31, 119, 180)),
    "plots/delta/actual": ("plane [rad]", (255, 127, 14)),
    "plots/delta/min": ("bound [rad]", (120, 120, 120)),
    "plots/delta/max": ("bound [rad]", (120, 120, 120)),
    "plots/delta_rate/command": ("d delta/dt [rad/s]", (31, 119, 180)),
    "plots/delta_rate/min": ("rate bound [rad/s]", (120, 120, 120)),
    "plots/delta_rate/max": ("rate bound [rad/s]", (120, 120, 120)),
    "plots/pitch/theta": ("theta [rad]", (31, 119, 180)),
    "plots/pitch/measured": ("measured [rad]", (170, 170, 170)),
    "plots/pitch/min": ("soft bound [rad]", (120, 120, 120)),
    "plots/pitch/max": ("soft bound [rad]", (120, 120, 120)),
    "plots/pitch_rate/q": ("pitch rate q [rad/s]", (31, 119, 180)),
    "plots/pitch_rate/measured": ("gyro q [rad/s]", (170, 170, 170)),
    "plots/heave/w": ("heave w [m/s]", (31, 119, 180)),
    "plots/heave/measured": ("DVL w [m/s]", (170, 170, 170)),
    "plots/water/current_down": ("vertical current [m/s]", (31, 119, 180)),
    "plots/qp_slack/epsilon": ("slack epsilon [-]", (214, 39, 40)),
    "plots/qp_iterations/iterations": ("QP iterations [count]", (255, 127, 14)),
    "plots/qp_solve_time/solve_time_ms": ("solve time [ms]", (44, 160, 44)),
    "plots/qp_status/status": ("status code (see tab)", (31, 119, 180)),
    "plots/innovation/depth": ("innovation depth [m]", (31, 119, 180)),
    "plots/innovation/pitch": ("innovation pitch [rad]", (255, 127, 14)),
}

#: (group, view title) of the time-series views, one unit each.
VIEWS: dict[str, str] = {
    "depth": "Depth [m], drawn as -z: down is deeper",
    "delta": "Stern plane delta [rad] (hard bounds grey)",
    "pitch": "Pitch theta [rad], nose-up + (soft bound grey)",
    "delta_rate": "Plane rate [rad/s]",
    "pitch_rate": "Pitch rate q [rad/s]",
    "heave": "Heave w [m/s]",
    "water": "Vertical current [m/s], down +",
    "qp_slack": "QP slack epsilon [-]",
    "qp_iterations": "QP iterations [count]",
    "qp_solve_time": "QP solve time [ms]",
    "qp_status": "Controller status [code]",
    "innovation": "Estimator innovation [m, rad]",
    "disturbance": "Disturbance estimates [model units]",
}
_NEGATED = ("plots/depth/",)  # series drawn as -value (depth down)
#: Series a comparison run (index > 0) does not repeat: its measurements, predictions, the
#: common reference and the common bounds (they would double every legend).
_MAIN_ONLY = ("/measured", "/predicted_1_step", "/predicted_p_step", "/min", "/max", "plots/depth/reference")


def _shade(rgb: Sequence[int], index: int) -> list[int]:
    """The main run's colour; comparison runs are lighter (blended towards white)."""
    if index == 0:
        return list(rgb)
    a = 0.55
    return [int(round(c + a * (255 - c))) for c in rgb]


def exaggeration(horizontal_m: float, vertical_m: float) -> int:
    """Depth exaggeration of the track view: a 1-2-5 factor that makes the depth span about
    a fifth of the horizontal extent (1 when depth already shows)."""
    if vertical_m <= 0 or horizontal_m <= 0:
        return 1
    want = 0.2 * horizontal_m / vertical_m
    best = 1
    for f in (1, 2, 5, 10, 20, 50, 100, 200, 500):
        if f <= want:
            best = f
    return best


# ----------------------------------------------------------------------- the layout
def blueprint(
    prefixes: Sequence[str] = ("",),
    duration_s: float | None = None,
    track_exaggeration: int = 1,
    chase_eye_m: tuple[float, float, float] = (-6.0, -5.0, -2.5),
    chase_target_m: tuple[float, float, float] = (1.5, 0.0, 0.0),
    first_manoeuvre_s: float | None = None,
) -> rrb.Blueprint:
    """Default layout: the 3D scene beside grouped plots, one unit per plot.

    ``prefixes`` are the entity roots of the runs (``""`` for the main run). Every time
    series view shows ``[0, duration_s]`` (the whole run). The chase camera sits at ``chase_eye_m`` looking at
    ``chase_target_m``, relative to the main run's vehicle in NED axes (m).
    """
    axis_x = None
    if duration_s is not None:
        axis_x = rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.absolute(seconds=0.0),
                                                       end=rrb.TimeRangeBoundary.absolute(seconds=duration_s)))

    def ts(group: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin="/", contents=[f"/{p}plots/{group}/**" for p in prefixes], name=VIEWS[group],
                                  axis_x=axis_x, plot_legend=rrb.PlotLegend(corner=rrb.components.Corner2D.RightTop))

    chase = rrb.EyeControls3D(kind=rrb.components.Eye3DKind.Orbital, position=chase_eye_m,
                              look_target=chase_target_m, eye_up=(0.0, 0.0, -1.0))
    plots = rrb.Vertical(
        ts("depth"), ts("delta"), ts("pitch"),
        rrb.Tabs(ts("delta_rate"), ts("pitch_rate"), ts("heave"), ts("water")),
        row_shares=[3, 2, 2, 2],
    )
    side = rrb.Vertical(
        rrb.Tabs(
            rrb.Spatial3DView(origin="/track_view", contents=["/track_view/**"],
                              name=f"Track, depth x{track_exaggeration} (NED, z down)"),
            rrb.Spatial3DView(origin=f"/{prefixes[0]}world/vehicle", contents=[f"/{p}world/**" for p in prefixes],
                              name="Vehicle (chase view, NED)", eye_controls=chase),
        ),
        rrb.Tabs(
            ts("qp_slack"), ts("qp_iterations"), ts("qp_solve_time"), ts("qp_status"),
            ts("innovation"), ts("disturbance"),
            rrb.TextDocumentView(origin="/about", name="About this recording"),
            rrb.TextDocumentView(origin="/config", name="Configuration"),
        ),
        row_shares=[3, 2],
    )
    # Rerun's blueprint has no time-cursor field (rerun.io/docs, "Control playback": "The time
    # panel blueprint has no field for the position of the time cursor"), so the cursor is
    # placed through the viewer's control API (place_cursor: a viewer the run streams to,
    # and experiments/view_run.py for a recording opened later); the first manoeuvre's time
    # is also in the "About" tab. A ``#when=time@10s`` fragment on a file's URL is ignored
    # (rerun 0.47 applies it to server dataset segments only; checked with rr.Viewer).
    time_panel = rrb.TimePanel(timeline=TIMELINE, state="collapsed")  # the cursor bar only: room for the plots
    return rrb.Blueprint(rrb.Horizontal(side, plots, column_shares=[2, 3]), time_panel, collapse_panels=True)


def place_cursor(viewer_url: str, time_s: float) -> str | None:
    """Put the time cursor of the viewer at ``viewer_url`` at ``time_s`` on the run's
    timeline, paused (Rerun's viewer control, ``rr.Viewer``, rerun-sdk >= 0.47).

    The blueprint cannot do this (its time panel has no cursor field), so a viewer this
    project spawns or connects to gets it at the end of the run, and
    ``experiments/view_run.py`` does it for a recording opened later. Returns None when
    done, else the reason in a few words (no viewer answers there, an older rerun-sdk).
    """
    try:
        viewer, _ = _viewer(viewer_url, headless=False)
        viewer.set_time(TIMELINE, duration=float(time_s), play_state="paused")
    except (InputError, ViewerError) as exc:  # no viewer control there, or an older rerun-sdk
        return str(exc)
    except Exception as exc:  # noqa: BLE001  optional: whatever the bindings raise, the run goes on
        if "Unimplemented" in str(exc):  # a Rerun server, not a viewer
            return f"{viewer_url} is a Rerun server, not a viewer; experiments/view_run.py places it"
        return f"no viewer control at {viewer_url}: {_last_error_line(str(exc))}"
    return None


class ViewerError(RunFailed):
    """A Rerun viewer could not be started, reached or driven (one line, for the scripts)."""


@dataclass(frozen=True)
class ViewedRecordings:
    """What a viewer opened for :func:`view_recordings`: the viewer's URL, the recordings'
    store ids, and where its time cursor stands (timeline name, seconds) once placed."""

    viewer_url: str
    store_ids: tuple[str, ...]
    cursor_timeline: str | None
    cursor_s: float | None


def view_recordings(paths: Sequence[Path], cursor_s: float | None, url: str | None = None,
                    screenshot: Path | None = None, timeout_s: float = 60.0) -> ViewedRecordings:
    """Open ``.rrd`` files in a Rerun viewer with the time cursor at ``cursor_s``, paused.

    ``url``: a running viewer (``rerun+http://HOST:PORT/proxy``); without it a viewer is
    spawned on a free port of 127.0.0.1 (detached, so it outlives the script), or, with
    ``screenshot``, a headless one that saves a PNG of its whole window and quits. Waits
    (at most ``timeout_s``) until every file is loaded before placing the cursor.
    Raises :class:`ViewerError` when no viewer can be started or reached.
    """
    headless = screenshot is not None and url is None
    viewer, url = _viewer(url, headless)
    try:
        store_ids = tuple(sid for p in paths for sid in viewer.open(str(Path(p).resolve())).store_ids)
        state = _wait_loaded(viewer, store_ids, timeout_s)
        if cursor_s is not None:
            for sid in store_ids or (None,):  # every opened recording (None: the viewer's active one)
                viewer.set_time(TIMELINE, duration=float(cursor_s), play_state="paused", recording=sid)
            state = viewer.get_state()
        if screenshot is not None:
            time.sleep(2.0)  # the panels draw after the cursor moves; a software rasteriser is slow
            viewer.save_screenshot(str(screenshot))
    except (ConnectionError, RuntimeError, TimeoutError, OSError) as exc:
        raise ViewerError(f"the Rerun viewer at {url}: {_last_error_line(str(exc))}") from None
    finally:
        if headless:
            viewer.quit()
    # the first file's recording (the one the cursor is meant for), else the viewer's active one
    wanted = store_ids[0] if store_ids else state.active_recording
    active = next((r for r in state.recordings if r.store_id == wanted), None)
    at = None if active is None or active.current_time is None else active.current_time * 1e-9
    return ViewedRecordings(url, store_ids, None if active is None else active.current_timeline, at)


def _viewer(url: str | None, headless: bool) -> tuple[Any, str]:
    """A connection to the viewer at ``url``, or a viewer spawned on a free port of 127.0.0.1
    (headless, or detached so it outlives the script), and its URL."""
    viewer_cls = getattr(rr, "Viewer", None)
    if viewer_cls is None:
        raise ViewerError(f"rerun-sdk {rr.__version__} has no viewer control (rr.Viewer needs 0.47 or later)")
    try:
        if url is not None:
            return viewer_cls.connect(url), url
        port = free_port()
        return (viewer_cls.spawn(headless=headless, port=port, hide_welcome_screen=True,
                                 detach_process=not headless, executable_path=rerun_executable()),
                f"rerun+http://127.0.0.1:{port}/proxy")
    except ValueError as exc:  # a malformed URL: bad input
        raise InputError(f"--url {url}: {_last_error_line(str(exc))} "
                         f"(expected rerun+http://HOST:PORT/proxy)") from None
    except (ConnectionError, RuntimeError, TimeoutError, OSError) as exc:
        where = f"at {url}" if url else "could not start"
        raise ViewerError(f"the Rerun viewer {where}: {_last_error_line(str(exc))}") from None


def _wait_loaded(viewer: Any, store_ids: Sequence[str], timeout_s: float) -> Any:
    """The viewer's state once the recordings ``store_ids`` are open and none is still loading
    (a viewer may hold other recordings already)."""
    t_end = time.monotonic() + timeout_s
    while True:
        state = viewer.get_state()
        open_now = {r.store_id for r in state.recordings}
        if all(s in open_now for s in store_ids) and not state.loading:
            return state
        if time.monotonic() > t_end:
            n = sum(s in open_now for s in store_ids)
            raise TimeoutError(f"{n} of {len(store_ids)} recordings loaded after {timeout_s:g} s")
        time.sleep(0.2)


def web_viewer_url(web_port: int, data_url: str) -> str:
    """The web viewer on 127.0.0.1:``web_port`` opening ``data_url`` (an ``.rrd`` over HTTP
    or a ``rerun+http`` gRPC URL)."""
    return f"http://127.0.0.1:{web_port}/?url={data_url}"


# ------------------------------------------------------------------- live viewers
@dataclass(frozen=True)
class LiveSink:
    """Where to stream a run live, besides the file: Rerun's standard script options.

    kind: ``spawn`` (a local viewer), ``connect`` (a running viewer or server at ``url``),
    ``serve`` (a gRPC server and the web viewer on free ports of 127.0.0.1), ``stdout``.
    """

    kind: Literal["spawn", "connect", "serve", "stdout"]
    url: str | None = None


def add_rerun_args(ap: argparse.ArgumentParser) -> None:
    """Rerun's standard script options (``rr.script_add_args``): --headless, --connect,
    --serve, --url, --save, --stdout. Without any, a viewer is spawned (Rerun's default)."""
    group = ap.add_argument_group("Rerun (the run's recording.rrd is always written)")
    rr.script_add_args(group)  # type: ignore[arg-type]


def live_sink_from_args(args: argparse.Namespace) -> LiveSink | None:
    """The live sink the standard options ask for (``None`` with ``--headless``)."""
    if getattr(args, "stdout", False):
        return LiveSink("stdout")
    if getattr(args, "serve", False):
        return LiveSink("serve")
    if getattr(args, "connect", False) or getattr(args, "url", None):
        return LiveSink("connect", args.url or "rerun+http://127.0.0.1:9876/proxy")
    if getattr(args, "headless", False):
        return None
    return LiveSink("spawn")


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def port_is_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _reachable(host: str, port: int, timeout_s: float = 1.0) -> bool:
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def _die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    """Linux: the child gets SIGTERM when this process dies (even by SIGKILL)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


class _FileWriter:
    """Drains a named pipe into one or more files, in a thread of its own.

    Rerun's FileSink writes the encoded stream into ``pipe``; this thread copies it into
    ``targets``. A write error (a full disk) is kept in ``error`` and the pipe goes on being
    drained (the data is dropped), so the sink never blocks or fails and closing it never
    hangs. ``drained`` waits until everything written to the pipe so far is in the files.
    """

    def __init__(self, targets: Sequence[Path]) -> None:
        self.error: OSError | None = None
        self._dir = Path(tempfile.mkdtemp(prefix="auvsim-rrd-"))
        self.pipe = self._dir / "recording.pipe"
        os.mkfifo(self.pipe, 0o600)
        self._files: list[Any] = []
        try:
            for target in targets:
                target.parent.mkdir(parents=True, exist_ok=True)
                self._files.append(open(target, "wb"))  # noqa: SIM115 - closed by the thread
        except OSError:
            self.abandon()
            raise
        self._lock = threading.Condition()
        self._idle = True
        self._eof = False
        self._thread = threading.Thread(target=self._run, name="auvsim-rrd-writer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        fd = os.open(self.pipe, os.O_RDONLY)  # returns once the sink has opened its end
        try:
            while True:
                with self._lock:
                    self._idle = True
                    self._lock.notify_all()
                data = os.read(fd, 1 << 20)
                if not data:
                    break
                with self._lock:
                    self._idle = False
                if self.error is None:
                    try:
                        for f in self._files:
                            f.write(data)
                            f.flush()
                    except OSError as exc:
                        self.error = exc
        finally:
            os.close(fd)
            for f in self._files:
                try:
                    f.close()
                except OSError as exc:
                    self.error = self.error or exc
            with self._lock:
                self._eof = True
                self._lock.notify_all()

    def drained(self, timeout_s: float) -> bool:
        """Wait (at most ``timeout_s``) until the pipe is empty and its last read written."""
        t_end = time.monotonic() + timeout_s
        with self._lock:
            while not self._eof:
                if self._idle and _pipe_pending(self.pipe) == 0:
                    return True
                left = t_end - time.monotonic()
                if left <= 0:
                    return False
                self._lock.wait(min(left, 0.01))
        return True

    def finish(self, timeout_s: float) -> bool:
        """After the sink closed its end: wait for the thread to write the rest and close."""
        self._thread.join(timeout_s)
        done = not self._thread.is_alive()
        if done:
            shutil.rmtree(self._dir, ignore_errors=True)
        return done

    def abandon(self) -> None:
        for f in self._files:
            f.close()
        shutil.rmtree(self._dir, ignore_errors=True)


def _pipe_pending(pipe: Path) -> int:
    """Bytes waiting in a named pipe (FIONREAD on a non-blocking read end)."""
    fd = os.open(pipe, os.O_RDONLY | os.O_NONBLOCK)
    try:
        buf = array.array("i", [0])
        fcntl.ioctl(fd, termios.FIONREAD, buf)
        return int(buf[0])
    finally:
        os.close(fd)


#: plot entity (under the run's prefix) -> the RunResult signal it shows, as logged (SI units).
_SIGNAL_PLOTS: tuple[tuple[str, str], ...] = (
    ("plots/depth/actual", "depth_m"), ("plots/depth/reference", "reference_depth_m"),
    ("plots/depth/measured", "depth_meas_m"), ("plots/delta/command", "delta_cmd_rad"),
    ("plots/delta/actual", "delta_rad"), ("plots/delta_rate/command", "delta_rate_rad_s"),
    ("plots/pitch/theta", "pitch_rad"), ("plots/pitch/measured", "pitch_meas_rad"),
    ("plots/pitch_rate/q", "pitch_rate_rad_s"), ("plots/pitch_rate/measured", "pitch_rate_meas_rad_s"),
    ("plots/heave/w", "heave_mps"), ("plots/heave/measured", "heave_meas_mps"),
    ("plots/qp_slack/epsilon", "epsilon"), ("plots/qp_status/status", "qp_status"),
    ("plots/qp_iterations/iterations", "qp_iterations"), ("plots/water/current_down", "current_down_mps"),
)


class _SampleColumns:
    """Samples ``k0..k1`` of one run, sent as columns on the run's timeline by ``scalars``."""

    def __init__(self, recorder: Recorder, result: RunResult, k0: int, k1: int, prefix: str) -> None:
        self.recorder, self.result, self.k0, self.k1, self.prefix = recorder, result, k0, k1, prefix
        self.index = recorder._index.get(prefix, 0)
        self.label = recorder.labels.get(prefix, prefix)
        self.s = {name: arr[k0:k1] for name, arr in result.signals.items()}
        self.times = [rr.TimeColumn(TIMELINE, duration=self.s["t"])]
        self.n = len(self.s["t"])

    def scalars(self, path: str, values: np.ndarray, idx: list | None = None) -> None:
        """One scalar series (comparison runs skip the main-only ones; depth entities negated)."""
        if self.index > 0 and path.endswith(_MAIN_ONLY):
            return
        if path.startswith(_NEGATED):
            values = -values
        self.recorder._cols(f"{self.prefix}{path}", self.times if idx is None else idx,
                            rr.Scalars.columns(scalars=values))


class Recorder:
    """Writes one run (or several overlaid) to ``path`` (``.rrd``), and optionally live.

    The file is its own stream: a live sink that fails (a viewer that cannot start, a
    server that cannot be reached or goes away) costs a one-line warning, never the file.

    Args:
        path: the ``.rrd`` file (always written).
        prefixes: entity roots of the runs, main run first (``""``); see :func:`blueprint`.
        labels: legend label of each run (by prefix), e.g. ``{"": "mujoco plant"}``.
        live: a :class:`LiveSink`, or None for the file only.
        save: a second ``.rrd`` file (Rerun's ``--save``).
        recording_name: shown in the viewer's recording list.
        properties: recording properties (plant, controller, scenario, seed ...).
        duration_s: planned duration of the run(s): the plots' time range; predictions are
            clipped to it.
        first_manoeuvre_s: time of the first reference step (the time panel's selection start).
        track_exaggeration: depth exaggeration of the track view (stated in its title).
        recording_id: the recording's id (default: a fresh one).
    """

    def __init__(
        self,
        path: Path | str,
        prefixes: Sequence[str] = ("",),
        labels: Mapping[str, str] | None = None,
        live: LiveSink | None = None,
        save: Path | str | None = None,
        recording_name: str | None = None,
        properties: Mapping[str, Any] | None = None,
        duration_s: float | None = None,
        first_manoeuvre_s: float | None = None,
        track_exaggeration: int = 1,
        recording_id: str | None = None,
    ) -> None:
        self.path = Path(path)
        self.prefixes = list(prefixes)
        self.labels = {p: (labels or {}).get(p, p.rstrip("/") or "run") for p in self.prefixes}
        self.duration_s = duration_s
        self.first_manoeuvre_s = first_manoeuvre_s
        self.track_exaggeration = int(track_exaggeration)
        self.process: subprocess.Popen | None = None
        self.url: str | None = None
        self.web_url: str | None = None
        self.warnings: list[str] = []
        self._bp = blueprint(self.prefixes, duration_s, self.track_exaggeration, first_manoeuvre_s=first_manoeuvre_s)
        rid = recording_id or os.urandom(8).hex()
        self.rec = rr.RecordingStream(APP_ID, recording_id=rid)
        # Rerun's FileSink writes into a pipe that _FileWriter drains into the file(s): that
        # sink's writer thread exits on a write error (a full disk) and leaves a queued flush
        # unanswered, so the next flush without a timeout (``disconnect``, Rerun's own at
        # exit) would wait for ever. Here the sink never sees the disk; a failed write is an
        # OSError in _FileWriter, reported by the next flush, and the pipe keeps draining.
        targets = [self.path] + ([Path(save)] if save is not None else [])
        try:
            self._writer = _FileWriter(targets)
            self.rec.set_sinks(rr.FileSink(str(self._writer.pipe)), default_blueprint=self._bp)
        except OSError as exc:
            raise self._file_error(exc) from None
        except RuntimeError as exc:
            self._writer.abandon()
            raise self._file_error(exc) from None
        self.live: rr.RecordingStream | None = None
        self._live_kind = live.kind if live else None
        if live is not None:
            self._start_live(live, rid)
        self._streams = [self.rec] + ([self.live] if self.live is not None else [])
        if recording_name:
            for r in self._streams:
                r.send_recording_name(recording_name)
        if properties:
            values = {k: str(v) for k, v in properties.items() if v is not None}
            for r in self._streams:
                r.send_property("run", rr.AnyValues(**values))  # type: ignore[arg-type]  # rerun's **kwargs: mypy matches them to drop_untyped_nones
        self._bounds: dict[str, Bounds] = {}
        self._drawing: dict[str, VehicleDrawing | None] = {}
        self._index: dict[str, int] = {p: i for i, p in enumerate(self.prefixes)}
        self._status_doc: set[str] = set()
        self._closed = False
        self._last_flush = time.monotonic()
        atexit.register(self.shutdown)

    # ------------------------------------------------------------------ live sinks
    def _warn(self, text: str) -> None:
        self.warnings.append(text)
        print(f"warning: {text}", file=sys.stderr)

    def _start_live(self, live: LiveSink, rid: str) -> None:
        stream = rr.RecordingStream(APP_ID, recording_id=rid)
        if live.kind == "stdout":
            stream.stdout(default_blueprint=self._bp)
            self.live = stream
        elif live.kind == "connect":
            self._connect(stream, live.url or "rerun+http://127.0.0.1:9876/proxy")
        else:
            self._start_process(stream, live.kind)

    def _connect(self, stream: rr.RecordingStream, url: str) -> None:
        """Stream to a running viewer or server at ``url`` (a warning if none answers)."""
        u = urlparse(url.replace("rerun+http", "http", 1).replace("rerun+https", "https", 1)
                     .replace("rerun://", "http://", 1))
        host, port = u.hostname or "127.0.0.1", u.port or 9876
        if not _reachable(host, port):
            self._warn(f"--connect: no Rerun server answers at {url}; "
                       f"the run is recorded to {self.path.name} in the run folder only")
            return
        stream.connect_grpc(url, default_blueprint=self._bp)
        self.url, self.live = url, stream

    def _start_process(self, stream: rr.RecordingStream, kind: str) -> None:
        """spawn / serve: the rerun binary bound to loopback on free ports (a warning if it cannot start)."""
        if kind == "spawn" and sys.platform.startswith("linux") and not (
                os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            self._warn(f"no display (DISPLAY and WAYLAND_DISPLAY unset): no Rerun viewer is spawned; the run is "
                       f"recorded to {self.path.name} in the run folder "
                       f"(use --headless to silence this, --serve for the web viewer)")
            return
        grpc = free_port()
        web = free_port() if kind == "serve" else None
        what = "viewer" if kind == "spawn" else "server"
        reason = self._launch(kind, grpc, web)
        if reason is not None:
            self._warn(f"the Rerun {what} could not start ({reason}); "
                       f"the run is recorded to {self.path.name} in the run folder only")
            return
        self.url = f"rerun+http://127.0.0.1:{grpc}/proxy"
        if web is not None:
            self.web_url = web_viewer_url(web, self.url)
        stream.connect_grpc(self.url, default_blueprint=self._bp)
        self.live = stream

    def _launch(self, kind: str, grpc: int, web: int | None) -> str | None:
        """Start the rerun binary on ``grpc`` (and the web viewer on ``web``); None once it
        listens and stays up, else why not in a few words."""
        busy = [p for p in (grpc, web) if p is not None and not port_is_free(p)]
        if busy:
            return f"port {', '.join(map(str, busy))} on 127.0.0.1 is busy"
        args = ["--bind", "127.0.0.1", "--port", str(grpc)]
        if web is not None:
            args += ["--serve-web", "--web-viewer-port", str(web)]
        log = tempfile.TemporaryFile()
        env = {**os.environ, "RUST_LOG": os.environ.get("RUST_LOG", "off").replace("off", "error")}
        try:
            self.process = subprocess.Popen(
                [rerun_executable(), *args], stdout=subprocess.DEVNULL, stderr=log, env=env,
                preexec_fn=_die_with_parent if kind == "serve" else None)
        except OSError as exc:
            return str(exc.strerror)
        ready = self._wait_listening([grpc] + ([web] if web else []), timeout_s=15.0)
        if ready:  # a viewer listens before it opens its window, and may fail then
            t_end = time.monotonic() + (1.0 if kind == "spawn" else 0.3)
            while ready and time.monotonic() < t_end:
                ready = self.process.poll() is None
                time.sleep(0.05)
        if ready:
            return None
        log.seek(0)
        text = log.read().decode(errors="replace")
        self._stop_process()
        if "Address already in use" in text or "address in use" in text.lower():
            return f"port {grpc if web is None else f'{grpc} or {web}'} on 127.0.0.1 is busy"
        return _last_error_line(text)

    def _wait_listening(self, ports: list[int], timeout_s: float) -> bool:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            if self.process is not None and self.process.poll() is not None:
                return False
            if all(_reachable("127.0.0.1", p, 0.2) for p in ports):
                return True
            time.sleep(0.05)
        return False

    def _stop_process(self) -> None:
        proc, self.process = self.process, None
        if proc is None or proc.poll() is not None:
            return
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)

    def wait_serving(self, stop: Any = None) -> None:
        """Keep a served viewer up until Ctrl-C / SIGTERM (``stop.requested``) or it exits."""
        if self.process is None or self._live_kind != "serve":
            return
        try:
            while self.process.poll() is None and not (stop is not None and stop.requested):
                time.sleep(0.1)
        except KeyboardInterrupt:
            pass
        finally:
            self.shutdown()

    def shutdown(self, keep_viewer: bool = False) -> None:
        """Close the streams and stop a served viewer (a spawned one stays with ``keep_viewer``)."""
        try:
            self.close()
        except RecordingError:
            pass
        if self._live_kind == "serve" or not keep_viewer:
            self._stop_process()

    # ------------------------------------------------------------------ the file
    def _write_out(self, timeout_s: float) -> None:
        """Push what was logged through the pipe to the file(s), waiting at most
        ``timeout_s``; a failed write (a full disk) or a timeout is a :class:`RecordingError`."""
        t_end = time.monotonic() + timeout_s
        try:
            self.rec.flush(timeout_sec=timeout_s)  # encoded and in the pipe
        except RuntimeError as exc:
            raise self._file_error(exc) from None
        if not self._writer.drained(max(0.0, t_end - time.monotonic())):
            raise self._file_error(TimeoutError(f"the file writer did not take the data within {timeout_s:g} s"))
        if self._writer.error is not None:
            raise self._file_error(self._writer.error)

    def _file_error(self, exc: BaseException) -> RecordingError:
        size = self.path.stat().st_size if self.path.exists() else 0
        try:
            free = shutil.disk_usage(self.path.parent).free
        except OSError:
            free = None
        text = (exc.strerror or str(exc)) if isinstance(exc, OSError) else str(exc)
        no_space = isinstance(exc, OSError) and exc.errno == errno.ENOSPC
        if no_space or (free is not None and free < 1 << 20) or "No space left" in text:
            return RecordingError(f"{self.path}: disk full (no space left on device); the recording stops at "
                                  f"{size} bytes")
        return RecordingError(f"{self.path}: the recording could not be written ({text}); it stops at {size} bytes")

    def flush(self, timeout_s: float = FLUSH_TIMEOUT_S, every_s: float = 0.0) -> None:
        """Push what was logged to the file (waiting at most ``timeout_s``); the live sink is
        not waited for. With ``every_s`` > 0, only if the last flush is that many wall seconds old."""
        now = time.monotonic()
        if every_s > 0 and now - self._last_flush < every_s:
            return
        self._last_flush = now
        self._write_out(timeout_s)
        if self.live is not None:
            if self.process is not None and self.process.poll() is not None:  # our viewer/server is gone
                self._drop_live(RuntimeError(f"the Rerun process exited with status {self.process.returncode}"))
                return
            try:
                self.live.flush(timeout_sec=0.0)
            except RuntimeError as exc:
                self._drop_live(exc)

    def _drop_live(self, exc: BaseException) -> None:
        self._warn(f"live Rerun stream lost ({_last_error_line(str(exc))}); recording to {self.path} only")
        live, self.live = self.live, None
        self._streams = [self.rec]
        if live is not None:
            try:
                live.disconnect()
            except Exception:
                pass

    def close(self) -> None:
        """Flush (with timeouts) and close the sinks: writes the file footer."""
        if self._closed:
            return
        self._closed = True
        err: RecordingError | None = None
        try:
            self._write_out(FLUSH_TIMEOUT_S)
        except RecordingError as exc:
            err = exc
        self.rec.disconnect()  # writes the footer into the pipe: never waits on the disk
        if not self._writer.finish(FLUSH_TIMEOUT_S) and err is None:
            err = self._file_error(TimeoutError(f"the file writer did not finish within {FLUSH_TIMEOUT_S:g} s"))
        if err is None and self._writer.error is not None:
            err = self._file_error(self._writer.error)
        if self.live is not None:
            try:
                self.live.flush(timeout_sec=5.0)
            except RuntimeError as exc:
                self._warn(f"live Rerun stream did not take everything ({_last_error_line(str(exc))}); "
                           f"the full recording is {self.path}")
            if self._live_kind in ("spawn", "connect") and self.url and self.first_manoeuvre_s is not None:
                reason = place_cursor(self.url, self.first_manoeuvre_s)
                if reason is not None:
                    self._warn(f"the viewer's time cursor stays where it is ({reason})")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self.live.disconnect()
        if err is not None:
            raise err

    # ------------------------------------------------------------------ fan-out
    def _log(self, path: str, data: Any, static: bool = False) -> None:
        for r in self._streams:
            r.log(path, data, static=static)

    def _cols(self, path: str, indexes: list, columns: Any) -> None:
        for r in self._streams:
            r.send_columns(path, indexes=indexes, columns=columns)

    # ------------------------------------------------------------------ static content
    def log_config(self, config_toml: str, about: str | None = None) -> None:
        """The resolved configuration as a text document, an explanation, and the NED convention."""
        self._log("config", rr.TextDocument(config_toml, media_type="text/plain"), static=True)
        self._log("/", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
        runs = "\n".join(f"* `{p or '/'}`: {self.labels[p]}" + (" (main run)" if i == 0 else
                                                           " (comparison: lighter, thinner lines)")
                         for i, p in enumerate(self.prefixes))
        first = f"\n\nThe first manoeuvre starts at t = {self.first_manoeuvre_s:g} s." \
            if self.first_manoeuvre_s is not None else ""
        text = (about or "") + first + (
            "\n\n## Runs\n" + runs +
            "\n\n## Reading the plots\n"
            "* Depth is drawn as -z, so a dive goes down as in the PNGs; values are metres below the surface.\n"
            "* The j-step predictions are drawn at the time they predict, clipped to the run.\n"
            f"* The track view exaggerates depth x{self.track_exaggeration}.\n"
            "* Units are in every series name; one unit per plot.\n")
        self._log("about", rr.TextDocument(text.strip() + "\n", media_type="text/markdown"), static=True)
        self._log("track_view", rr.Transform3D(scale=[1.0, 1.0, float(self.track_exaggeration)]), static=True)
        self._log("track_view", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)

    def log_static(self, drawing: VehicleDrawing | None, bounds: Bounds, prefix: str = "",
                   index: int | None = None) -> None:
        """Vehicle shapes and series styles of one run (comparison runs lighter and thinner)."""
        index = self._index.get(prefix, 0) if index is None else index
        if prefix not in self._index:
            self._index[prefix] = index
            self.labels.setdefault(prefix, prefix.rstrip("/") or "run")
        label = self.labels[prefix]
        self._log(f"{prefix}world/vehicle", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)  # chase frame
        if drawing is not None:
            for shape in drawing.shapes:
                base = (f"{prefix}world/vehicle/body" if shape.parent == "body"
                        else f"{prefix}world/vehicle/body/stern_plane/deflection")
                path = f"{base}/{shape.name}"
                if shape.parent == "plane":
                    center = np.asarray(shape.center_m) - np.asarray(drawing.hinge_m)
                else:
                    center = np.asarray(shape.center_m)
                q = frames.quat_wxyz_to_xyzw(shape.quat_wxyz)
                color = _rgba8(shape.rgba[:3] + ((shape.rgba[3] if index == 0 else 0.35),))  # comparison: ghosts
                if shape.kind in ("ellipsoid", "sphere"):
                    self._log(path, rr.Ellipsoids3D(half_sizes=[shape.half_sizes], centers=[center],
                                                    quaternions=[q], colors=[color], fill_mode="solid"), static=True)
                elif shape.kind == "box":
                    self._log(path, rr.Boxes3D(half_sizes=[shape.half_sizes], centers=[center],
                                               quaternions=[q], colors=[color], fill_mode="solid"), static=True)
                else:  # capsule / cylinder along the shape's z axis, drawn as a capsule
                    radius, _, half_len = shape.half_sizes
                    axis = frames.rotmat_from_quat_wxyz(shape.quat_wxyz)[:, 2]
                    start = center - half_len * axis
                    self._log(path, rr.Capsules3D(lengths=[2 * half_len], radii=[radius], translations=[start],
                                                  quaternions=[_quat_z_to(axis)], colors=[color]), static=True)
            self._log(f"{prefix}world/vehicle/body/stern_plane", rr.Transform3D(translation=drawing.hinge_m),
                      static=True)
        suffix = f" ({label})" if len(self.prefixes) > 1 else ""
        main_width, comp_width = 2.5, 1.2
        for path, (name, series_color) in SERIES.items():
            if index > 0 and path.endswith(_MAIN_ONLY):
                continue
            bound = path.endswith(("/min", "/max"))
            width = 1.0 if bound else (main_width if index == 0 else comp_width)
            visible = not path.endswith("/measured")  # noisy measurements: off by default, one click on
            self._log(f"{prefix}{path}", rr.SeriesLines(names=name + suffix, colors=[_shade(series_color, index)],
                                                         widths=width, visible_series=[visible]), static=True)
        self._bounds[prefix] = bounds
        self._drawing[prefix] = drawing

    # ---------------------------------------------------------------- per-sample content
    def log_samples(self, result: RunResult, k0: int = 0, k1: int | None = None, prefix: str = "") -> None:
        """Send samples ``k0..k1`` (exclusive) of ``result`` as columns; cheap per sample."""
        k1 = result.n_samples if k1 is None else k1
        if k1 <= k0:
            return
        if prefix not in self._status_doc:
            self._status_doc.add(prefix)
            codes = "\n".join(f"{c} = {n}" for c, n in sorted(result.status_names.items()))
            self._log(f"{prefix}qp_status_codes", rr.TextDocument(
                "plots/qp_status shows the controller's status per sample as a code:\n" + codes,
                media_type="text/plain"), static=True)
        cols = _SampleColumns(self, result, k0, k1, prefix)
        for path, name in _SIGNAL_PLOTS:
            cols.scalars(path, cols.s[name])
        cols.scalars("plots/qp_solve_time/solve_time_ms", cols.s["solve_time_s"] * 1e3)
        b = self._bounds.get(prefix, Bounds())
        for group, limit in (("delta", b.delta_rad), ("delta_rate", b.delta_rate_rad_s), ("pitch", b.theta_rad)):
            if limit is not None:
                cols.scalars(f"plots/{group}/min", np.full(cols.n, -limit))
                cols.scalars(f"plots/{group}/max", np.full(cols.n, limit))
        self._log_estimator(cols)
        if "z" in result.output_names:
            self._log_depth_predictions(cols, result.output_names.index("z"))
        self._log_world(cols)

    def _log_estimator(self, cols: _SampleColumns) -> None:
        """Innovation per output and the disturbance estimates (their series named once)."""
        result, k0, k1, prefix = cols.result, cols.k0, cols.k1, cols.prefix
        for j, name in enumerate(result.output_names):
            series = {"z": "depth", "theta": "pitch"}.get(name, name)
            cols.scalars(f"plots/innovation/{series}", result.innovation[k0:k1, j])
        for j in range(result.d_est.shape[1] if result.d_est.ndim == 2 else 0):
            path = f"plots/disturbance/d{j}"
            if k0 == 0:
                self._log(f"{prefix}{path}", rr.SeriesLines(
                    names=f"d_est[{j}] [model units]" + (f" ({cols.label})" if len(self.prefixes) > 1 else ""),
                    colors=[_shade(RUN_COLORS[j % len(RUN_COLORS)], cols.index)]), static=True)
            cols.scalars(path, result.d_est[k0:k1, j])

    def _log_depth_predictions(self, cols: _SampleColumns, jz: int) -> None:
        """The 1-step and p-step depth predictions, drawn at the time they predict, clipped to the run."""
        result, t = cols.result, cols.s["t"]
        t_end = self.duration_s if self.duration_s is not None else math.inf
        p = result.y_pred.shape[1]
        for name, j in (("1_step", 1), ("p_step", p)):
            t_target = t + j * result.Ts
            keep = t_target < t_end + 1e-9
            if np.any(keep):
                cols.scalars(f"plots/depth/predicted_{name}", result.y_pred[cols.k0:cols.k1, j - 1, jz][keep],
                             idx=[rr.TimeColumn(TIMELINE, duration=t_target[keep])])

    def _log_world(self, cols: _SampleColumns) -> None:
        """3D: vehicle pose, plane deflection, reference plane, predicted path."""
        result, k0, k1, prefix, times, n = cols.result, cols.k0, cols.k1, cols.prefix, cols.times, cols.n
        pos = result.position_ned_m[k0:k1]
        self._cols(f"{prefix}world/vehicle", times, rr.Transform3D.columns(translation=pos))
        self._cols(f"{prefix}world/vehicle/body", times,
                   rr.Transform3D.columns(quaternion=frames.quat_wxyz_to_xyzw(result.quat_nb_wxyz[k0:k1])))
        drawing = self._drawing.get(prefix)
        if drawing is not None:
            axis = np.asarray(drawing.hinge_axis, dtype=float)
            half = 0.5 * cols.s["delta_rad"]
            qp = np.column_stack([np.outer(np.sin(half), axis), np.cos(half)])  # xyzw
            self._cols(f"{prefix}world/vehicle/body/stern_plane/deflection", times,
                       rr.Transform3D.columns(quaternion=qp))
        ref_center = np.column_stack([pos[:, 0], pos[:, 1], cols.s["reference_depth_m"]])
        self._cols(f"{prefix}world/reference", times,
                   rr.Boxes3D.columns(centers=ref_center, half_sizes=np.tile([15.0, 15.0, 0.01], (n, 1)),
                                      colors=np.tile([214, 39, 40, 60], (n, 1))))
        if "z" not in result.output_names:
            return
        jz = result.output_names.index("z")
        p = result.y_pred.shape[1]
        ahead = np.arange(1, p + 1) * result.Ts * np.maximum(cols.s["surge_mps"], 0.0)[:, None]  # (n, p) m
        strips = np.stack([pos[:, 0:1] + ahead, np.repeat(pos[:, 1:2], p, axis=1), result.y_pred[k0:k1, :, jz]],
                          axis=-1)  # (n, p, 3)
        if k0 == 0:
            self._log(f"{prefix}world/prediction", rr.LineStrips3D.from_fields(
                colors=[_shade(RUN_COLORS[cols.index % len(RUN_COLORS)], 0)],
                labels=[f"MPC prediction ({cols.label})"], show_labels=False), static=True)
        self._cols(f"{prefix}world/prediction", times,
                   rr.LineStrips3D.columns(strips=strips).partition([1] * n))  # one (p, 3) strip per sample

    def log_track(self, result: RunResult, prefix: str = "") -> None:
        """The path flown, coloured and labelled per run: in the world and in the track view."""
        if not result.n_samples:
            return
        index = self._index.get(prefix, 0)
        color = list(RUN_COLORS[index % len(RUN_COLORS)])
        label = self.labels.get(prefix, prefix)
        pos = result.position_ned_m[np.all(np.isfinite(result.position_ned_m), axis=1)]
        self._log(f"{prefix}world/track", rr.LineStrips3D([pos], colors=[color], labels=[label]), static=True)
        root = f"track_view/{prefix.rstrip('/') or 'main'}"
        # Radius.ui_points is typed ArrayLike in rerun, LineStrips3D's radii narrower: ignores below are for that.
        path_radius = [rr.components.Radius.ui_points(2.0 if index == 0 else 1.2)]
        self._log(f"{root}/path", rr.LineStrips3D([pos], colors=[color],
                                                  labels=[f"{label} (depth x{self.track_exaggeration})"],
                                                  radii=path_radius),  # type: ignore[arg-type]
                  static=True)
        if index == 0:
            ref = np.column_stack([pos[:, 0], pos[:, 1], result.signals["reference_depth_m"][: len(pos)]])
            thin = [rr.components.Radius.ui_points(1.0)]
            self._log("track_view/reference", rr.LineStrips3D([ref], colors=[[214, 39, 40]], labels=["reference r"],
                                                              radii=thin), static=True)  # type: ignore[arg-type]
            self._log("track_view/surface", rr.LineStrips3D([[[pos[0, 0], 0.0, 0.0], [pos[-1, 0], 0.0, 0.0]]],
                                                            colors=[[90, 160, 220]], labels=["surface"]), static=True)


def _last_error_line(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    for ln in reversed(lines):
        if "rror" in ln:
            return ln[-200:]
    return lines[-1][-200:] if lines else "no message"


def _quat_z_to(axis: np.ndarray) -> list[float]:
    """xyzw quaternion rotating +z onto the unit vector ``axis``."""
    z = np.array([0.0, 0.0, 1.0])
    a = axis / np.linalg.norm(axis)
    c = float(np.dot(z, a))
    if c < -1 + 1e-12:
        return [1.0, 0.0, 0.0, 0.0]
    v = np.cross(z, a)
    q = np.array([v[0], v[1], v[2], 1.0 + c])
    return list(q / np.linalg.norm(q))


def write_runs(
    path: Path | str,
    results: dict[str, RunResult],
    config_toml: str,
    drawings: dict[str, VehicleDrawing | None],
    bounds: dict[str, Bounds],
    labels: Mapping[str, str] | None = None,
    recording_name: str | None = None,
    properties: Mapping[str, Any] | None = None,
    about: str | None = None,
) -> Path:
    """Write finished runs, overlaid on one timeline, to ``path`` (``.rrd``).

    Keys of ``results`` are entity prefixes (``""`` or ending in ``/``), the first the main run.
    """
    results = dict(results)
    durations = [r.scenario.run.duration_s for r in results.values()]
    first = next(iter(results.values()), None)
    rec = Recorder(path, prefixes=list(results), labels=labels, recording_name=recording_name, properties=properties,
                   duration_s=max(durations) if durations else None,
                   first_manoeuvre_s=first.scenario.reference.first_manoeuvre_s if first is not None else None,
                   track_exaggeration=track_exaggeration_of(first) if first is not None else 1)
    rec.log_config(config_toml, about)
    for prefix, result in results.items():
        rec.log_static(drawings.get(prefix), bounds.get(prefix, Bounds()), prefix=prefix)
        rec.log_samples(result, prefix=prefix)
        rec.log_track(result, prefix=prefix)
    rec.close()
    return Path(path)


def track_exaggeration_of(result_or_scenario: Any) -> int:
    """The track view's depth exaggeration for a run's scenario (planned path length against
    the reference's depth span)."""
    sc = getattr(result_or_scenario, "scenario", result_or_scenario)
    depths = [sc.reference.initial_depth_m] + [d for _, d in sc.reference.steps]
    return exaggeration(sc.plant.speed_mps * sc.run.duration_s, max(depths) - min(depths))


def write_recording(path: Path | str, result: RunResult, config_toml: str, drawing: VehicleDrawing | None,
                    bounds: Bounds) -> Path:
    """Write one finished run to ``path`` (``.rrd``) and return the path."""
    return write_runs(path, {"": result}, config_toml, {"": drawing}, {"": bounds})
