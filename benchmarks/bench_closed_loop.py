"""Closed-loop speed: simulated seconds per wall second, logging off and on, against bare
``mujoco.mj_step`` on the same vehicle model in the same process.

Usage::

    python benchmarks/bench_closed_loop.py [--duration 60] [--repeats 3] [--cpu N] [--out FILE.json]

Rows (all in one process, pinned to one core, so the ratios are side by side):
  bare mj_step       the vehicle's MjModel stepped by ``mujoco.mj_step`` alone (no project
                     hydrodynamics, no controller): the floor the issue measures against
  vehicle alone      the project's vehicle step (added mass, buoyancy, servo) with the plane held
  closed loop        sensors + Kalman filter + MPC (OSQP) + vehicle, logging off
  closed loop + rrd  the same, with the recording streamed to a file AS THE RUN GOES (every
                     50 samples sent and flushed, as depth_change.py does), file closed

Targets: the whole loop, MPC included, at most 3x the bare physics cost (issue 4); the
closed loop with the recording streamed at least 1,000x real time on one core (issue 12).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core: no BLAS thread pool

import mujoco  # noqa: E402

from auvsim import hydrodynamics  # noqa: E402
from auvsim.closed_loop import run_closed_loop  # noqa: E402
from auvsim.experiment import (  # noqa: E402
    build_controller, build_plant, config_record, config_text, controller_bounds, controller_config, fly,
    vehicle_drawing,
)
from auvsim.recording import Recorder  # noqa: E402
from auvsim.scenario import load_scenario  # noqa: E402

SCENARIO = Path(__file__).resolve().parents[1] / "experiments" / "configs" / "depth_change.toml"


def _best(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3, help="repeats; the best is reported")
    ap.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    ap.add_argument("--cpu", type=int, default=None, help="core to pin to (default: the first allowed)")
    args = ap.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        cpu = args.cpu if args.cpu is not None else min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})  # threads started from now on (Rerun's writer) share it

    scenario = load_scenario(SCENARIO).with_values({"run.duration_s": args.duration, "plant.kind": "mujoco"})
    plant = build_plant(scenario)
    vehicle = plant.vehicle
    m, d = vehicle.model, vehicle.data
    n_steps = int(round(args.duration / m.opt.timestep))

    # Bare mj_step on the same model: same state, no project callbacks.
    def bare() -> None:
        hydrodynamics.unregister(m)  # MuJoCo's own physics only (its fluid model included)
        try:
            mujoco.mj_resetData(m, d)
            d.qpos[2] = -20.0
            for _ in range(n_steps):
                mujoco.mj_step(m, d)
        finally:
            hydrodynamics.register(vehicle.hydro)

    def vehicle_alone() -> None:
        vehicle.reset(depth_m=20.0, speed_mps=scenario.plant.speed_mps)
        vehicle.step(n_steps)

    ctrl = build_controller(scenario)  # built once; every run resets it (setup timed below)

    cfg = controller_config(scenario)
    text = config_text(config_record(scenario, {"mpc": cfg}))
    drawing = vehicle_drawing()
    bounds = controller_bounds(cfg, tuple(ctrl.model.output_names))

    def closed_loop(record: bool) -> None:
        if not record:
            run_closed_loop(scenario, plant, ctrl, seed=0)
            return
        with tempfile.TemporaryDirectory() as tmp:
            rec = Recorder(Path(tmp) / "r.rrd", duration_s=args.duration,
                           first_manoeuvre_s=scenario.reference.steps[0][0])
            rec.log_config(text)
            rec.log_static(drawing, bounds)
            fly(scenario, plant, ctrl, seed=0, recorder=rec)  # streamed and flushed every 50 samples
            rec.close()

    setup = _best(lambda: build_controller(scenario), args.repeats)
    rows = {
        "bare mj_step": _best(bare, args.repeats),
        "vehicle alone": _best(vehicle_alone, args.repeats),
        "closed loop": _best(lambda: closed_loop(False), args.repeats),
        "closed loop + rrd": _best(lambda: closed_loop(True), args.repeats),
    }
    base = rows["bare mj_step"]
    print(f"{args.duration:.0f} s simulated, physics dt {m.opt.timestep * 1e3:.1f} ms, "
          f"control Ts {build_controller(scenario).Ts * 1e3:.0f} ms; best of {args.repeats}")
    print(f"{'':20s} {'wall s':>8s} {'sim s / wall s':>15s} {'x bare':>7s}")
    for name, wall in rows.items():
        print(f"{name:20s} {wall:8.3f} {args.duration / wall:15.1f} {wall / base:7.2f}")
    print(f"controller set-up (once per run in a study: OSQP set-up, Kalman DARE): {setup * 1e3:.1f} ms")
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "all"
    print(f"pinned to cpu {cpus}; closed loop + rrd (streamed): {args.duration / rows['closed loop + rrd']:.0f}x "
          f"real time (target >= 1000x)")
    if args.out:
        args.out.write_text(json.dumps({
            "duration_s": args.duration, "physics_dt_s": m.opt.timestep,
            "wall_s": rows, "ratio_to_bare": {k: v / base for k, v in rows.items()},
            "controller_setup_s": setup,
            "statistic": f"best of {args.repeats}",
        }, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
