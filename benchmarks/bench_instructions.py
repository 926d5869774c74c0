"""Instruction counts of the closed loop on the eq. 13 plant, for checkouts side by side.

Usage::

    python benchmarks/bench_instructions.py CHECKOUT [CHECKOUT ...] [--duration 60] [--runs 3]

For each checkout (a folder holding ``auvsim/`` and ``mpc/``, e.g. a ``git worktree add
--detach``) and each controller (``pid``, ``mpc``), flies ``run_closed_loop`` on the paper
plant of that checkout's ``experiments/configs/depth_change.toml`` for ``--duration`` s,
``--runs`` times, under valgrind's callgrind with instrumentation on only around those runs
(one warm-up run first: caches, lazy imports), and prints the instructions per run. Counts do
not depend on the machine's load, so they compare checkouts on a shared machine where timings
drift. Needs ``valgrind`` (``apt-get install valgrind``); BLAS runs single-threaded.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

CONTROLLERS = ("pid", "mpc")


def _child(checkout: Path, kind: str, duration_s: float, runs: int) -> None:
    """In the valgrind child: the warm-up run, then ``runs`` runs with instrumentation on."""
    sys.path.insert(0, str(checkout))
    # this checkout's packages, not the editable install's
    sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f).lower()]
    try:
        from auvsim.config.scenario import load_scenario  # noqa: PLC0415  the checkout's, after sys.path
        from auvsim.sim.closed_loop import run_closed_loop  # noqa: PLC0415
        from auvsim.sim.factories import build_controller, build_plant  # noqa: PLC0415
    except ImportError:  # a checkout from before the package layout (commit c278f1d and earlier)
        from auvsim.closed_loop import run_closed_loop  # type: ignore[no-redef]  # noqa: PLC0415
        from auvsim.experiment import build_controller, build_plant  # type: ignore[no-redef]  # noqa: PLC0415
        from auvsim.scenario import load_scenario  # type: ignore[no-redef]  # noqa: PLC0415
    sc = load_scenario(checkout / "experiments" / "configs" / "depth_change.toml")
    sc = dataclasses.replace(sc, run=dataclasses.replace(sc.run, duration_s=duration_s))
    run_closed_loop(sc, build_plant(sc, "paper"), build_controller(sc, kind), seed=0)
    built = [(build_plant(sc, "paper"), build_controller(sc, kind)) for _ in range(runs)]
    subprocess.run(["callgrind_control", "-i", "on", str(os.getpid())], check=True, capture_output=True)
    for plant, ctrl in built:
        run_closed_loop(sc, plant, ctrl, seed=0)
    subprocess.run(["callgrind_control", "-i", "off", str(os.getpid())], check=True, capture_output=True)


def count(checkout: Path, kind: str, duration_s: float, runs: int) -> int:
    """Instructions callgrind collected over the ``runs`` instrumented runs."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    proc = subprocess.run(
        ["valgrind", "--tool=callgrind", "--instr-atstart=no", "--callgrind-out-file=/dev/null",
         sys.executable, __file__, "--child", str(checkout), kind, str(duration_s), str(runs)],
        env=env, capture_output=True, text=True, check=True)
    found = re.search(r"Collected\s*:\s*(\d+)", proc.stderr)
    if found is None:
        raise RuntimeError(f"callgrind reported no count for {checkout} {kind}: {proc.stderr[-400:]}")
    return int(found.group(1))


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:
        _child(Path(argv[1]), argv[2], float(argv[3]), int(argv[4]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("checkouts", nargs="+", type=Path)
    ap.add_argument("--duration", type=float, default=60.0, help="simulated s per run")
    ap.add_argument("--runs", type=int, default=3, help="instrumented runs per checkout and controller")
    args = ap.parse_args(argv)
    if shutil.which("valgrind") is None or shutil.which("callgrind_control") is None:
        print("error: needs valgrind (apt-get install valgrind)", file=sys.stderr)
        return 2
    print(f"instructions per run of {args.duration:g} s on the eq. 13 plant (callgrind, {args.runs} runs)")
    first: dict[str, int] = {}
    for checkout in args.checkouts:
        for kind in CONTROLLERS:
            n = count(checkout.resolve(), kind, args.duration, args.runs) // args.runs
            first.setdefault(kind, n)
            print(f"{str(checkout):40s} {kind:4s} {n / 1e6:9.1f} M  ({n / first[kind]:.3f} x the first checkout)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
