"""mpc.estimator: the toolbox-default Kalman filter and offset-free tracking."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from mpc import MPC, AnalyticMPC, KalmanEstimator, MPCConfig, load_controller_configs, paper_model
from mpc.estimator import augment_output_disturbances
from mpc.simulate import depth_step_reference, simulate_linear

from auvsim.paths import CONTROLLER_TOML
CFGS = load_controller_configs(str(CONTROLLER_TOML))
MODEL = paper_model()


def test_disturbance_integrators_follow_the_toolbox_rule() -> None:
    """An integrator per measured output, unless it would make the model unobservable:
    depth z is already integrated by the plant, so only pitch gets one."""
    m = MODEL.discretize(0.2)
    assert augment_output_disturbances(m)[1] == (1,)
    assert augment_output_disturbances(paper_model(outputs=("z", "w")).discretize(0.2))[1] == (1,)
    assert augment_output_disturbances(paper_model(outputs=("z",)).discretize(0.2))[1] == ()


def test_kalman_gain_solves_the_riccati_equation() -> None:
    m = MODEL.discretize(0.2)
    est = KalmanEstimator(m, np.array([0.05, 0.01]), np.array([0.01, 0.001]), np.array([0.01]))
    A, C, P = est.Aa, est.Ca, est.P
    nx, nd = m.nx, est.nd
    G = np.block([[m.Bd, np.zeros((nx, nd))], [np.zeros((nd, 1)), np.eye(nd)]])
    Q = G @ np.diag([0.01 ** 2, 0.001 ** 2]) @ G.T
    R = np.diag([0.05 ** 2, 0.01 ** 2])
    S = C @ P @ C.T + R
    # P = A P A' - A P C' S^-1 C P A' + Q
    resid = A @ P @ A.T - A @ P @ C.T @ np.linalg.solve(S, C @ P @ A.T) + Q - P
    assert np.max(np.abs(resid)) < 1e-10 * max(1.0, np.max(np.abs(P)))
    np.testing.assert_allclose(est.M, P @ C.T @ np.linalg.inv(S), atol=1e-12)
    # Estimation error e+ = (A - A M C) e is stable.
    assert np.max(np.abs(np.linalg.eigvals(A - A @ est.M @ C))) < 1.0


def test_controller_estimate_is_the_kalman_filter_written_out() -> None:
    """The controller's x[k|k], d[k|k] and innovation equal a filter written here from the
    model (DARE solved here, the toolbox's default noise: unit measurement and input noise,
    Ts per sample on the pitch-disturbance integrator)."""
    cfg = CFGS["constrained"]
    ctrl = MPC(MODEL, cfg)
    res = simulate_linear(ctrl, 20.0, depth_step_reference(2, 0.0, 0.0, 10.0),
                          noise_std=(0.05, 0.01), seed=1)
    m = ctrl.model
    Ts = cfg.Ts
    # pitch (output 1) gets the integrator: x_a = [x; d_theta]
    A = np.block([[m.Ad, np.zeros((4, 1))], [np.zeros((1, 4)), np.eye(1)]])
    B = np.vstack([m.Bd, [[0.0]]])
    C = np.hstack([m.C, [[0.0], [1.0]]])
    sm = cfg.channel_vector("kalman_measurement_std", 2)
    su = cfg.channel_vector("kalman_input_noise_std", 1)
    sd = cfg.kalman_disturbance_std
    sd = Ts if sd is None else np.ravel(sd)[-1]
    Gw = np.block([[m.Bd, np.zeros((4, 1))], [np.zeros((1, 1)), np.eye(1)]])
    Q = Gw @ np.diag([su[0] ** 2, sd ** 2]) @ Gw.T
    R = np.diag(sm ** 2)
    P = solve_discrete_are(A.T, C.T, Q, R)
    M = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    prior = np.concatenate([res.x[0], [0.0]])
    for k, st in enumerate(res.steps):
        e = res.y[k] - C @ prior
        xf = prior + M @ e
        np.testing.assert_allclose(st.x_est, xf[:4], atol=1e-9)
        np.testing.assert_allclose(st.d_est, xf[4:], atol=1e-9)
        np.testing.assert_allclose(st.innovation, e, atol=1e-9)
        prior = A @ xf + B @ st.u


def test_toolbox_default_disturbance_noise_is_ts_per_sample() -> None:
    """kalman_disturbance_std left out = Ts per sample (unit white noise through the
    ZOH-discretised integrator 1/s); an explicit value overrides it."""
    cfg = MPCConfig(Ts=0.2)
    np.testing.assert_array_equal(cfg.channel_vector("kalman_disturbance_std", 2), [0.2, 0.2])
    assert MPCConfig(Ts=0.5, kalman_disturbance_std=1.0).channel_vector("kalman_disturbance_std", 1)[0] == 1.0
    assert MPCConfig.from_mapping({"Ts": 0.1, "kalman_disturbance_std": "default"}).kalman_disturbance_std is None


@pytest.mark.parametrize("C", [MPC, AnalyticMPC])
def test_offset_free_tracking_under_a_constant_output_bias(C) -> None:
    cfg = CFGS["constrained"]
    ref = depth_step_reference(2, 0.0, 0.0, 10.0)
    # Bias on the depth measurement: the measured depth tracks the reference exactly
    # (the plant's own integrator carries it; the true depth is off by the bias).
    res = simulate_linear(C(MODEL, cfg), 120.0, ref, output_bias=(0.5, 0.0))
    assert abs(res.y[-1, 0] - 10.0) < 1e-4
    # Bias on the pitch measurement: it is estimated exactly as the pitch disturbance
    # (innovation -> 0), so the vehicle does not take it for a real pitch. Toolbox
    # semantics regulate the *disturbed* pitch output towards its reference 0 with the
    # pitch weight, which one input cannot do while holding depth: the depth settles a few
    # mm off (the weighted trade-off, not estimator bias).
    res = simulate_linear(C(MODEL, cfg), 120.0, ref, output_bias=(0.0, 0.02))
    assert res.steps[-1].d_est[0] == pytest.approx(0.02, abs=1e-6)
    assert abs(res.steps[-1].innovation).max() < 1e-6
    assert abs(res.output(MODEL, "z")[-1] - 10.0) < 0.01
    assert abs(res.output(MODEL, "theta")[-1]) < 1e-6        # true pitch back to trim


def test_without_the_pitch_integrator_a_pitch_bias_is_taken_for_real_pitch() -> None:
    """The reference for the previous test: full-state feedback on the biased pitch (no
    disturbance model) settles far worse."""
    cfg = CFGS["unconstrained"].replace(estimator="full_state")
    ctrl = AnalyticMPC(MODEL, cfg)
    m = ctrl.model
    x = np.zeros(4)
    ctrl.reset(np.zeros(1))
    for _k in range(600):
        xm = x + np.array([0.02, 0, 0, 0])             # biased pitch sensor
        st = ctrl.step(m.C @ xm, np.tile([10.0, 0.0], (cfg.p, 1)), x_meas=xm)
        x = m.Ad @ x + m.Bd @ st.u
    assert abs(x[3] - 10.0) > 0.05


def test_reset_without_x0_starts_from_the_first_measurement() -> None:
    cfg = CFGS["constrained"]
    ctrl = MPC(MODEL, cfg)
    res = simulate_linear(ctrl, 10.0, depth_step_reference(2, 0.0, 25.0, 25.0),
                          x0=[0.0, 0.0, 0.0, 25.0], reset_x0=False)
    assert res.steps[0].x_est[3] == pytest.approx(25.0)
    assert np.max(np.abs(res.u)) < 1e-9               # already at the reference: no move
