"""Controller step latency of mpc.MPC per QP backend, interleaved in one run.

The constrained variant of experiments/configs/controller.toml (p = 50 by default) flies a
depth step on eq. 13 (the exact ZOH model) with the default backend (daqp); its measurement
sequence is then replayed, sample by sample, to one controller per backend ("daqp",
"osqp", "dense") and to the analytic gain (``AnalyticMPC``), in a rotating order at every
sample, so that all four are timed side by side under the same machine load:

    step      wall time of ``step()`` (perf_counter around the call): input checks,
              estimator, QP vectors, certificate or solve and KKT check, time update,
              record (its plan y_pred / u_pred is computed when first read, not here)
    cpu       the same call timed with ``time.process_time`` (CPU time of this process:
              less inflated than wall time when other processes compete for the cores)
    / analytic  the median step time over the analytic gain's, the floor of any step that
              checks its inputs, runs the estimator and assembles the plan: on a loaded
              machine the absolute numbers inflate, the ratio much less
    solver    the solvers' own reported time (ControlStep.solve_time_s)
    outside   the share of the step spent outside the solver, 1 - sum(solver) / sum(step):
              everything but the solver's own time (DAQP's daqp_solve, OSQP's solve): its
              update, the KKT check and, for the Python calls (osqp, dense, a --baseline
              before the compiled DAQP), the solver package's wrapper count as outside
    called    the share of steps on which a solver ran: on the others the unconstrained
              minimiser satisfied every row and is the exact answer, or the last answer's
              active set was this QP's too (mpc.controller, steps 4a and 4a'; not for
              "dense"); the step time over the solver-called steps alone is printed below
              the table

The controllers run their default step (``step_core``: the compiled mpc/_stepcore.c where
it is built, which with daqp also solves in C, else mpc.controller's Python, the reference);
a ``--baseline`` checkout's rows run whatever that checkout's step is.

For timings on a loaded shared machine, run it at real-time priority on one core (Linux,
root): ``chrt -f 10 taskset -c 1 python benchmarks/bench_mpc.py``; the load average is
printed and recorded with the results.

Scenario ``step30``: a 30 m step, long enough that the pitch bound (soft, 0.35 rad) and the
plane-rate bound are active on a good part of the manoeuvre (``active`` = the fraction of
steps with a constraint row at its bound or a relaxed soft bound); ``step10`` the paper's
10 m step.

Before/after: ``--baseline DIR`` imports the ``mpc`` package of another checkout (e.g. a
``git worktree add --detach /tmp/mpc_base <commit>``) as ``mpc_baseline`` and flies its four
controllers in the same rotation (rows ``daqp@baseline`` ...; their ``/analytic`` is over the
baseline's own analytic gain), so that old and new are timed side by side in one process.

Usage::

    python benchmarks/bench_mpc.py [--repeats 10] [--p 50] [--scenario step30] [--out r.json]
                                   [--baseline DIR]

Target (issue 9): daqp at p = 50 on the constraint-active case, step median <= 20 us and
p99 <= 100 us. Timings depend on the machine and its load: compare rows of one run.
"""

from __future__ import annotations

import argparse
import gc
import importlib.util
import json
import os
import platform
import sys
import time
from collections import Counter
from pathlib import Path

import daqp
import numpy as np
import osqp

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

from auvsim.paths import CONTROLLER_TOML  # noqa: E402
import mpc  # noqa: E402
from mpc import MPC, paper_model  # noqa: E402
from mpc.simulate import depth_step_reference, simulate_linear  # noqa: E402

DEPTHS = {"step10": 10.0, "step30": 30.0}
BASELINE = "@baseline"


def load_baseline(root: Path):
    """The ``mpc`` package of the checkout ``root``, imported as ``mpc_baseline``."""
    init = root / "mpc" / "__init__.py"
    if not init.is_file():
        raise SystemExit(f"--baseline {root}: no mpc/__init__.py there")
    spec = importlib.util.spec_from_file_location("mpc_baseline", init, submodule_search_locations=[str(init.parent)])
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["mpc_baseline"] = module
    spec.loader.exec_module(module)
    return module


def _controllers(lib, p: int) -> dict:
    """The four controllers of one mpc package (``lib``) at horizon p."""
    cfgs = lib.load_controller_configs(str(CONTROLLER_TOML))

    def at(c):  # a blocking vector keeps its moves and gives the last block what p adds or takes
        b = c.blocks
        return c.replace(p=p, m=(*b[:-1], p - sum(b[:-1])) if isinstance(c.m, tuple) else c.m)
    cfg, ucfg = at(cfgs["constrained"]), at(cfgs["unconstrained"])
    model = lib.paper_model()
    return {"daqp": lib.MPC(model, cfg, backend="daqp"), "osqp": lib.MPC(model, cfg, backend="osqp"),
            "dense": lib.MPC(model, cfg, backend="dense"), "analytic": lib.AnalyticMPC(model, ucfg)}


def run(scenario: str, p: int, repeats: int, duration_s: float = 40.0, baseline=None) -> dict:
    ctrls = _controllers(mpc, p)
    cfg = ctrls["daqp"].config
    ref = depth_step_reference(2, 0.0, 0.0, DEPTHS[scenario])
    # The measurement sequence to replay: the daqp closed loop (noise-free exact model).
    loop = simulate_linear(MPC(paper_model(), cfg), duration_s, ref)
    if baseline is not None:
        ctrls.update({k + BASELINE: c for k, c in _controllers(baseline, p).items()})
    KINDS = tuple(ctrls)
    step_s = {k: [] for k in KINDS}
    cpu_s = {k: [] for k in KINDS}
    solve_s = {k: [] for k in KINDS}
    called = {k: [] for k in KINDS}                      # did a solver run on this step?
    statuses = {k: Counter() for k in KINDS}
    active = []
    u_dev = {k: 0.0 for k in KINDS}
    perf = time.perf_counter
    cpu = time.process_time
    for rep in range(repeats + 1):                       # the first pass warms up, untimed
        for c in ctrls.values():
            c.reset(u_prev=np.zeros(1), x0=loop.x[0])
        gc.collect()
        gc.disable()
        try:
            for k in range(loop.y.shape[0]):
                y, r = loop.y[k], loop.r[k]
                order = KINDS[k % len(KINDS):] + KINDS[:k % len(KINDS)]   # rotate who goes first
                for name in order:
                    c0 = cpu()
                    t0 = perf()
                    st = ctrls[name].step(y, r)
                    dt = perf() - t0
                    dc = cpu() - c0
                    if rep:
                        step_s[name].append(dt)
                        cpu_s[name].append(dc)
                        solve_s[name].append(st.solve_time_s)
                        called[name].append(st.iterations > 0 or st.solver_status != 0)
                        statuses[name][st.status.name] += 1
                        u_dev[name] = max(u_dev[name], abs(st.u[0] - loop.u[k, 0]))
                        if name == "daqp":
                            active.append(st.n_active > 0 or st.epsilon > 0)
        finally:
            gc.enable()
    rows = []
    for name in KINDS:
        tag = BASELINE if name.endswith(BASELINE) else ""
        floor = float(np.median(step_s["analytic" + tag])) * 1e6     # the same package's analytic gain
        floor_cpu = float(np.median(cpu_s["analytic" + tag])) * 1e6
        t = np.array(step_s[name]) * 1e6
        s = np.array(solve_s[name]) * 1e6
        tc = np.array(cpu_s[name]) * 1e6
        ran = np.array(called[name], bool)
        rows.append({
            "backend": name, "n_steps": int(t.size),
            "step_us_median": float(np.median(t)), "step_us_p90": float(np.percentile(t, 90)),
            "step_us_p99": float(np.percentile(t, 99)), "step_us_max": float(t.max()),
            "cpu_us_median": float(np.median(tc)), "cpu_us_p99": float(np.percentile(tc, 99)),
            "median_over_analytic": float(np.median(t)) / floor,
            "cpu_median_over_analytic": float(np.median(tc)) / floor_cpu,
            "solver_us_median": float(np.median(s)), "solver_us_p99": float(np.percentile(s, 99)),
            "outside_share": float(1.0 - s.sum() / t.sum()),
            "solver_called_fraction": float(ran.mean()),
            "step_us_median_solver_called": float(np.median(t[ran])) if ran.any() else None,
            "step_us_p99_solver_called": float(np.percentile(t[ran], 99)) if ran.any() else None,
            "outside_share_solver_called": float(1.0 - s[ran].sum() / t[ran].sum()) if ran.any() else None,
            "max_u_difference_from_daqp_loop_rad": u_dev[name],
            "status_counts": dict(statuses[name]),
        })
    q = ctrls["daqp"].qp
    return {"scenario": scenario, "p": p, "m": list(cfg.blocks), "n_variables": q.nz,
            "n_constraint_rows": q.nc, "active_fraction": float(np.mean(active)), "rows": rows}


def print_table(res: dict) -> None:
    print(f"scenario {res['scenario']}, p = {res['p']}, blocks {res['m']}, {res['n_variables']} "
          f"QP variables, {res['n_constraint_rows']} constraint rows, constraints active on "
          f"{100 * res['active_fraction']:.0f} % of steps")
    hdr = (f"{'backend':<19}{'steps':>7}{'step med':>10}{'p90':>9}{'p99':>9}{'max':>9}"
           f"{'cpu med':>9}{'cpu p99':>9}{'/analytic':>10}{'cpu /an.':>9}"
           f"{'solver med':>12}{'solver p99':>12}{'outside':>9}  {'max |u - u_daqp|':>17}  status")
    print(hdr)
    print("-" * len(hdr))
    for r in res["rows"]:
        st = ",".join(f"{k}:{v}" for k, v in sorted(r["status_counts"].items()))
        print(f"{r['backend']:<19}{r['n_steps']:>7}{r['step_us_median']:>10.1f}{r['step_us_p90']:>9.1f}"
              f"{r['step_us_p99']:>9.1f}{r['step_us_max']:>9.1f}{r['cpu_us_median']:>9.1f}{r['cpu_us_p99']:>9.1f}"
              f"{r['median_over_analytic']:>10.2f}{r['cpu_median_over_analytic']:>9.2f}{r['solver_us_median']:>12.1f}"
              f"{r['solver_us_p99']:>12.1f}{100 * r['outside_share']:>8.0f}%  "
              f"{r['max_u_difference_from_daqp_loop_rad']:>17.1e}  {st}")
    for r in res["rows"]:
        if r["step_us_median_solver_called"] is not None and r["solver_called_fraction"] < 1.0:
            print(f"{r['backend']}: a solver ran on {100 * r['solver_called_fraction']:.0f} % of steps "
                  f"(the others: the "
                  f"certificates, mpc.controller steps 4a and 4a'); on those steps median "
                  f"{r['step_us_median_solver_called']:.1f} us, p99 {r['step_us_p99_solver_called']:.1f} us, outside "
                  f"the solver {100 * r['outside_share_solver_called']:.0f} %")
    print("times in microseconds (MPC.step wall time; cpu = process_time of the same call; solver = the "
          "solvers' own reported time); /analytic = median over the analytic gain's median (the floor); "
          "outside = share of the step not spent in the solver")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=10, help="timed replays of the closed loop")
    ap.add_argument("--p", type=int, default=50, help="prediction horizon")
    ap.add_argument("--scenario", default="step30", choices=sorted(DEPTHS))
    ap.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="another checkout whose mpc package flies beside this one (before/after)")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    if args.p < 2:
        ap.error("--p must be >= 2 (control horizon 2)")
    res = run(args.scenario, args.p, args.repeats,
              baseline=None if args.baseline is None else load_baseline(args.baseline))
    print_table(res)
    d = res["rows"][0]
    verdict = d["step_us_median"] <= 20.0 and d["step_us_p99"] <= 100.0
    print(f"daqp at p = {args.p}: median {d['step_us_median']:.1f} us (target <= 20), p99 "
          f"{d['step_us_p99']:.1f} us (target <= 100): {'meets' if verdict else 'MISSES'} the targets "
          f"on this machine (load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs)")
    if args.out is not None:
        meta = {"python": sys.version.split()[0], "numpy": np.__version__,
                "osqp": getattr(osqp, "__version__", "?"), "daqp": getattr(daqp, "__version__", "?"),
                "machine": platform.machine(), "processor": platform.processor(),
                "cpus": os.cpu_count(), "load_average": list(os.getloadavg()),
                "time_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"meta": meta, "result": res}, indent=2))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
