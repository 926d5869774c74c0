"""Issue 9, item 5: no plane chatter while pitch rides its soft bound.

A 25 m dive on eq. 13 (exact ZOH loop, mpc.simulate) with the paper's 0.05 m white depth
noise, seeded: over the samples where the constrained run's |theta| is within 2 % of the
0.35 rad bound, the total variation sum |delta(k+1) - delta(k)| of the constrained MPC's
plane against the unconstrained law's over the same samples (the paper reproduction's
``bound_chatter``, written out again here). With controller_sensor_matched.toml (the filter
told the sensors) the ratio stays below 1.5; with the toolbox filter of controller.toml it
is several times that (the chatter this option removes), so the test fails if it returns.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from auvsim.paths import CONFIG_DIR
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
