"""The free surface, water-motion inertia and propulsion on the MuJoCo vehicles (issue #8):
measured on the simulated vehicle, against closed forms computed independently
(auvsim.plant.checks.physics_checks)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvsim.plant.checks.physics_checks import propulsion_check, surface_check, wave_following
from auvsim.plant.vehicle import Vehicle, VehicleVariant
from auvsim.plant.vehicles import HydroModelKind, vehicle_names
from auvsim.config.scenario import DisturbanceSpec, Scenario
from auvsim.plant.disturbance import WaterMotion
from auvsim.sim.closed_loop import run_closed_loop
from auvsim.sim.factories import build_controller, build_plant

NAMES = vehicle_names()
MANEUVERING = [n for n in NAMES if Vehicle.load(n).hydro_kind is HydroModelKind.MANEUVERING]


@pytest.mark.parametrize("name", NAMES)
def test_neutral_vehicle_follows_the_water(name: str) -> None:
    w = wave_following(Vehicle.load(name, VehicleVariant(net_buoyancy_N=0.0)), period_s=8.0, amplitude_mps=0.3,
                       depth_m=5.0, periods=2)
    assert w.ratio == pytest.approx(1.0, abs=0.05)


def test_without_water_inertia_it_would_not(monkeypatch) -> None:
    """The same case with the water acceleration withheld: the vehicle lags far behind (the
    artefact issue #8 measured, 8.6 %), so the check above can fail."""
    v = Vehicle.load(NAMES[0], VehicleVariant(net_buoyancy_N=0.0))
    monkeypatch.setattr(v, "set_water_acceleration", lambda a: None)
    w = wave_following(v, period_s=8.0, amplitude_mps=0.3, depth_m=5.0, periods=2)
    assert w.ratio < 0.5


@pytest.mark.parametrize("name", NAMES)
def test_floating_at_rest_and_falling_in_air(name: str) -> None:
    v = Vehicle.load(name)
    s = surface_check(v, mass_fraction=0.5)
    assert s.draft_m == pytest.approx(s.draft_expected_m, rel=0.05)
    assert s.pitch_stiffness_Nm_per_rad == pytest.approx(s.pitch_stiffness_expected_Nm_per_rad, rel=0.05)
    assert s.heave_stiffness_N_per_m == pytest.approx(s.heave_stiffness_expected_N_per_m, rel=0.05)
    if v.hydro_kind is HydroModelKind.MANEUVERING:
        assert s.fall_acceleration_mps2 == pytest.approx(s.gravity_mps2, rel=0.01)
    else:  # the ellipsoid model keeps MuJoCo's fluid forces and added mass on in air (its
        # documented artefact, models/auv_ellipsoid/hydro.toml)
        assert s.fall_acceleration_mps2 < 0.9 * s.gravity_mps2


@pytest.mark.parametrize("name", NAMES)
def test_speed_hold_holds_speed(name: str) -> None:
    v = Vehicle.load(name, VehicleVariant(net_buoyancy_N=0.0))  # neutral: trim independent of speed
    p = propulsion_check(v, v.nominal_speed_mps, depth_m=20.0, slow_fraction=0.8, duration_s=40.0)
    assert p.speed_start_mps == pytest.approx(0.8 * v.nominal_speed_mps, rel=0.01)
    assert abs(p.speed_error_final) < 0.005
    assert np.all(p.rpm <= v.propeller.params.rpm_max + 1e-9)
    # the hull force is the propeller law at the recorded rpm and speed (held per sample)
    assert np.all(np.isfinite(p.thrust_N)) and p.thrust_N[-1] > 0.0


def test_breaching_vehicle_falls_back_at_g() -> None:
    """Issue #8: breaching at 8 m/s and 40 deg, the old model fell back at ~5 m/s^2.  Once the
    hull is clear of the water the vertical acceleration is g."""
    name = MANEUVERING[0]
    v = Vehicle.load(name)
    r = v.hydro_model.hull.max_radius_m
    L = v.hydro_model.hull.length_m
    v.set_state_frd(1.0, math.radians(40.0), [8.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    zs, ts = [], []
    for _ in range(400):
        v.step(1)
        s = v.marine_state()
        # clear of the water: the lowest point of the hull above the surface
        lowest = s.position_ned_m[2] + 0.5 * L * abs(math.sin(s.theta)) + r
        if lowest < -0.02:
            zs.append(s.position_ned_m[2])
            ts.append(s.t)
        if len(zs) >= 40:
            break
    assert len(zs) >= 20, "the vehicle never left the water"
    a = 2.0 * np.polyfit(ts, zs, 2)[0]
    assert a == pytest.approx(9.81, rel=0.01)


@pytest.mark.parametrize("name", NAMES)
def test_native_and_python_agree_at_the_surface_in_waves(name: str) -> None:
    """Breaking the surface (sectional buoyancy), propeller on, water accelerating (ramped
    current): the compiled stepper and the Python kernel give the same doubles."""
    vs = [Vehicle.load(name), Vehicle.load(name, native=False)]
    if not vs[0].native:
        pytest.skip("native stepper unavailable")
    states, shallowest = [], []
    for v in vs:
        U = v.nominal_speed_mps
        zmin = math.inf
        r = v.hydro_model.hull.max_radius_m
        v.reset(depth_m=2.0, speed_mps=U)
        cmd = v.trim(U, 2.0).delta_cmd_rad
        v.reset_rest(depth_m=0.6 * r)  # the hull breaks the surface
        v.set_state_frd(0.6 * r, 0.0, [U, 0, 0, 0, 0, 0], delta_rad=cmd, thrust_N=v.trim(U, 2.0).thrust_N)
        v.set_speed_hold(True, set_point_mps=U)
        for k in range(30):
            t = 0.1 * k
            v.set_current(np.array([0.1 * math.cos(t), 0.0, 0.3 * math.sin(t)]))
            v.set_water_acceleration(np.array([-0.1 * math.sin(t), 0.0, 0.3 * math.cos(t)]))
            v.set_plane_command(cmd)
            v.step(20)
            zmin = min(zmin, v.marine_state().z)
        shallowest.append(zmin)
        states.append(np.concatenate([v.data.qpos, v.data.qvel, [v.propeller_rpm]]))
    assert np.array_equal(states[0], states[1])
    # it did reach the surface (the sections were used)
    assert shallowest[0] < vs[0].hydro_model.hull.max_radius_m
    assert shallowest[0] == shallowest[1]


def test_closed_loop_records_thrust_rpm_and_holds_speed() -> None:
    """The closed loop flies the speed hold on the MuJoCo plant and records thrust and rpm
    (NaN for the linear plants, which have no propulsion), in waves and a Gauss-Markov
    current."""
    sc = Scenario().with_values({"run.duration_s": 6.0, "reference.initial_depth_m": 10.0,
                                 "reference.steps": [[1.0, 12.0]],
                                 "disturbance.wave_height_m": 1.0, "disturbance.gauss_markov_sigma_mps": 0.1})
    res = run_closed_loop(sc, build_plant(sc, "mujoco"), build_controller(sc), seed=1)
    assert res.error is None
    s = res.signals
    U = sc.plant.speed_mps
    assert np.all(np.isfinite(s["thrust_N"])) and np.all(s["thrust_N"] > 0.0)
    assert np.all(np.isfinite(s["propeller_rpm"])) and np.all(s["propeller_rpm"] > 0.0)
    assert np.max(np.abs(s["surge_mps"] - U)) < 0.03 * U
    lin = run_closed_loop(sc, build_plant(sc, "paper"), build_controller(sc), seed=1)
    assert np.all(np.isnan(lin.signals["thrust_N"])) and np.all(np.isnan(lin.signals["propeller_rpm"]))


@pytest.mark.parametrize("name", NAMES)
def test_neutral_vehicle_rides_an_airy_wave(name: str) -> None:
    """In a deep-water Airy wave (8 s, 0.3 m/s vertical orbital speed at 5 m) sampled where
    the vehicle is, with the water's material acceleration (WaterMotion), the neutral vehicle
    heaves with the water particle (orbit radius a e^{-kd}) to 5 %, and its velocity relative
    to the water stays small (no drift)."""
    T, d0, Ts = 8.0, 5.0, 0.05
    om = 2 * math.pi / T
    k = om ** 2 / 9.81
    a = 0.3 / (om * math.exp(-k * d0))
    wm = WaterMotion(DisturbanceSpec(wave_height_m=2 * a, wave_period_s=T), Ts, np.random.default_rng(0))
    v = Vehicle.load(name, VehicleVariant(net_buoyancy_N=0.0))
    v.set_current(wm.peek(0.0, np.array([0.0, 0.0, d0])))
    v.reset_rest(d0)
    n = int(round(Ts / v.dt))
    zs, w_rel = [], []
    for kk in range(int(2 * T / Ts)):
        p = v.marine_state().position_ned_m
        v.set_current(wm.sample(kk * Ts, p))
        v.set_water_acceleration(wm.acceleration(kk * Ts, p))
        v.step(n)
        s = v.marine_state()
        zs.append(s.position_ned_m[2])
        w_rel.append(math.hypot(s.u, s.w))
    orbit = a * math.exp(-k * d0)
    assert (max(zs) - min(zs)) / 2 == pytest.approx(orbit, rel=0.05)
    assert max(w_rel) < 0.03 * 0.3
