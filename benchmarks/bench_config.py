"""Configuration construction speed: how long building each validated config takes.

Usage::

    python benchmarks/bench_config.py [--repeats 5] [--number 2000] [--against CHECKOUT] [--out FILE.json]

Rows (best of ``--repeats`` timings of ``--number`` constructions, microseconds each):
  MPCConfig(code)       ``MPCConfig(Ts=0.2, p=50, ...)`` with bounds, as the experiments build it
  MPCConfig.from_mapping  the same from a TOML table (controller.toml's [mpc]+[constraints])
  PIDConfig             ``PIDConfig.from_mapping`` of a gains table
  VehicleVariant        a variant with five changed values
  scenario load         ``scenario_from_mapping`` of experiments/configs/depth_change.toml
  Scenario.with_values  three dotted overrides (what a study does per run)
  import mpc.config     a fresh interpreter importing the module (ms, one timing per repeat)

``--against CHECKOUT`` times the same rows on another checkout of the project (its modules
first on ``sys.path``), alternating the two checkouts in fresh interpreters repeat by repeat,
so both columns see the same machine load; the best of the repeats is kept and the ratio
column is this checkout over the other.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import timeit
import tomllib
from pathlib import Path

from auvsim.config.scenario import Scenario, scenario_from_mapping
from auvsim.plant.vehicle import VehicleVariant
from mpc.config import MPCConfig
from mpc.pid import PIDConfig

ROOT = Path(__file__).resolve().parents[1]


def _rows(repeats: int, number: int) -> dict[str, float]:
    controller = tomllib.loads((ROOT / "experiments" / "configs" / "controller.toml").read_text())
    table = {**controller["mpc"], **controller.get("constraints", {})}
    scenario = tomllib.loads((ROOT / "experiments" / "configs" / "depth_change.toml").read_text())
    pid = {"Ts": 0.2, "kp_depth": 0.1, "ki_depth": 0.004, "kd_pitch": 0.1, "delta_limit_rad": 0.4}
    base = Scenario()
    cases = {
        "MPCConfig(code)": lambda: MPCConfig(Ts=0.2, p=50, m=3, y_weights=(1.0, 0.5), du_weights=0.1,
                                             u_min=-0.4, u_max=0.4, rate_min=-0.5, rate_max=0.5,
                                             y_min=(-1e3, -0.35), y_max=(1e3, 0.35)),
        "MPCConfig.from_mapping": lambda: MPCConfig.from_mapping(table, source="controller.toml"),
        "PIDConfig": lambda: PIDConfig.from_mapping(pid, source="s.toml"),
        "VehicleVariant": lambda: VehicleVariant(net_buoyancy_N=2.0, drag_scale=1.1, lift_scale=0.9,
                                                 timestep_s=0.005, integrator="Euler"),
        "scenario load": lambda: scenario_from_mapping(scenario, source="depth_change.toml"),
        "Scenario.with_values": lambda: base.with_values({"plant.speed_mps": 4.0, "sensors.depth.bias": 0.1,
                                                          "run.duration_s": 60.0}),
    }
    out: dict[str, float] = {}
    for name, fn in cases.items():
        fn()  # warm caches (type hints, compiled regexes)
        out[name] = min(timeit.repeat(fn, number=number, repeat=repeats)) / number * 1e6
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import mpc.config"], check=True, env=os.environ.copy())
        times.append(time.perf_counter() - t0)
    out["import mpc.config (ms)"] = min(times) * 1e3
    return out


def _child(checkout: Path, number: int) -> dict[str, float]:
    """One timing of every row, in a fresh interpreter with ``checkout`` first on sys.path."""
    env = {**os.environ, "PYTHONPATH": str(checkout.resolve())}
    proc = subprocess.run([sys.executable, __file__, "--json", "--repeats", "1", "--number", str(number)],
                          env=env, cwd=checkout, capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--number", type=int, default=2000)
    ap.add_argument("--against", type=Path, default=None, help="another checkout to time side by side")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)  # child mode
    args = ap.parse_args(argv)
    if args.json:
        print(json.dumps(_rows(args.repeats, args.number)))
        return 0
    if args.against is None:
        rows, other = _rows(args.repeats, args.number), None
    else:  # alternate the two checkouts repeat by repeat, so both see the same machine load
        runs: dict[str, list[dict[str, float]]] = {"this": [], "other": []}
        for _ in range(args.repeats):
            runs["this"].append(_child(ROOT, args.number))
            runs["other"].append(_child(args.against, args.number))
        rows, other = ({k: min(r[k] for r in runs[w]) for k in runs[w][0]} for w in ("this", "other"))
    print(f"{'row':28s} {'this (us)':>10s}" + (f" {'other (us)':>11s} {'ratio':>7s}" if other else ""))
    for k, v in rows.items():
        line = f"{k:28s} {v:10.1f}"
        if other:
            line += f" {other[k]:11.1f} {v / other[k]:7.2f}"
        print(line)
    if args.out:
        args.out.write_text(json.dumps({"this": rows, "other": other}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
