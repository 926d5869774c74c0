"""Sweep benchmarks: throughput per core, Dask overhead per run, planning time, a Monte Carlo end to end.

Usage::

    python benchmarks/bench_sweep.py throughput [--plant paper|linearized|mujoco] [--runs 200] [--workers N]
    python benchmarks/bench_sweep.py dask [--runs 400] [--batch 1,16] [--workers 2]
    python benchmarks/bench_sweep.py plan [--runs 100000]
    python benchmarks/bench_sweep.py monte-carlo [--runs 10000] [--workers 2]
    python benchmarks/bench_sweep.py all            # every one above at small counts

* ``throughput``: N runs of 60 s simulated time (the default vehicle's base scenario, MPC and
  PID, a Monte Carlo over the depth-sensor bias) through :func:`auvsim.study.run_sweep` on
  a local process pool exactly as ``experiments/mismatch_sweep.py`` would (store, fsync,
  progress); prints runs per second per core and where the worker time goes.
* ``dask``: short runs (PID on the paper plant, 2 s simulated) through the Dask executor
  alone (what the store and provenance cost is the same for every executor) on a local
  cluster of worker processes, per batch size; overhead per run, two ways: (wall x workers - summed
  wall time inside the runs) / runs - everything Dask and the driver add, idle workers and
  CPU taken by other processes on a shared machine included - and (CPU time of the driver,
  scheduler and workers - CPU time inside the runs) / runs, which a busy machine does not
  inflate. The issue's target: <= 2 ms per run with batching.
* ``plan``: loading and expanding a grid of N runs with this code and, side by side in the
  same process, with the first version of the planner (``git show 6b05404:auvsim/study.py``,
  0.6 ms per run in the issue's measurement); the ratio is the figure to quote.
* ``monte-carlo``: a MuJoCo Monte Carlo of N runs (8 drawn parameters, MPC and PID, 60 s
  each) end to end - plan, fly, store, every table - on ``--workers`` cores; wall time.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import distributed

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from auvsim.paths import STUDY_CONFIG_DIR  # noqa: E402
from auvsim.config.scenario import PLANT_KINDS  # noqa: E402
from auvsim.study import load_records, load_study, run_sweep, write_outputs  # noqa: E402
from auvsim.study.execute import DaskExecutor, RunContext  # noqa: E402
from auvsim.study.version import current_version  # noqa: E402

BASE = STUDY_CONFIG_DIR / "scenario_default_vehicle.toml"
MC_STUDY = STUDY_CONFIG_DIR / "monte_carlo.toml"


def _bias_study(folder: Path, plant: str, runs: int, duration: float, controllers: list[str]) -> Path:
    samples = max(1, runs // len(controllers))
    text = f"""
name = "bench"
base_scenario = {json.dumps(str(BASE))}
plants = [{json.dumps(plant)}]
controllers = {json.dumps(controllers)}
[overrides]
"run.duration_s" = {duration}
[monte_carlo]
samples = {samples}
seed = 1
[monte_carlo.parameters."sensors.depth.bias"]
distribution = "uniform"
low = -0.1
high = 0.1
[output]
record_runs = 0
"""
    p = folder / f"bench_{plant}.toml"
    p.write_text(text)
    return p


def throughput(plant: str, runs: int, workers: int, batch: int, duration: float = 60.0) -> dict:
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        study = load_study(_bias_study(Path(tmp), plant, runs, duration, ["mpc", "pid"]))
        t0 = time.perf_counter()
        report = run_sweep(study, Path(tmp) / "out", workers=workers, batch=batch, outputs=False, progress=False)
        wall = time.perf_counter() - t0
        recs = load_records(Path(tmp) / "out")
    n = len(recs)
    inside = sum(r.wall_time_s for r in recs)
    loop = sum((r.metrics or {}).get("wall_time_s") or 0.0 for r in recs)
    per_ctrl = {c: 1e3 * sum(r.wall_time_s for r in recs if r.controller == c) / max(1, sum(r.controller == c
                                                                                          for r in recs))
                for c in ("mpc", "pid")}
    out = {"plant": plant, "runs": n, "workers": workers, "wall_s": wall, "runs_per_s_per_core": n / wall / workers,
           "worker_s": inside, "loop_s": loop, "ms_per_run": per_ctrl, "failed": report.n_failed}
    print(f"throughput {plant}: {n} runs of {duration:g} s on {workers} workers in {wall:.1f} s -> "
          f"{n / wall / workers:.2f} runs/s/core ({n / wall:.2f} runs/s); in the workers {inside:.1f} s "
          f"(closed loop {loop:.1f} s); mean per run: " + ", ".join(f"{c} {v:.0f} ms" for c, v in per_ctrl.items())
          + f"; parallel efficiency {inside / (wall * workers):.0%}")
    return out


def dask_overhead(runs: int, batches: list[int], workers: int) -> list[dict]:
    """Dask's cost per run: the executor alone (no store, no provenance) on a local cluster."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_dask_") as tmp, \
            distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                     dashboard_address=None, silence_logs=40) as cluster, \
            distributed.Client(cluster) as client:
        study = load_study(_bias_study(Path(tmp), "paper", runs, 2.0, ["pid"]))
        specs = study.expand()
        ctx = RunContext(base=study.base, trace_dt_s=1.0, version=current_version(study.controller_files))
        list(DaskExecutor(client, batch=8).run(specs[: 4 * workers], ctx))  # workers warm, as in a long sweep
        for b in batches:
            cpu_w0 = sum(client.run(time.process_time).values())
            cpu_d0 = time.process_time()  # the driver, with the LocalCluster's scheduler in it
            t0 = time.perf_counter()
            recs = list(DaskExecutor(client, batch=b).run(specs, ctx))
            wall = time.perf_counter() - t0
            cpu = time.process_time() - cpu_d0 + sum(client.run(time.process_time).values()) - cpu_w0
            inside = sum(r.wall_time_s for r in recs)
            inside_cpu = sum(r.cpu_time_s for r in recs)
            over = (wall * workers - inside) / len(recs)
            over_cpu = (cpu - inside_cpu) / len(recs)
            rows.append({"batch": b, "runs": len(recs), "wall_s": wall, "inside_s": inside, "overhead_ms": 1e3 * over,
                         "overhead_cpu_ms": 1e3 * over_cpu})
            print(f"dask batch {b:3d}: {len(recs)} runs in {wall:.2f} s on {workers} workers, "
                  f"{1e3 * inside / len(recs):.1f} ms inside a run -> overhead per run {1e3 * over:.2f} ms of wall "
                  f"x workers (idle and contention included), {1e3 * over_cpu:.2f} ms of CPU (driver, scheduler "
                  f"and workers outside the runs)")
    return rows


def planning(runs: int) -> dict:
    side = int(round((runs / 2) ** 0.5))
    text_grid = (f'"sensors.depth.bias" = [{", ".join(f"{0.0001 * i:.4f}" for i in range(side))}]\n'
                 f'"plant.drag_scale" = [{", ".join(f"{1 + 0.001 * i:.3f}" for i in range(side))}]\n')
    with tempfile.TemporaryDirectory(prefix="bench_plan_") as tmp:
        p = Path(tmp) / "plan.toml"
        p.write_text(f'name = "plan"\nbase_scenario = {json.dumps(str(BASE))}\nplants = ["mujoco"]\n'
                     f'controllers = ["mpc", "pid"]\n[grid]\n{text_grid}[output]\nrecord_runs = 0\n')
        t0 = time.perf_counter()
        study = load_study(p)
        t1 = time.perf_counter()
        specs = study.expand(max_runs=None)
        t2 = time.perf_counter()
        n = len(specs)
        new = {"runs": n, "load_s": t1 - t0, "expand_s": t2 - t1, "us_per_run": 1e6 * (t2 - t0) / n}
        print(f"planning {n:,} runs: load (whole-plan validation) {t1 - t0:.2f} s + expand {t2 - t1:.2f} s -> "
              f"{new['us_per_run']:.1f} us per run")
        old_dir = REPO / ".bench_old_plan"
        try:
            old_src = subprocess.run(["git", "-C", str(REPO), "show", "6b05404:auvsim/study.py"], capture_output=True,
                                     text=True, check=True).stdout
        except (OSError, subprocess.CalledProcessError):
            print("  (first planner not available: no git history)")
            return new
        old_dir.mkdir(exist_ok=True)
        try:
            (old_dir / "old_study.py").write_text(old_src)
            spec = importlib.util.spec_from_file_location("old_study", old_dir / "old_study.py")
            old = importlib.util.module_from_spec(spec)
            sys.modules["old_study"] = old
            spec.loader.exec_module(old)
            m = min(n, 20000)  # the old planner is slow: time a part of the same grid
            k = int(round((m / 2) ** 0.5))
            sub = (f'"sensors.depth.bias" = [{", ".join(f"{0.0001 * i:.4f}" for i in range(k))}]\n'
                   f'"plant.drag_scale" = [{", ".join(f"{1 + 0.001 * i:.3f}" for i in range(k))}]\n')
            p.write_text(f'name = "plan"\nbase_scenario = {json.dumps(str(BASE))}\nplants = ["mujoco"]\n'
                         f'controllers = ["mpc", "pid"]\n[grid]\n{sub}[output]\nrecord_runs = 0\n')
            t0 = time.perf_counter()
            o = old.load_study(p)
            old_specs = o.expand()
            t_old = time.perf_counter() - t0
            t0 = time.perf_counter()
            s2 = load_study(p).expand(max_runs=None)
            t_new = time.perf_counter() - t0
            new.update({"old_us_per_run": 1e6 * t_old / len(old_specs), "new_us_per_run_same_grid":
                        1e6 * t_new / len(s2), "speedup": (t_old / len(old_specs)) / (t_new / len(s2))})
            print(f"  side by side on {len(s2):,} runs: first planner {new['old_us_per_run']:.0f} us per run, this "
                  f"one {new['new_us_per_run_same_grid']:.1f} us per run -> {new['speedup']:.0f}x faster")
        finally:
            for f in old_dir.glob("*"):
                f.unlink()
            old_dir.rmdir()
    return new


def monte_carlo(runs: int, workers: int) -> dict:
    text = MC_STUDY.read_text()
    samples = max(1, runs // 2)
    text = text.replace('samples = 32                # base draws N (a power of 2)', f"samples = {samples}")
    text = text.replace('method = "saltelli"', 'method = "lhs"')
    text = text.replace('base_scenario = "scenario_default_vehicle.toml"', f"base_scenario = {json.dumps(str(BASE))}")
    with tempfile.TemporaryDirectory(prefix="bench_mc_") as tmp:
        p = Path(tmp) / "mc.toml"
        p.write_text(text)
        t0 = time.perf_counter()
        study = load_study(p)
        specs = study.expand(max_runs=None)
        t_plan = time.perf_counter() - t0
        rep = run_sweep(study, Path(tmp) / "out", workers=workers, outputs=False, progress=True, specs=specs)
        t_fly = time.perf_counter() - t0 - t_plan
        write_outputs(study, Path(tmp) / "out", specs, recording=False)
        wall = time.perf_counter() - t0
    out = {"runs": len(specs), "workers": workers, "plan_s": t_plan, "fly_s": t_fly, "tables_s": wall - t_plan - t_fly,
           "wall_s": wall, "failed": rep.n_failed, "diverged": rep.n_diverged}
    print(f"monte carlo: {len(specs):,} MuJoCo runs (LHS, MPC and PID, 60 s each) on {workers} cores end to end in "
          f"{wall / 60:.1f} min (plan {t_plan:.1f} s, fly {t_fly / 60:.1f} min, tables {wall - t_plan - t_fly:.1f} s); "
          f"{rep.n_failed} failed, {rep.n_diverged} diverged; 10,000 runs at this rate: "
          f"{10000 * wall / len(specs) / 60:.0f} min")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=("throughput", "dask", "plan", "monte-carlo", "all"))
    ap.add_argument("--plant", default=None, choices=PLANT_KINDS)
    ap.add_argument("--runs", type=int, default=None)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--batch", default=None, help="runs per task; for dask a comma-separated list")
    a = ap.parse_args(argv)
    workers = a.workers or min(2, os.cpu_count() or 1)
    if a.what in ("throughput", "all"):
        for plant in ([a.plant] if a.plant else ["paper", "mujoco"]):
            throughput(plant, a.runs or 100, workers, int(a.batch or 4))
    if a.what in ("dask", "all"):
        dask_overhead(a.runs or 400, [int(b) for b in (a.batch or "1,16").split(",")], workers)
    if a.what in ("plan", "all"):
        planning(a.runs or 100_000)
    if a.what in ("monte-carlo",):
        monte_carlo(a.runs or 10_000, workers)
    if a.what == "all":
        monte_carlo(a.runs or 200, workers)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
