"""The closed-loop paper reproduction flown with each QP backend: daqp (the default) and the
in-project dense reference give the same run to 1e-9 (issue 9), osqp the same within its
verified tolerance, and no sample holds the plane."""

from __future__ import annotations



import numpy as np

from auvsim.sim.closed_loop import run_closed_loop
from auvsim.sim.factories import controller_config, paper_plant
from auvsim.config.scenario import load_scenario
from mpc import MPC, QPStatus, paper_model

from auvsim.paths import CONFIG_DIR
SCENARIO = CONFIG_DIR / "paper_reproduction.toml"


def test_paper_reproduction_is_identical_with_daqp_and_dense() -> None:
    scenario = load_scenario(SCENARIO)
    cfg = controller_config(scenario, "constrained")
    model = paper_model(outputs=("z", "theta"), measured_disturbance=scenario.disturbance.measured)
    runs = {}
    for backend in ("daqp", "dense", "osqp"):
        res = run_closed_loop(scenario, paper_plant(), MPC(model, cfg, backend=backend), seed=0)
        assert res.error is None
        runs[backend] = res
    a, b, o = (runs[k].signals for k in ("daqp", "dense", "osqp"))
    assert a["t"].size == 1500
    names = {v: k for k, v in runs["daqp"].status_names.items()}
    assert set(np.unique(a["qp_status"]).astype(int)) == {names["SOLVED"]}      # daqp: all SOLVED
    for sig in ("delta_cmd_rad", "depth_m", "pitch_rad", "epsilon"):
        assert np.max(np.abs(a[sig] - b[sig])) <= 1e-9, sig
        assert np.max(np.abs(a[sig] - o[sig])) <= 1e-6, sig
    ok = {c for c, n in runs["osqp"].status_names.items() if n in ("SOLVED", "SOLVED_EXACT_FALLBACK")}
    assert set(np.unique(o["qp_status"]).astype(int)) <= ok                     # never held
    # the run exercises the bounds: the pitch rides its soft bound in the 25 m dive
    assert np.mean(a["n_active"] > 0) > 0.02 and np.max(a["epsilon"]) > 0
    assert QPStatus.SOLVED.ok
