"""Issue 9, item 5: no plane chatter while pitch rides its soft bound.

A 25 m dive on eq. 13 (exact ZOH loop, mpc.simulate) with the paper's 0.05 m white depth
noise, seeded: over the samples where the constrained run's |theta| is within 2 % of the
0.35 rad bound, the total variation sum |delta(k+1) - delta(k)| of the constrained MPC's
plane against the unconstrained law's over the same samples (``auvsim.results.metrics.bound_chatter``'s
measure, written out again here). With controller_sensor_matched.toml (the filter
told the sensors) the ratio stays below 1.5; with the toolbox filter of controller.toml it
is several times that (the chatter this option removes), so the test fails if it returns.

The criterion itself (both halves, sign changes and total variation <= 1.5 x the unconstrained
law's) is checked on the paper run (experiments/configs/paper_reproduction.toml through the
project's loop, as experiments/paper_reproduction.py flies it) with
controller_no_bound_chatter.toml, the named configuration that meets it; the same measure on
controller.toml (the default) exceeds 1.5 x in both halves, so the check can fail.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from auvsim.config.scenario import load_scenario
from auvsim.paths import CONFIG_DIR
from auvsim.sim.closed_loop import run_closed_loop
from auvsim.sim.factories import build_controller, paper_plant
from mpc import MPC, AnalyticMPC, load_controller_configs, paper_model
from mpc.simulate import depth_step_reference, simulate_linear

CONFIGS = CONFIG_DIR
MODEL = paper_model()


def _chatter(path: Path, seed: int) -> dict:
    cfgs = load_controller_configs(str(path))
    ref = depth_step_reference(2, 1.0, 0.0, 25.0)
    runs = {name: simulate_linear(ctrl, 30.0, ref, noise_std=(0.05, 0.0), seed=seed)
            for name, ctrl in (("constrained", MPC(MODEL, cfgs["constrained"])),
                               ("unconstrained", AnalyticMPC(MODEL, cfgs["unconstrained"])))}
    theta = runs["constrained"].output(MODEL, "theta")
    on = np.flatnonzero(np.abs(theta) >= 0.98 * 0.35)
    win = slice(on[0], on[-1] + 1)
    out = {"n": int(on.size), "max_theta": float(np.abs(theta).max())}
    for name, res in runs.items():
        d = np.diff(res.u[win, 0])
        s = np.sign(d[np.abs(d) > 1e-9])
        out[name] = (float(np.abs(d).sum()), int(np.sum(s[1:] != s[:-1])))
    out["tv_ratio"] = out["constrained"][0] / out["unconstrained"][0]
    return out


@pytest.mark.parametrize("seed", [0, 1])
def test_the_sensor_matched_filter_keeps_the_plane_still_on_the_bound(seed) -> None:
    matched = _chatter(CONFIGS / "controller_sensor_matched.toml", seed)
    toolbox = _chatter(CONFIGS / "controller.toml", seed)
    assert matched["n"] >= 20 and toolbox["n"] >= 20          # pitch does ride the bound
    assert matched["max_theta"] <= 0.37                       # ... and is held there
    assert matched["tv_ratio"] <= 1.5, matched
    assert toolbox["tv_ratio"] >= 3.0, toolbox                # the chatter the option removes


#: issue 9, item 5: at most 1.5 x the unconstrained law's, in both halves
LIMIT = 1.5


def _paper_run_chatter(config: str, seed: int) -> dict:
    """Issue 9's measure on the paper run, written out here (not auvsim.results.metrics):
    from the 25 m dive (the scenario's last reference step), the samples where the constrained
    |theta| >= 0.98 x 0.35 rad; over the first to the last of them, plane-rate sign changes
    (moves of at most 1e-9 rad skipped) and total variation of the plane command, both
    variants; ratios constrained over unconstrained."""
    scenario = load_scenario(CONFIG_DIR / "paper_reproduction.toml").with_values({"controller.config": config})
    runs = {v: run_closed_loop(scenario, paper_plant(), build_controller(scenario, kind=k, variant=v), seed)
            for k, v in (("mpc", "constrained"), ("mpc_unconstrained", "unconstrained"))}
    t = runs["constrained"].signals["t"]
    theta = runs["constrained"].signals["pitch_rad"]
    t_dive = scenario.reference.steps[-1][0]
    on = [k for k in range(len(t)) if t[k] >= t_dive and abs(theta[k]) >= 0.98 * 0.35]
    out = {"n": len(on), "max_theta": float(np.abs(theta[t >= t_dive]).max())}
    for name, res in runs.items():
        delta = res.signals["delta_cmd_rad"][on[0]:on[-1] + 1]
        moves = [b - a for a, b in zip(delta[:-1], delta[1:], strict=True)]
        signs = [m > 0 for m in moves if abs(m) > 1e-9]
        out[name] = (sum(abs(m) for m in moves), sum(a != b for a, b in zip(signs[:-1], signs[1:], strict=True)))
    out["tv_ratio"] = out["constrained"][0] / out["unconstrained"][0]
    out["sc_ratio"] = out["constrained"][1] / max(out["unconstrained"][1], 1)
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_no_bound_chatter_config_meets_the_criterion_on_the_paper_run(seed) -> None:
    c = _paper_run_chatter("controller_no_bound_chatter.toml", seed)
    assert c["n"] >= 20, c                                     # pitch does ride the bound
    assert c["sc_ratio"] <= LIMIT, c
    assert c["tv_ratio"] <= LIMIT, c
    assert c["max_theta"] <= 0.355, c                          # ... and is held on it


def test_the_criterion_fails_the_default_tuning() -> None:
    """The same measure on controller.toml (toolbox filter, m = 2): the chatter the named
    configuration removes (seed 0: 26 vs 14 sign changes, TV 8.2 x)."""
    c = _paper_run_chatter("controller.toml", 0)
    assert c["n"] >= 20, c
    assert c["sc_ratio"] > LIMIT and c["tv_ratio"] > LIMIT, c
