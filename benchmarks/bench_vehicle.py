"""Benchmark: simulated seconds per wall second of the Vehicle vs bare ``mujoco.mj_step``.

Same compiled model, same run, same state (trimmed level flight at the vehicle's speed):

* ``bare mj_step``        - ``mujoco.mj_step`` in a Python loop, no project physics (for a
                            ``maneuvering`` vehicle: the rigid body, servo and thruster only,
                            MuJoCo's fluid model off as in the Vehicle);
* ``mj_step + callback``  - the same loop inside ``Vehicle.physics()``: the project terms
                            (manoeuvring wrench or added-mass acceleration term, buoyancy) as
                            MuJoCo's Python passive callback, the path ``mj_forward`` /
                            ``mjd_transitionFD`` use;
* ``Vehicle.step``        - the public API (servo rate limiter, hydro kernel, divergence
                            check per batch), called in batches of --batch steps (a 0.1 s
                            control period); it uses the compiled batch stepper when a C
                            compiler is available (reported), else the Python kernel.

Each case is timed --repeat times, the cases interleaved; the table reports the best
(least-disturbed) wall and process-CPU times.  The target is judged on CPU time: on the
shared development machine the wall time also counts waiting for a core.
Targets: Vehicle.step with the ``maneuvering`` model at most 1.5x the bare step (issue 8);
the ellipsoid model at most 2x (issue 3, its bare step includes MuJoCo's fluid forces).

    .venv/bin/python benchmarks/bench_vehicle.py [--vehicle auv] [--seconds 20] [--out results.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import mujoco

from auvsim.plant.hydrodynamics import active
from auvsim.plant.vehicle import Vehicle, VehicleVariant
from auvsim.plant.vehicles import HydroModelKind, vehicle_names

#: Nominal speed of each shipped vehicle, m/s (REMUS 100: Prestero's 1.5 m/s).
_SPEEDS = {"remus100": 1.5}


def _fresh_data(v: Vehicle) -> mujoco.MjData:
    d = mujoco.MjData(v.model)
    src = v.data
    d.qpos[:] = src.qpos
    d.qvel[:] = src.qvel
    d.ctrl[:] = src.ctrl
    d.act[:] = src.act
    return d


def _timed(fn) -> tuple[float, float]:
    """(wall s, process CPU s) of ``fn()``: on a shared machine the CPU time is what this
    process spent, the wall time includes waiting for the cores."""
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w0, time.process_time() - c0


def _time_loop(m: mujoco.MjModel, d: mujoco.MjData, n: int) -> tuple[float, float]:
    step = mujoco.mj_step

    def loop() -> None:
        for _ in range(n):
            step(m, d)

    return _timed(loop)


def run(seconds: float, speed: float, batch: int, repeat: int, integrator: str | None,
        native: bool = True, vehicle: str = "auv") -> dict:
    """Time the three cases; ``integrator`` None keeps the scene's."""
    v = Vehicle.load(vehicle, VehicleVariant(integrator=integrator), native=native)
    v.reset(depth_m=50.0, speed_mps=speed)
    m = v.model
    n = int(round(seconds / v.dt))
    n_batches = max(1, n // batch)
    n = n_batches * batch
    inf = (float("inf"), float("inf"))
    best = {"bare": inf, "hydro": inf, "vehicle": inf}

    def vehicle_loop() -> None:
        for _ in range(n_batches):
            v.step(batch)

    def keep(key: str, t: tuple[float, float]) -> None:
        best[key] = (min(best[key][0], t[0]), min(best[key][1], t[1]))

    for _ in range(repeat):  # the cases interleaved, so a load change hits all of them
        keep("bare", _time_loop(m, _fresh_data(v), n))
        with active():
            keep("hydro", _time_loop(m, _fresh_data(v), n))
        v.reset(depth_m=50.0, speed_mps=speed)
        keep("vehicle", _timed(vehicle_loop))
    sim_s = n * v.dt
    rows = {}
    for key, (wall, cpu) in best.items():
        rows[key] = {"wall_s": wall, "cpu_s": cpu, "us_per_step": wall / n * 1e6,
                     "cpu_us_per_step": cpu / n * 1e6, "sim_s_per_wall_s": sim_s / wall,
                     "ratio_to_bare": wall / best["bare"][0], "cpu_ratio_to_bare": cpu / best["bare"][1]}
    target = 1.5 if v.hydro_kind is HydroModelKind.MANEUVERING else 2.0
    return {
        "vehicle": vehicle, "model": v.hydro_kind.value, "target_ratio": target,
        "dt_s": v.dt, "steps": n, "batch": batch, "speed_mps": speed, "repeat": repeat,
        "integrator": mujoco.mjtIntegrator(m.opt.integrator).name, "native": v.native,
        "mujoco": mujoco.__version__, "python": sys.version.split()[0],
        "machine": platform.machine(), "processor": platform.processor() or platform.platform(),
        "results": rows,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per case")
    ap.add_argument("--vehicle", action="append", choices=vehicle_names(),
                    help="vehicle(s) to time (repeatable); default: every shipped vehicle")
    ap.add_argument("--speed", type=float, default=None,
                    help="trim speed, m/s (default: the vehicle's nominal, 5 m/s or REMUS's 1.5)")
    ap.add_argument("--batch", type=int, default=20, help="physics steps per Vehicle.step call")
    ap.add_argument("--repeat", type=int, default=3, help="timing repetitions (best kept)")
    ap.add_argument("--integrator", action="append", choices=["Euler", "implicitfast", "implicit"],
                    help="integrator(s) to time (repeatable); default: the scene's")
    ap.add_argument("--python-kernel", action="store_true",
                    help="time Vehicle.step with the Python kernel (no native stepper)")
    ap.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    args = ap.parse_args(argv)
    if args.seconds <= 0 or args.batch < 1 or args.repeat < 1:
        ap.error("--seconds must be > 0, --batch and --repeat >= 1")
    integrators: list[str | None] = args.integrator or [None]
    labels = {"bare": "bare mj_step", "hydro": "mj_step + callback", "vehicle": "Vehicle.step"}
    all_res = []
    for name, integ in [(n, i) for n in (args.vehicle or list(vehicle_names())) for i in integrators]:
        speed = args.speed if args.speed is not None else _SPEEDS.get(name, 5.0)
        res = run(args.seconds, speed, args.batch, args.repeat, integ, not args.python_kernel, name)
        all_res.append(res)
        print(f"vehicle {name} ({res['model']}), {speed} m/s: "
              f"dt = {res['dt_s']} s, {res['steps']} steps, integrator {res['integrator']}, "
              f"MuJoCo {res['mujoco']}, batch {res['batch']}, best of {res['repeat']}, "
              f"native stepper {'on' if res['native'] else 'off (Python kernel)'}")
        print(f"{'case':<18}{'us/step':>10}{'sim s/wall s':>15}{'x bare':>9}{'CPU us/step':>13}{'x bare':>9}")
        for key, row in res["results"].items():
            print(f"{labels[key]:<18}{row['us_per_step']:>10.2f}{row['sim_s_per_wall_s']:>15.1f}"
                  f"{row['ratio_to_bare']:>9.2f}{row['cpu_us_per_step']:>13.2f}{row['cpu_ratio_to_bare']:>9.2f}")
        r = res["results"]["vehicle"]
        tgt = res["target_ratio"]
        print(f"target Vehicle.step <= {tgt}x bare: {'met' if r['cpu_ratio_to_bare'] <= tgt else 'NOT met'} "
              f"(CPU time {r['cpu_ratio_to_bare']:.2f}x, wall {r['ratio_to_bare']:.2f}x)\n")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(all_res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
