"""Plane chatter on the soft pitch bound (issue 9, item 5): candidate formulations flown on the paper run.

Usage::

    python benchmarks/bound_chatter_study.py [--config benchmarks/bound_chatter_study.toml]
        [--only NAME ...] [--seeds 0 1 2] [--depth-noise-std M] [--json FILE]

Each candidate of the TOML file is a controller file (``config``, in experiments/configs/)
with settings changed for both variants (``both``, e.g. the estimator, so the comparison
stays like for like) and for the constrained variant only (``constrained``, the
formulation). Both variants fly experiments/configs/paper_reproduction.toml (eq. 13 plant,
0.05 m depth noise, or ``--depth-noise-std``) for every seed, and once without depth noise. Printed per candidate
(seed 0 row, then the other seeds), over the window of issue 9's criterion
(auvsim.results.metrics.bound_chatter: from the 25 m dive at 200 s, samples with the
constrained |theta| >= 0.98 x 0.35 rad):

  sc c/u     plane-rate sign changes, constrained / unconstrained law (moves < 1e-9 rad ignored)
  sc x       their ratio (the criterion: <= 1.5)
  TV c/u     total variation sum |delta(k+1) - delta(k)| of the plane, rad
  TV x       their ratio (<= 1.5)
  max|th|    largest |theta| of the constrained run after 200 s, rad (bound 0.35, soft)
  n>0.35     samples of the constrained run with |theta| > 0.35 rad (+1e-6)
  IAE        integral of |z - r| of the constrained run over the whole run, m s
  IAE<200    the same before the dive (where no bound is active: a formulation that changes
             it changes the constrained variant away from its bounds)
  nf sc, nf TV x   the same figures without depth noise

and, per candidate, how many seeds fail each half of the criterion.
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from auvsim.config.scenario import load_scenario
from auvsim.paths import CONFIG_DIR
from auvsim.results.metrics import bound_chatter
from auvsim.sim.closed_loop import run_closed_loop
from auvsim.sim.factories import controller_bounds, paper_plant
from mpc import MPC, AnalyticMPC, paper_model
from mpc import MPCConfig, load_controller_configs
from mpc.schema import check_keys

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CONFIG = ROOT / "benchmarks" / "bound_chatter_study.toml"
LIMIT = 1.5  # issue 9: both ratios at most 1.5


@dataclass(frozen=True)
class Candidate:
    """One formulation: a controller file and the settings changed on top of it."""

    name: str
    config: str
    both: dict[str, Any]
    constrained: dict[str, Any]


def load_candidates(path: Path) -> tuple[list[int], list[Candidate]]:
    """Seeds and candidates of a study file; a bad key is an error naming the file and key."""

    doc = tomllib.loads(path.read_text())
    check_keys(doc, ("seeds", "candidate"), str(path), what="key")
    seeds = doc.get("seeds", [0])
    if not isinstance(seeds, list) or not seeds or not all(isinstance(s, int) for s in seeds):
        raise SystemExit(f"{path}: seeds: expected a non-empty list of integers, got {seeds!r}")
    out = []
    for i, c in enumerate(doc.get("candidate", [])):
        check_keys(c, ("name", "config", "both", "constrained"), f"{path} candidate[{i}]", what="key")
        if "name" not in c:
            raise SystemExit(f"{path}: candidate[{i}].name: expected a name, got none")
        out.append(Candidate(c["name"], c.get("config", "controller.toml"), dict(c.get("both", {})),
                             dict(c.get("constrained", {}))))
    return seeds, out


def _configs(cand: Candidate):

    base = load_controller_configs(str(CONFIG_DIR / cand.config))
    src = f"{cand.config} + candidate {cand.name!r}"
    unc = MPCConfig.from_mapping({**base["unconstrained"].to_mapping(), **cand.both}, source=src)
    con = MPCConfig.from_mapping({**base["constrained"].to_mapping(), **cand.both, **cand.constrained}, source=src)
    return unc, con


def fly_pair(cand: Candidate, seed: int, noise: bool, cache: dict, noise_std: float | None = None) -> dict[str, Any]:
    """Both variants of ``cand`` on the paper run: the chatter figures and the run's metrics."""

    scenario = load_scenario(CONFIG_DIR / "paper_reproduction.toml")
    if not noise or noise_std is not None:
        scenario = scenario.with_values({"sensors.depth.noise_std": noise_std if noise else 0.0})
    unc_cfg, con_cfg = _configs(cand)
    model = paper_model(outputs=("z", "theta"))
    key = (unc_cfg, seed, noise, noise_std)
    if key not in cache:
        cache[key] = run_closed_loop(scenario, paper_plant(), AnalyticMPC(model, unc_cfg), seed)
    unc = cache[key]
    con = run_closed_loop(scenario, paper_plant(), MPC(model, con_cfg), seed)
    theta_bound = controller_bounds(con_cfg, tuple(model.output_names)).theta_rad  # the constrained file's
    t_dive = scenario.reference.steps[-1][0]
    ch = bound_chatter(con, unc, theta_bound, t_from=t_dive)
    s = con.signals
    t, th, z, r = s["t"], s["pitch_rad"], s["depth_m"], s["reference_depth_m"]
    Ts = float(t[1] - t[0])
    e = np.abs(z - r)
    dive = t >= t_dive
    return {
        "sc": (ch["constrained"]["rate_sign_changes"], ch["unconstrained"]["rate_sign_changes"]) if ch["n_samples"]
        else (0, 0),
        "sc_x": ch.get("sign_change_ratio", float("nan")),
        "tv": (ch["constrained"]["total_variation_rad"], ch["unconstrained"]["total_variation_rad"])
        if ch["n_samples"] else (0.0, 0.0),
        "tv_x": ch.get("total_variation_ratio", float("nan")),
        "n_win": ch["n_samples"], "window_s": ch["window_s"],
        "max_theta": float(np.max(np.abs(th[dive]))),
        "n_over": int(np.sum(np.abs(th) > theta_bound + 1e-6)),
        "iae": float(np.sum(e) * Ts), "iae_pre": float(np.sum(e[~dive]) * Ts),
        "error": con.error or unc.error,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="study TOML (candidates, seeds)")
    ap.add_argument("--only", nargs="*", default=None, help="candidate names to fly (default all)")
    ap.add_argument("--seeds", nargs="*", type=int, default=None, help="seeds (default the file's)")
    ap.add_argument("--depth-noise-std", type=float, default=None,
                    help="depth sensor noise std, m (default the scenario's 0.05)")
    ap.add_argument("--json", type=Path, default=None, help="write every figure here")
    args = ap.parse_args(argv)
    seeds, cands = load_candidates(args.config)
    if args.seeds:
        seeds = args.seeds
    if args.only:
        cands = [c for c in cands if c.name in args.only]
    cache: dict = {}
    rows = []
    hdr = (f"{'candidate':58s} {'seed':>4s} {'sc c/u':>7s} {'sc x':>5s} {'TV c/u rad':>13s} {'TV x':>5s} "
           f"{'max|th|':>7s} {'n>0.35':>6s} {'IAE':>6s} {'IAE<200':>7s} {'nf sc':>6s} {'nf TVx':>6s}")
    print(hdr)
    for cand in cands:
        nf = fly_pair(cand, seeds[0], False, cache)
        fails = {"sc": 0, "tv": 0, "both": 0}
        per_seed = []
        for k, seed in enumerate(seeds):
            f = fly_pair(cand, seed, True, cache, args.depth_noise_std)
            per_seed.append(f)
            bad_sc, bad_tv = f["sc_x"] > LIMIT, f["tv_x"] > LIMIT
            fails["sc"] += bad_sc
            fails["tv"] += bad_tv
            fails["both"] += bad_sc or bad_tv
            name = cand.name if k == 0 else ""
            nf_txt = (f"{nf['sc'][0]:>2d}/{nf['sc'][1]:<3d} {nf['tv_x']:6.2f}" if k == 0 else "")
            print(f"{name:58.58s} {seed:4d} {f['sc'][0]:>3d}/{f['sc'][1]:<3d} {f['sc_x']:5.2f} "
                  f"{f['tv'][0]:6.3f}/{f['tv'][1]:<6.3f} {f['tv_x']:5.2f} {f['max_theta']:7.3f} {f['n_over']:6d} "
                  f"{f['iae']:6.1f} {f['iae_pre']:7.2f} {nf_txt}" + (f"  ERROR {f['error']}" if f["error"] else ""),
                  flush=True)
        print(f"{'':58s} fails over {len(seeds)} seeds: sign changes {fails['sc']}, TV {fails['tv']}, "
              f"either {fails['both']}", flush=True)
        rows.append({"name": cand.name, "config": cand.config, "both": cand.both, "constrained": cand.constrained,
                     "seeds": seeds, "noisy": per_seed, "noise_free": nf, "fails": fails})
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
