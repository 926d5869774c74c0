"""Closed-loop speed: simulated seconds per wall second, logging off and on, against bare
``mujoco.mj_step`` on the same vehicle model in the same process, with the cost split by
component.

Usage::

    python benchmarks/bench_closed_loop.py [--duration 180] [--repeats 3] [--cpu N]
        [--dt SECONDS] [--convergence] [--out FILE.json]

Rows (all in one process, pinned to one core, so the ratios are side by side; best of
``--repeats``, the rows interleaved repeat by repeat so that a load change hits them alike):
  bare mj_step (py loop)  the vehicle's MjModel stepped by ``mujoco.mj_step`` one call per
                          step from Python (no project hydrodynamics, no controller)
  bare mj_step (nstep)    the same in one ``mj_step(m, d, nstep=N)`` call: MuJoCo's own floor
  vehicle alone           the project's vehicle step (its compiled loop: hydrodynamics,
                          hydrostatics, servo rate limit, water ramp) with the plane held and
                          the speed hold on, in control-sample chunks as the closed loop runs it
  closed loop             sensors + Kalman filter + MPC + vehicle, logging off
    of which controller   the controller's ``step`` (the run's own ``step_wall_s``, summed)
  recording alone         a finished run written to an ``.rrd`` as the run streams it
                          (batches, flushes, static content, file closed)
  closed loop + rrd       the closed loop with the recording streamed to a file AS THE RUN
                          GOES (as depth_change.py does), file closed

``--dt`` flies another physics step (scenario key ``run.physics_dt_s``); ``--convergence``
also flies the main job at dt/2 and dt/4 and prints the largest depth and pitch differences,
the figures any change of the physics step must show.

Target (issue 12): the closed loop with the recording streamed at least 1,000x real time on
one core. The load average is printed: on a shared machine compare ratios, not rates.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core: no BLAS thread pool

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from auvsim.plant import hydrodynamics  # noqa: E402
from auvsim.sim.closed_loop import RunResult, run_closed_loop  # noqa: E402
from auvsim.sim.factories import (  # noqa: E402
    build_controller, build_plant, controller_bounds, controller_config, vehicle_drawing,
)
from auvsim.results.run_folder import config_record, config_text  # noqa: E402
from auvsim.sim.streaming import fly  # noqa: E402
from auvsim.paths import CONFIG_DIR  # noqa: E402
from auvsim.results.recording import Recorder  # noqa: E402
from auvsim.config.scenario import load_scenario  # noqa: E402

SCENARIO = CONFIG_DIR / "depth_change.toml"


def _convergence(scenario, dt: float) -> dict[str, float]:
    """Largest |depth| and |pitch| differences of the main job at dt, dt/2 against dt/4."""
    runs = {}
    for f in (1, 2, 4):
        sc = scenario.with_values({"run.physics_dt_s": dt / f})
        runs[f] = run_closed_loop(sc, build_plant(sc), build_controller(sc), seed=0)
    ref = runs[4].signals
    out = {}
    for f in (1, 2):
        s = runs[f].signals
        out[f"dt/{f}: max |z - z(dt/4)| m"] = float(np.max(np.abs(s["depth_m"] - ref["depth_m"])))
        out[f"dt/{f}: max |theta - theta(dt/4)| rad"] = float(np.max(np.abs(s["pitch_rad"] - ref["pitch_rad"])))
    return out


class _Cases:
    """The rows' workloads on one scenario, MuJoCo plant and controller; each case returns its
    wall time, s (the timed regions are the same code as the closed loop's)."""

    def __init__(self, duration_s: float, dt: float | None) -> None:
        values: dict[str, object] = {"run.duration_s": duration_s, "plant.kind": "mujoco"}
        if dt is not None:
            values["run.physics_dt_s"] = dt
        self.duration_s = duration_s
        self.scenario = scenario = load_scenario(SCENARIO).with_values(values)
        self.plant = build_plant(scenario)
        self.vehicle = self.plant.vehicle
        self.m, self.d = self.vehicle.model, self.vehicle.data
        self.n_steps = int(round(duration_s / self.m.opt.timestep))
        self.ctrl = build_controller(scenario)  # built once; every run resets it (set-up timed below)
        self.per_sample = int(round(self.ctrl.Ts / self.m.opt.timestep))
        cfg = controller_config(scenario)
        self.text = config_text(config_record(scenario, {"mpc": cfg}))
        self.drawing = vehicle_drawing()
        self.bounds = controller_bounds(cfg, tuple(self.ctrl.model.output_names))
        #: the last closed-loop run (its controller step times; the recording's input)
        self.last: list[RunResult] = []

    def cases(self) -> dict[str, Callable[[], float]]:
        """The rows, in the order they are flown within a repeat."""
        return {
            "bare mj_step (py loop)": lambda: self.bare(False),
            "bare mj_step (nstep)": lambda: self.bare(True),
            "vehicle alone": self.vehicle_alone,
            "closed loop": self.closed_loop,
            "recording alone": self.recording_alone,
            "closed loop + rrd": self.closed_loop_rrd,
        }

    def bare(self, nstep: bool) -> float:
        m, d, n_steps = self.m, self.d, self.n_steps
        hydrodynamics.unregister(m)  # MuJoCo's own physics only
        try:
            mujoco.mj_resetData(m, d)
            d.qpos[2] = -20.0
            t0 = time.perf_counter()
            if nstep:
                mujoco.mj_step(m, d, nstep=n_steps)
            else:
                for _ in range(n_steps):
                    mujoco.mj_step(m, d)
            return time.perf_counter() - t0
        finally:
            hydrodynamics.register(self.vehicle.hydro)

    def vehicle_alone(self) -> float:
        vehicle, per_sample = self.vehicle, self.per_sample
        vehicle.reset(depth_m=20.0, speed_mps=self.scenario.plant.speed_mps)
        vehicle.set_speed_hold(True)
        t0 = time.perf_counter()
        for _ in range(self.n_steps // per_sample):
            vehicle.step(per_sample)
        return time.perf_counter() - t0

    def recorder(self, tmp: str) -> Recorder:
        rec = Recorder(Path(tmp) / "r.rrd", duration_s=self.duration_s,
                       first_manoeuvre_s=self.scenario.reference.first_manoeuvre_s)
        rec.log_config(self.text)
        rec.log_static(self.drawing, self.bounds)
        return rec

    def closed_loop(self) -> float:
        scenario, plant, ctrl = self.scenario, self.plant, self.ctrl
        t0 = time.perf_counter()
        self.last[:] = [run_closed_loop(scenario, plant, ctrl, seed=0)]
        return time.perf_counter() - t0

    def closed_loop_rrd(self) -> float:
        scenario, plant, ctrl = self.scenario, self.plant, self.ctrl
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            rec = self.recorder(tmp)
            fly(scenario, plant, ctrl, seed=0, recorder=rec)  # streamed as the run goes
            rec.close()
            return time.perf_counter() - t0

    def recording_alone(self) -> float:
        """The recording of a finished run, sent in the batches fly() uses."""
        result = self.last[0]
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            rec = self.recorder(tmp)
            send_every = 250
            for k0 in range(0, result.n_samples, send_every):
                rec.log_samples(result, k0, min(k0 + send_every, result.n_samples))
                rec.flush(every_s=0.2)
            rec.log_track(result)
            rec.close()
            return time.perf_counter() - t0

    def setup(self) -> float:
        t0 = time.perf_counter()
        build_controller(self.scenario)
        return time.perf_counter() - t0


def _load_average() -> tuple[float, float, float]:
    return os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3


def _measure(bench: _Cases, repeats: int) -> tuple[dict[str, float], float, tuple[float, ...], tuple[float, ...]]:
    """(best wall time of each row, s; best controller set-up, s; load average before, after),
    the rows interleaved repeat by repeat."""
    cases = bench.cases()
    times: dict[str, list[float]] = {k: [] for k in cases}
    ctrl_times: list[float] = []
    setups: list[float] = []
    load0 = _load_average()
    for _ in range(repeats):
        for name, fn in cases.items():
            times[name].append(fn())
            if name == "closed loop":
                ctrl_times.append(float(np.sum(bench.last[0].signals["step_wall_s"])))
        setups.append(bench.setup())
    load1 = _load_average()
    rows = {k: min(v) for k, v in times.items()}
    rows["  of which controller"] = min(ctrl_times)
    return rows, min(setups), load0, load1


def _print_rows(bench: _Cases, repeats: int, rows: dict[str, float], setup_s: float, load0: tuple[float, ...],
                load1: tuple[float, ...]) -> None:
    duration, base = bench.duration_s, rows["bare mj_step (py loop)"]
    print(f"{duration:.0f} s simulated, physics dt {bench.m.opt.timestep * 1e3:.3g} ms ({bench.n_steps} steps), "
          f"control Ts {bench.ctrl.Ts * 1e3:.0f} ms; best of {repeats}, rows interleaved")
    print(f"{'':24s} {'wall s':>8s} {'sim s / wall s':>15s} {'x bare (py loop)':>17s}")
    order = ["bare mj_step (py loop)", "bare mj_step (nstep)", "vehicle alone", "closed loop", "  of which controller",
             "recording alone", "closed loop + rrd"]
    for name in order:
        wall = rows[name]
        print(f"{name:24s} {wall:8.3f} {duration / wall:15.1f} {wall / base:17.2f}")
    print(f"controller set-up (once per run in a study): {setup_s * 1e3:.1f} ms")
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "all"
    print(f"pinned to cpu {cpus}; load average before {load0[0]:.2f}, after {load1[0]:.2f} "
          f"(1 min; {os.cpu_count()} cores)")
    print(f"closed loop + rrd (streamed): {duration / rows['closed loop + rrd']:.0f}x real time (target >= 1000x)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=180.0, help="simulated seconds per run (the main job's 180)")
    ap.add_argument("--repeats", type=int, default=3, help="repeats; the best is reported")
    ap.add_argument("--dt", type=float, default=None, help="physics step, s (default: the scene's)")
    ap.add_argument("--convergence", action="store_true", help="also fly dt/2 and dt/4 and print the differences")
    ap.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    ap.add_argument("--cpu", type=int, default=None, help="core to pin to (default: the first allowed)")
    args = ap.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        cpu = args.cpu if args.cpu is not None else min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})  # threads started from now on (Rerun's writer) share it

    bench = _Cases(args.duration, args.dt)
    rows, setup_s, load0, load1 = _measure(bench, args.repeats)
    _print_rows(bench, args.repeats, rows, setup_s, load0, load1)
    dt = float(bench.m.opt.timestep)
    conv = _convergence(bench.scenario, dt) if args.convergence else None
    if conv:
        for k, v in conv.items():
            print(f"convergence, main job, {k}: {v:.3g}")
    if args.out:
        base = rows["bare mj_step (py loop)"]
        args.out.write_text(json.dumps({
            "duration_s": args.duration, "physics_dt_s": dt,
            "wall_s": rows, "ratio_to_bare_py_loop": {k: v / base for k, v in rows.items()},
            "realtime_factor": {k: args.duration / v for k, v in rows.items()},
            "controller_setup_s": setup_s, "load_average_1min": [load0[0], load1[0]],
            "convergence": conv, "statistic": f"best of {args.repeats}, interleaved",
        }, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
