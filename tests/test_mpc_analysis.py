"""mpc.analysis.review: closed-loop poles, DC gain, Hessian, conflicting hard bounds."""

from __future__ import annotations


import numpy as np
import pytest

import mpc
from mpc import AnalyticMPC, MPC, MPCConfig, load_controller_configs, paper_model
from mpc.analysis import closed_loop_matrices
from mpc.simulate import simulate_linear

from auvsim.paths import CONTROLLER_TOML
CFGS = load_controller_configs(str(CONTROLLER_TOML))
MODEL = paper_model()


@pytest.mark.parametrize("variant", ["unconstrained", "constrained"])
def test_review_of_the_tuning(variant: str) -> None:
    r = mpc.review(MPC(MODEL, CFGS[variant]))
    assert r.ok and r.stable and r.hessian_pd and not r.conflicts
    assert r.max_pole_magnitude < 1.0
    # Unit steady-state gain from the depth reference to depth; pitch returns to 0.
    assert r.dc_gain[0, 0] == pytest.approx(1.0, abs=1e-9)
    assert r.dc_gain[1, 0] == pytest.approx(0.0, abs=1e-9)
    assert r.slowest_time_constant_s < 10.0
    assert r.hessian_cond < 1e6


def test_closed_loop_matrices_reproduce_a_simulation() -> None:
    """The reviewed loop is the loop that runs: propagate X+ = Acl X + Bcl r by hand."""
    cfg = CFGS["unconstrained"]
    ctrl = AnalyticMPC(MODEL, cfg)
    Acl, Bcl, Ccl = closed_loop_matrices(ctrl)
    x0 = np.array([0.1, 0.2, -0.05, 3.0])
    xhat0 = np.array([0.0, 0.0, 0.0, 2.0])
    res = simulate_linear(ctrl, 20.0, lambda t: np.tile([10.0, 0.0], (len(t), 1)),
                          x0=x0, reset_x0=False)
    # Same run with a given initial estimate (reset_x0=False initialises from y; redo it).
    ctrl.reset(np.zeros(1), x0=xhat0)
    m = ctrl.model
    x = x0.copy()
    X = np.concatenate([x0, xhat0, np.zeros(ctrl.nxa - 4), np.zeros(1)])
    r = np.array([10.0, 0.0])
    for _k in range(100):
        st = ctrl.step(m.C @ x, np.tile(r, (cfg.p, 1)))
        x = m.Ad @ x + m.Bd @ st.u
        X = Acl @ X + Bcl @ r
        np.testing.assert_allclose(X[:4], x, atol=1e-9)
    assert res.x.shape[0] == 101


def test_unstable_design_is_flagged() -> None:
    # One-step horizon with a free move and no penalty on it: deadbeat on an
    # underactuated model, which is not stabilising for eq. 13.
    cfg = MPCConfig(Ts=0.2, p=1, m=1, y_weights=(1.0, 0.0), du_weights=1e-6)
    r = mpc.review(AnalyticMPC(MODEL, cfg))
    assert not r.stable and not r.ok
    assert any("unstable" in w for w in r.warnings)
    assert np.all(np.isnan(r.dc_gain))


def test_hessian_not_positive_definite_is_reported() -> None:
    cfg = MPCConfig(Ts=0.2, y_weights=0.0, du_weights=0.0)
    with pytest.raises(ValueError, match="du_weights"):
        MPC(MODEL, cfg)
    r = mpc.review(MODEL, cfg)
    assert not r.hessian_pd and r.hessian_min_eig <= 0.0 and r.conflicts


def test_conflicting_hard_bounds_are_reported() -> None:
    with pytest.warns(UserWarning):
        cfg = CFGS["constrained"].replace(y_min_ecr=0.0, y_max_ecr=0.0)
    ctrl = MPC(MODEL, cfg)
    assert mpc.review(ctrl).hard_bounds_feasible           # at rest: fine
    r = mpc.review(ctrl, x0=np.array([0.6, 0.0, 0.0, 0.0]))  # pitched beyond a hard bound
    assert not r.hard_bounds_feasible and r.conflicts and not r.ok
    assert any("hard output bound" in w for w in r.warnings)
    # An input target the hard bounds exclude is refused when the config is made.
    with pytest.raises(ValueError, match="u_target.*outside the hard bound u_max"):
        CFGS["constrained"].replace(u_weights=1.0, u_target=0.5)
    with pytest.raises(ValueError, match="u_target.*outside the hard bound u_min"):
        CFGS["constrained"].replace(u_target=((-0.5,),) + ((0.0,),) * 49)
    # ... but not when that bound is soft.
    CFGS["constrained"].replace(u_target=0.5, u_max_ecr=1.0)
    # Moves that cannot reach the hard input range from u_prev within the hard rate bound.
    r = mpc.review(MPC(MODEL, CFGS["constrained"]), u_prev=np.array([0.6]))
    assert not r.hard_bounds_feasible
