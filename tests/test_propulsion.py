"""Propeller model and speed hold, against the open-water closed form and the published
REMUS 100 propeller points (Fossen 2021 / MSS remus100.m: Wageningen B3-71.8, P/D = 1,
K_T(0) = 0.4566, K_T(0.6632) = 0.1798, K_Q(0) = 0.0700, K_Q(0.6632) = 0.0312, D = 0.14 m,
1 - w = 0.944, t = 0.1, and J = 0.6632 at 2.5 m/s and 1525 rpm)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auvsim.plant.propulsion import Propeller, PropellerParams, PropulsionUnit, SpeedHold, speed_hold_gains

RHO = 1025.0
J_MAX = 0.6632
PUBLISHED = {"kt0": 0.4566, "ktmax": 0.1798, "kq0": 0.0700, "kqmax": 0.0312}

SRC = "Fossen 2021 / MSS remus100.m"
TABLE = {  # the REMUS 100 propeller as a vehicle coefficient file writes it
    "diameter": {"value": 0.14, "unit": "m", "source": SRC},
    "kt_0": {"value": 0.4566, "unit": "1", "source": SRC},
    "kt_1": {"value": (0.1798 - 0.4566) / 0.6632, "unit": "1", "source": SRC},
    "kq_0": {"value": 0.0700, "unit": "1", "source": SRC},
    "kq_1": {"value": (0.0312 - 0.0700) / 0.6632, "unit": "1", "source": SRC},
    "wake_fraction": {"value": 0.056, "unit": "1", "source": SRC},
    "thrust_deduction": {"value": 0.1, "unit": "1", "source": SRC},
    "rpm_min": {"value": 0.0, "unit": "rpm", "source": SRC},
    "rpm_max": {"value": 1525.0, "unit": "rpm", "source": SRC},
    "motor_timeconst": {"value": 0.1, "unit": "s", "source": SRC},
    "nominal_speed": {"value": 1.5, "unit": "m/s", "source": "Prestero (2001)"},
    "speed_hold_bandwidth": {"value": 1.0, "unit": "rad/s", "source": "[A]"},
}


@pytest.fixture
def prop() -> Propeller:
    return Propeller(PropellerParams.from_table(TABLE, "test"), RHO)


def test_open_water_points(prop: Propeller) -> None:
    D = 0.14
    # J_max of the published fit: 2.5 m/s at 1525 rpm
    n = 1525.0 / 60.0
    assert prop.advance_ratio(n, 2.5) == pytest.approx(J_MAX, rel=1e-3)
    for J, kt, kq in ((0.0, PUBLISHED["kt0"], PUBLISHED["kq0"]),
                      (J_MAX, PUBLISHED["ktmax"], PUBLISHED["kqmax"])):
        u = J * n * D / 0.944
        assert prop.thrust_N(n, u) / (RHO * n * n * D ** 4) == pytest.approx(kt, rel=1e-3)
        assert prop.torque_Nm(n, u) / (RHO * n * n * D ** 5) == pytest.approx(kq, rel=1e-3)
        assert prop.hull_force_N(n, u) == pytest.approx(0.9 * prop.thrust_N(n, u), rel=1e-12)


def test_closed_form_in_J(prop: Propeller) -> None:
    rng = np.random.default_rng(0)
    for n, u in zip(rng.uniform(1, 30, 20), rng.uniform(0, 3, 20), strict=False):
        J = 0.944 * u / (n * 0.14)
        kt = 0.4566 + (0.1798 - 0.4566) / 0.6632 * J
        kq = 0.0700 + (0.0312 - 0.0700) / 0.6632 * J
        assert prop.thrust_N(n, u) == pytest.approx(RHO * 0.14 ** 4 * kt * n * n, rel=1e-12)
        assert prop.torque_Nm(n, u) == pytest.approx(RHO * 0.14 ** 5 * kq * n * n, rel=1e-12)
        # a right-handed propeller rolls the hull the other way
        assert prop.roll_moment_frd_Nm(n, u) == pytest.approx(-prop.torque_Nm(n, u))
    # finite at n = 0 (linear fit: no windmilling term)
    assert prop.thrust_N(0.0, 2.0) == 0.0


def test_trim_rpm_round_trip_and_slopes(prop: Propeller) -> None:
    for X, u in ((3.86, 1.5), (10.0, 2.0), (0.5, 0.2)):  # 3.86 N: Prestero's REMUS thrust at 1.5 m/s
        n = prop.rps_for_hull_force(X, u)
        assert prop.hull_force_N(n, u) == pytest.approx(X, rel=1e-12)
        h = 1e-6
        assert prop.dforce_dn(n, u) == pytest.approx(
            (prop.hull_force_N(n + h, u) - prop.hull_force_N(n - h, u)) / (2 * h), rel=1e-6)
        assert prop.dforce_du(n, u) == pytest.approx(
            (prop.hull_force_N(n, u + h) - prop.hull_force_N(n, u - h)) / (2 * h), rel=1e-6)


def test_motor_lag_is_exact(prop: Propeller) -> None:
    n, dt = 5.0, 0.01
    for _ in range(100):
        n = prop.motor_step(n, 20.0, dt)
    assert n == pytest.approx(20.0 + (5.0 - 20.0) * math.exp(-1.0 / 0.1), rel=1e-12)


def test_bad_table_names_key() -> None:
    bad = dict(TABLE, wake_fraction={"value": 1.2, "unit": "1", "source": SRC})
    with pytest.raises(ValueError, match="wake_fraction"):
        PropellerParams.from_table(bad, "models/x/coefficients.toml")
    with pytest.raises(ValueError, match="unknown key"):
        PropellerParams.from_table(dict(TABLE, pitch={"value": 1.0, "unit": "m", "source": SRC}), "f.toml")
    with pytest.raises(ValueError, match="'propulsion.diameter' must be in 'm'"):
        PropellerParams.from_table(dict(TABLE, diameter={"value": 14, "unit": "cm", "source": SRC}), "f.toml")
    with pytest.raises(ValueError, match="missing key 'propulsion.rpm_max'"):
        PropellerParams.from_table({k: v for k, v in TABLE.items() if k != "rpm_max"}, "f.toml")


def _surge_sim(prop: Propeller, hold: SpeedHold, m_u: float, c_d: float, u0: float,
               T_end: float, Ts: float, extra_drag=lambda t: 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Independent surge plant: (m + m_A) du/dt = X(n, u) - c_d u|u| - extra(t),
    dn/dt = (n_cmd - n)/T_m, PI sampled at Ts, integrated with scipy (tight tolerance)."""
    y = np.array([u0, hold.gains.n_trim_rps])
    ts, us = [], []
    Tm = prop.params.motor_timeconst_s
    for k in range(int(round(T_end / Ts))):
        t0 = k * Ts
        n_cmd = hold.update(float(y[0]), Ts)

        def f(t, s, n_cmd=n_cmd):
            u, n = s
            return [(prop.hull_force_N(n, u) - c_d * u * abs(u) - extra_drag(t)) / m_u, (n_cmd - n) / Tm]

        y = solve_ivp(f, (t0, t0 + Ts), y, rtol=1e-10, atol=1e-12).y[:, -1]
        ts.append(t0 + Ts)
        us.append(y[0])
    return np.array(ts), np.array(us)


def test_speed_hold_holds_speed(prop: Propeller) -> None:
    # REMUS-like surge: drag 3.86 N at 1.5 m/s (Prestero 2001), m + m_A = 30.5 + 0.93 kg
    U, m_u = 1.5, 31.4
    c_d = 3.86 / U ** 2
    g = speed_hold_gains(prop, U, drag_N=c_d * U * U, ddrag_du=2 * c_d * U, surge_mass_kg=m_u,
                         bandwidth_rad_s=1.0)
    hold = SpeedHold(prop, g)
    # starting 20 % slow, it reaches the set point and then rejects a 1 N drag step at 20 s
    t, u = _surge_sim(prop, hold, m_u, c_d, 0.8 * U, 40.0, 0.1,
                      extra_drag=lambda t: 1.0 if t >= 20.0 else 0.0)
    assert abs(u[(t > 15) & (t < 20)] - U).max() < 0.01 * U
    assert abs(u[t > 35] - U).max() < 0.01 * U  # integral action removes the step's offset
    assert abs(u[(t > 20)] - U).max() < 0.05 * U
    # the trim rpm alone (no PI) would keep a steady error after the drag step
    g0 = type(g)(u_set_mps=U, n_trim_rps=g.n_trim_rps, kp=0.0, ki=0.0)
    t0, u0 = _surge_sim(prop, SpeedHold(prop, g0), m_u, c_d, U, 40.0, 0.1,
                        extra_drag=lambda t: 1.0 if t >= 20.0 else 0.0)
    assert abs(u0[-1] - U) > 0.03 * U


def test_speed_hold_respects_rpm_limit(prop: Propeller) -> None:
    U, m_u = 2.4, 31.4
    c_d = 3.86 / 1.5 ** 2
    g = speed_hold_gains(prop, U, c_d * U * U, 2 * c_d * U, m_u, 1.0)
    hold = SpeedHold(prop, g)
    cmds = [hold.update(0.5, 0.1) for _ in range(200)]  # far too slow: saturates, no wind-up
    assert max(cmds) == pytest.approx(1525.0 / 60.0)
    assert hold.integral < 1.0  # conditional integration stopped at the limit


def test_propulsion_unit_interval_means_are_exact(prop: Propeller) -> None:
    unit = PropulsionUnit(prop)
    unit.reset(5.0)
    unit.set_rpm_command(1200.0)
    X, K = unit.interval(1.2, 0.1)
    # fine quadrature of the same laws along the exponential approach
    t = np.linspace(0.0, 0.1, 200001)
    n = 20.0 + (5.0 - 20.0) * np.exp(-t / 0.1)
    assert X == pytest.approx(np.trapezoid([prop.hull_force_N(v, 1.2) for v in n[::100]], t[::100]) / 0.1, rel=1e-6)
    assert K == pytest.approx(np.trapezoid([prop.roll_moment_frd_Nm(v, 1.2) for v in n[::100]], t[::100]) / 0.1,
                              rel=1e-6)
    assert unit.n_rps == pytest.approx(n[-1], rel=1e-12)
