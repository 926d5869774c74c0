"""Water-motion inertia: the water's acceleration (analytic Airy derivative, Gauss-Markov as
discretised) and the Froude-Krylov + added-mass wrench it drives."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvsim.plant.disturbance import WaterMotion
from auvsim.config.scenario import DisturbanceSpec
from auvsim.plant.water_inertia import water_inertia_matrix, water_inertia_wrench

TS = 0.1


def test_wave_acceleration_is_the_material_derivative() -> None:
    """Along a water particle's path (integrated here with RK4 on the velocity field) the
    velocity changes at WaterMotion.acceleration: local plus convective part."""
    wm = WaterMotion(DisturbanceSpec(wave_height_m=2.0, wave_period_s=8.0, wave_heading_rad=0.7),
                     TS, np.random.default_rng(0))
    for t0, p0 in ((0.3, np.array([1.0, -4.0, 3.0])), (5.1, np.array([40.0, 2.0, 0.5]))):
        h = 1e-3

        def path(t_end: float, p0: np.ndarray = p0, t0: float = t0, h: float = h) -> np.ndarray:
            # particle position at t_end from p0 at t0
            p, t = p0.copy(), t0
            n = int(round((t_end - t0) / h))
            for _ in range(n):
                k1 = wm.peek(t, p)
                k2 = wm.peek(t + h / 2, p + h / 2 * k1)
                k3 = wm.peek(t + h / 2, p + h / 2 * k2)
                k4 = wm.peek(t + h, p + h * k3)
                p, t = p + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + h
            return p

        tm = t0 + 0.5 * TS  # the interval's midpoint, the particle there
        dt = 0.01
        pa, pb = path(tm - dt), path(tm + dt)
        fd = (wm.peek(tm + dt, pb) - wm.peek(tm - dt, pa)) / (2 * dt)
        acc = wm.acceleration(t0, path(tm))  # evaluated at the midpoint's position here
        assert np.allclose(acc, fd, rtol=0, atol=2e-4 * np.abs(fd).max())
    # amplitude of the local part a omega^2 e^{-kd}; the convective part -k (a omega e^{-kd})^2 down
    omega = 2 * math.pi / 8.0
    k = omega ** 2 / 9.81
    acc = np.array([wm.acceleration(t, np.array([0.0, 0.0, 2.0])) for t in np.linspace(0, 8, 801)])
    E = 1.0 * omega * math.exp(-k * 2.0)
    assert np.mean(acc[:-1, 2]) == pytest.approx(-k * E * E, rel=1e-3)
    assert (acc[:, 2].max() - acc[:, 2].min()) / 2 == pytest.approx(omega * E, rel=1e-3)


def test_gauss_markov_acceleration_integrates_to_the_next_sample() -> None:
    wm = WaterMotion(DisturbanceSpec(gauss_markov_sigma_mps=0.2, gauss_markov_tau_s=5.0), TS,
                     np.random.default_rng(3))
    pos = np.zeros(3)
    c_prev = wm.sample(0.0, pos)
    a_prev = wm.acceleration(0.0, pos)
    for k in range(1, 200):
        c = wm.sample(k * TS, pos)
        assert np.allclose(c_prev + a_prev * TS, c, rtol=0, atol=1e-12)
        c_prev, a_prev = c, wm.acceleration(k * TS, pos)
    assert np.abs(a_prev).max() > 0.0
    # constant current: no acceleration
    wm0 = WaterMotion(DisturbanceSpec(current_ned_mps=(0.5, 0.1, 0.0)), TS, np.random.default_rng(0))
    wm0.sample(0.0, pos)
    assert np.all(wm0.acceleration(0.0, pos) == 0.0)


def test_neutral_body_follows_the_water() -> None:
    """Kirchhoff + Froude-Krylov in relative velocity: with m = rho V and zero relative
    velocity, the rigid-body + added-mass equations give the body the water's acceleration
    for any added-mass matrix and attitude (6-DOF, no rotation induced)."""
    rng = np.random.default_rng(2)
    rho, V = 1025.0, 0.03
    m = rho * V
    Q = rng.standard_normal((6, 6))
    M_A = Q @ Q.T  # any symmetric positive definite added mass, with couplings
    M_RB = np.zeros((6, 6))
    M_RB[:3, :3] = m * np.eye(3)
    M_RB[3:, 3:] = np.diag([0.1, 2.0, 2.0])  # CG at o: no rigid coupling
    R, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    a_w = np.array([0.2, -0.1, 0.4])
    tau = water_inertia_wrench(M_A, rho, V, R, a_w)
    nu_dot = np.linalg.solve(M_RB + M_A, tau)
    assert np.allclose(nu_dot[:3], R.T @ a_w, atol=1e-12)
    assert np.allclose(nu_dot[3:], 0.0, atol=1e-12)
    # heavier body (m = 2 rho V), heave only: lags by the closed-form ratio
    # (rho V + m_a) / (m + m_a)
    m_a = 0.9 * m
    K = water_inertia_matrix(np.diag([0, 0, m_a, 0, 0, 0]), rho, V)
    assert (K[2, 2] / (2 * m + m_a)) == pytest.approx((m + m_a) / (2 * m + m_a))
    # partly emerged: scaled, in air: none
    assert np.allclose(water_inertia_wrench(M_A, rho, V, R, a_w, 0.25), 0.25 * tau)
    assert np.all(water_inertia_wrench(M_A, rho, V, R, a_w, 0.0) == 0.0)
