"""Open a run's recording in the Rerun viewer, on the whole run, the cursor at the first manoeuvre.

Usage::

    python experiments/view_run.py RUN [RUN ...] [--at SECONDS] [--url URL] [--screenshot FILE.png] [--debug]

RUN is a run folder (``experiments/depth_change.py --out RUN``, ``compare_runs.py``,
``paper_reproduction.py``) or an ``.rrd`` file. A recording's blueprint cannot place Rerun's
time cursor, so ``rerun RUN/recording.rrd`` starts playing from t = 0; this script opens the
files in a viewer and puts the cursor, paused, at the start of the first manoeuvre (the first
reference step of the run's scenario; ``--at`` another time). Without ``--url`` it spawns a
viewer that stays open after the script ends; ``--url rerun+http://HOST:PORT/proxy`` drives a
running one; ``--screenshot`` runs a headless viewer (it needs a graphics adapter, e.g. Mesa's
lavapipe) and saves its window as a PNG.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from auvsim.cli import ArgumentParser, add_common_args, script_main
from auvsim.results.recording import view_recordings
from auvsim.results.runs import recording_of


def build_parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(description=__doc__.split("\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path, help="run folders or .rrd files (the first sets the cursor)")
    ap.add_argument("--at", type=float, default=None, help="cursor time in s (default: the first manoeuvre)")
    ap.add_argument("--url", default=None, help="a running viewer, rerun+http://HOST:PORT/proxy")
    ap.add_argument("--screenshot", type=Path, default=None, help="save the window of a headless viewer as a PNG")
    add_common_args(ap)
    return ap


def main(argv: list[str] | None = None) -> int:
    return script_main(build_parser, run, argv)


def run(args: argparse.Namespace, cmd: list[str]) -> int:
    files, first_manoeuvre = zip(*(recording_of(p) for p in args.runs), strict=True)
    cursor_s = args.at if args.at is not None else first_manoeuvre[0]
    viewed = view_recordings(list(files), cursor_s, url=args.url, screenshot=args.screenshot)
    if cursor_s is None:
        where = "cursor not placed (the run has no reference step: give --at)"
    elif viewed.cursor_s is None:
        where = f"cursor asked for t = {cursor_s:g} s, paused (the viewer did not report where it stands)"
    else:
        where = f"cursor at t = {viewed.cursor_s:g} s ({viewed.cursor_timeline}), paused"
    print(f"opened {len(viewed.store_ids)} recording(s) in the viewer at {viewed.viewer_url}; {where}")
    if args.screenshot is not None:
        print(f"screenshot: {args.screenshot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
