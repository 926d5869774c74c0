"""The recording opens with the time cursor at the first manoeuvre (issue 12, item 4).

Rerun's blueprint has no cursor field, so the cursor is placed through the viewer's control
API: at the end of a run streamed to a viewer, and by ``experiments/view_run.py`` for a
recording opened later. Checked against a real viewer: Rerun's own, headless, queried for
where its cursor stands. A headless viewer needs a graphics adapter (a GPU or Mesa's
lavapipe, ``apt install mesa-vulkan-drivers``); without one these tests are skipped, saying so.
"""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
import rerun as rr

from auvsim.results.recording import TIMELINE, free_port, place_cursor, rerun_executable

FIRST_MANOEUVRE_S = 10.0  # experiments/configs/depth_change.toml: the first reference step


@pytest.fixture(scope="module")
def headless_viewer():
    """A headless Rerun viewer on a free port, or a skip naming why none can run here."""
    if not hasattr(rr, "Viewer"):
        pytest.skip(f"rerun-sdk {rr.__version__} has no rr.Viewer (viewer control needs 0.47)")
    port = free_port()
    viewer = rr.Viewer.spawn(headless=True, port=port, hide_welcome_screen=True, executable_path=rerun_executable())
    try:
        viewer.get_state()
    except (ConnectionError, RuntimeError, TimeoutError) as exc:
        viewer.quit(wait=False)
        pytest.skip(f"no headless Rerun viewer here (no graphics adapter?): {' '.join(str(exc).split())[:120]}")
    yield viewer, f"rerun+http://127.0.0.1:{port}/proxy"
    viewer.quit()


def _cursor_of(viewer, store_id: str) -> tuple[str | None, float | None]:
    rec = next(r for r in viewer.get_state().recordings if r.store_id == store_id)
    return rec.current_timeline, None if rec.current_time is None else rec.current_time * 1e-9


def test_a_streamed_run_leaves_the_viewer_at_the_first_manoeuvre(tmp_path: Path, headless_viewer,
                                                                    experiment_script) -> None:
    viewer, url = headless_viewer
    mod = experiment_script("depth_change", "depth_change_cursor")
    rc = mod.main(["--out", str(tmp_path / "run"), "--plant", "paper", "--duration", "30", "--connect", "--url", url])
    assert rc == 0
    state = viewer.get_state()
    assert state.active_recording is not None
    timeline, at = _cursor_of(viewer, state.active_recording)
    assert timeline == TIMELINE
    assert at == pytest.approx(FIRST_MANOEUVRE_S, abs=1e-9)  # paused there: it has not moved on
    viewer.close("all")


def test_view_run_opens_a_run_folder_at_the_first_manoeuvre(tmp_path: Path, headless_viewer, experiment_script,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    viewer, url = headless_viewer
    run = tmp_path / "run"
    assert experiment_script("depth_change", "depth_change_cursor2").main(
        ["--out", str(run), "--plant", "paper", "--duration", "30", "--headless"]) == 0
    capsys.readouterr()
    view = experiment_script("view_run")
    assert view.main([str(run), "--url", url]) == 0
    assert f"cursor at t = {FIRST_MANOEUVRE_S:g} s ({TIMELINE}), paused" in capsys.readouterr().out
    state = viewer.get_state()
    assert _cursor_of(viewer, state.active_recording) == (TIMELINE, pytest.approx(FIRST_MANOEUVRE_S, abs=1e-9))
    # --at moves it elsewhere, so the first check was not the viewer's default position
    assert view.main([str(run / "recording.rrd"), "--url", url, "--at", "17.5"]) == 0
    state = viewer.get_state()
    assert _cursor_of(viewer, state.active_recording) == (TIMELINE, pytest.approx(17.5, abs=1e-9))
    viewer.close("all")


def test_view_run_screenshot_is_a_full_window_png(tmp_path: Path, headless_viewer, experiment_script) -> None:
    run = tmp_path / "run"
    assert experiment_script("depth_change", "depth_change_cursor3").main(
        ["--out", str(run), "--plant", "paper", "--duration", "20", "--headless"]) == 0
    png = tmp_path / "view.png"
    assert experiment_script("view_run").main([str(run), "--screenshot", str(png)]) == 0
    head = png.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", head[16:24])
    assert width >= 800 and height >= 600, (width, height)


def test_view_run_without_a_recording_is_one_line_exit_2(tmp_path: Path, experiment_script,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty").mkdir()
    assert experiment_script("view_run").main([str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "recording.rrd" in err[0] and str(tmp_path / "empty") in err[0], err


# ---------------------------------------------------------------- without a viewer
def test_placing_the_cursor_where_no_viewer_answers_returns_a_reason(free_port) -> None:
    """Optional: a run streamed to a viewer that went away must not fail on it."""
    reason = place_cursor(f"rerun+http://127.0.0.1:{free_port()}/proxy", FIRST_MANOEUVRE_S)
    assert isinstance(reason, str) and "127.0.0.1" in reason


@pytest.mark.parametrize("url, code, words", [
    ("http://127.0.0.1:1/x", 2, "--url http://127.0.0.1:1/x"),    # malformed: bad input
    ("rerun+http://127.0.0.1:{port}/proxy", 1, "the Rerun viewer at"),  # nothing listens there
])
def test_view_run_with_a_bad_or_dead_url_is_one_line(tmp_path: Path, experiment_script, free_port, url, code,
                                                     words, capsys: pytest.CaptureFixture[str]) -> None:
    rrd = tmp_path / "r.rrd"
    rrd.write_bytes(b"")  # never read: the URL fails first
    url = url.format(port=free_port())
    assert experiment_script("view_run").main([str(rrd), "--url", url]) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
