"""The manoeuvring-coefficient model (auvsim/plant/hydrodynamics.py) and the shipped vehicles.

References: Prestero's (2001) tables (REMUS 100), the paper's eq. 13 (default vehicle), an
independent scipy integration of the depth-plane equations written here, the Allen-Perkins
cross-flow drag formula written here.
"""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auvsim.plant.hydrodynamics import maneuvering_wrench
from auvsim.plant.linearize import linearize_vehicle
from auvsim.plant.checks.validation import (
    depth_plane_derivatives, derivative_table, plane_step_response, step_response_comparison,
)
from auvsim.plant.vehicle import TimestepError, Vehicle, VehicleDiverged, VehicleVariant
from auvsim.plant.vehicles import (HydroModelKind, VehicleFileError, load_hydro_model, vehicle_dir,
                             vehicle_names)
from mpc.model import PAPER_A, PAPER_B
from auvsim.config.scenario import Scenario, ScenarioError, load_scenario
from auvsim.paths import CONFIG_DIR
from auvsim.plant import frames
from auvsim.plant.mujoco_plant import MujocoPlant
from auvsim.sim.closed_loop import run_closed_loop
from auvsim.sim.factories import build_controller, build_plant

MANEUVERING = [n for n in vehicle_names()
               if load_hydro_model(vehicle_dir(n) / "hydro.toml").kind is HydroModelKind.MANEUVERING]


def test_shipped_vehicles() -> None:
    assert {"auv", "auv_ellipsoid", "remus100"} <= set(vehicle_names())
    assert Vehicle().name == "auv" and Vehicle().hydro_kind is HydroModelKind.MANEUVERING
    assert Vehicle.load("auv_ellipsoid").hydro_kind is HydroModelKind.ELLIPSOID
    with pytest.raises(VehicleFileError, match="unknown vehicle 'nope'.*remus100"):
        Vehicle.load("nope")


def test_every_coefficient_has_unit_and_source() -> None:
    for name in vehicle_names():
        hm = load_hydro_model(vehicle_dir(name) / "hydro.toml")
        assert hm.coefficients, name
        for c in hm.coefficients.values():
            assert c.unit and c.source and c.source != "default", (name, c)


# -- REMUS 100 against Prestero's tables -------------------------------------------------------
def test_remus_depth_plane_derivatives_match_prestero() -> None:
    """Linearised at 1.5 m/s (level, w = q = delta = 0): the ten depth-plane derivatives equal
    Prestero's (2001) Table B.1/B.2 values to 2 %.  Signs in the project's frames: FRD at the
    CB, +delta = nose-up moment (Prestero's delta_s is the opposite), so Z_delta = +9.64 U^2,
    M_delta = +6.15 U^2 > 0, while Z_w, Z_q, M_q < 0 and M_w > 0 (Munk-dominated)."""
    rows = {r.name: r for r in derivative_table(Vehicle.load("remus100"), 1.5)}
    assert len(rows) == 10
    U = 1.5
    # the published values, written out (Prestero 2001, App. B)
    published = {"Z_wdot": -35.5, "M_qdot": -4.88, "Z_qdot": -1.93, "M_wdot": -1.93,
                 "Z_w": -28.6 * U, "Z_q": -5.22 * U, "M_w": 24.0 * U, "M_q": -2.00 * U,
                 "Z_delta": 9.64 * U * U, "M_delta": 6.15 * U * U}
    for name, ref in published.items():
        r = rows[name]
        assert r.reference == pytest.approx(ref, rel=1e-12), name  # reference.toml = the tables
        assert abs(r.value - ref) <= 0.02 * abs(ref), (name, r.value, ref)
    assert rows["Z_delta"].value > 0 and rows["M_delta"].value > 0
    assert rows["Z_w"].value < 0 and rows["M_q"].value < 0 and rows["M_w"].value > 0


# -- REMUS 100 plane step against an independent integration -----------------------------------
def _depth_plane_rhs(v: Vehicle, thrust, cmd: float):
    """Depth-plane equations of the same model, written independently of the kernel:
    rigid body (Fossen 2021 eq. 3.37, v = p = r = 0), added mass and its Coriolis terms,
    Prestero-type damping, the stern plane on its effective incidence, servo (first-order lag
    with rate limit, stiff position loop), gravity and buoyancy.  State
    [u, w, q, theta, z, act, delta, delta_dot, n]; ``thrust(n, u)`` is the propulsive force
    and n (rps) follows the held command ``thrust.n_cmd`` with the motor lag."""
    hm = v.hydro_model
    c = {k: x.value for k, x in hm.damping.items()}
    depth_terms = {k for k in c if k[0] in "XZM"}
    assert depth_terms == {"Xu|u|", "Zw|w|", "Zq|q|", "Mw|w|", "Mq|q|", "Zuw", "Muw"}
    assert hm.cross_flow_drag_coefficient == 0.0
    plane = next(f for f in hm.fins if f.hinge)
    assert all(f.drag_coefficient == 0.0 for f in hm.fins if not f.hinge)  # rudders: no force at v = r = 0
    idx = [0, 2, 4]
    Mrb = v.rigid_mass_frd[np.ix_(idx, idx)]
    Ma = v.added_mass_frd[np.ix_(idx, idx)]
    Minv = np.linalg.inv(Mrb + Ma)
    m = Mrb[1, 1]
    xg, zg = -Mrb[1, 2] / m, Mrb[0, 2] / m
    W, B = v.weight_N, v.buoyancy_N
    hrs, cla, a_s = plane.half_rho_S_kg_per_m, plane.lift_slope_per_rad, plane.stall_rad
    k_i, cd0, xf = plane.induced_drag_factor, plane.drag_coefficient, plane.x_m
    md = v.model
    j = md.joint("stern_plane").id
    a = md.actuator("stern_plane_servo").id
    J = float(md.dof_armature[md.jnt_dofadr[j]]) + float(md.body_inertia[md.body("stern_plane").id][1])
    kp, kv = float(md.actuator_gainprm[a, 0]), -float(md.actuator_biasprm[a, 2])
    T_servo, rate = v.servo_timeconst_s, v.plane_rate_limit_rad_s

    def f(_t: float, s: np.ndarray) -> np.ndarray:
        u, w, q, th, _z, act, de, de_dot, n = s
        P = Ma @ np.array([u, w, q])
        X = c["Xu|u|"] * u * abs(u) - q * P[1]
        Z = c["Zw|w|"] * w * abs(w) + c["Zq|q|"] * q * abs(q) + c["Zuw"] * u * w + q * P[0]
        M = c["Mw|w|"] * w * abs(w) + c["Mq|q|"] * q * abs(q) + c["Muw"] * u * w + (u * P[1] - w * P[0])
        wn = w - q * xf  # heave velocity at the plane
        V = math.hypot(u, wn)
        alpha = math.atan2(wn, u) - de
        cl = cla * alpha if abs(alpha) <= a_s else cla * a_s * math.sin(2 * alpha) / math.sin(2 * a_s)
        cd = cd0 + k_i * cl * cl
        Fx, Fz = hrs * V * (-cd * u + cl * wn), hrs * V * (-cd * wn - cl * u)
        X += Fx + thrust(n, u)
        Z += Fz
        M += -xf * Fz
        # rigid-body Coriolis and hydrostatics
        X += -m * w * q + m * xg * q * q - (W - B) * math.sin(th)
        Z += m * u * q + m * zg * q * q + (W - B) * math.cos(th)
        M += -m * zg * w * q - m * xg * u * q - zg * W * math.sin(th) - xg * W * math.cos(th)
        du, dw, dq = Minv @ np.array([X, Z, M])
        act_dot = min(rate, max(-rate, (cmd - act) / T_servo))
        de_ddot = (kp * (act - de) - kv * de_dot) / J
        return np.array([du, dw, dq, q, -u * math.sin(th) + w * math.cos(th), act_dot, de_dot, de_ddot,
                         (thrust.n_cmd - n) / thrust.T_m])

    return f


def test_remus_plane_step_matches_independent_integration() -> None:
    """REMUS 100 at 1.5 m/s, speed hold on, stern-plane step of 5 deg (nose down: the trim
    plane is already 9 deg of the 13.6 deg limit) for 10 s: depth change, pitch and speed within
    2 % (of the excursion; speed within 2 % of its change or 0.1 % of U) of a tight scipy
    integration of the depth-plane equations written in this test, with the same discrete
    speed hold (one PI update per 0.1 s)."""
    U, depth, step = 1.5, 30.0, -math.radians(5.0)
    v = Vehicle.load("remus100")
    res = plane_step_response(v, U, step, duration_s=10.0, depth_m=depth)
    tr = v.trim(U, depth)
    # the speed hold, as Vehicle.set_speed_hold documents it: the propeller of the vehicle's
    # [propulsion] table (Fossen 2021 sec. 9.1: X = (1 - t) rho D^4 K_T(J) n^2, K_T linear in
    # J = (1 - w) u / (n D)), a first-order motor, a PI on rpm once per 0.1 s
    pp = v.propeller.params
    rho = v.buoyancy_N / (9.81 * v.displaced_volume_m3)
    c4 = (1 - pp.thrust_deduction) * rho * pp.diameter_m ** 4
    kt0, kt1 = pp.kt
    va = (1 - pp.wake_fraction) / pp.diameter_m

    class Thrust:
        T_m = pp.motor_timeconst_s
        n_cmd = 0.0

        def __call__(self, n: float, u: float) -> float:
            return c4 * (kt0 * n * n + kt1 * va * n * u)

    thrust = Thrust()
    # trim rpm: c4 (kt0 n^2 + kt1 va U n) = T_trim
    a2, a1 = c4 * kt0, c4 * kt1 * va * U
    n0 = (-a1 + math.sqrt(a1 * a1 + 4 * a2 * tr.thrust_N)) / (2 * a2)
    m_u = v.mass_kg - v.hydro_model.coefficients["added_mass.Xudot"].value
    bw = pp.speed_hold_bandwidth_rad_s
    b_n = c4 * (2 * kt0 * n0 + kt1 * va * U)
    d_u = 2 * tr.thrust_N / U - c4 * kt1 * va * n0
    kp, ki = (2 * bw * m_u - d_u) / b_n, bw * bw * m_u / b_n
    s = np.array([U * math.cos(tr.pitch_rad), U * math.sin(tr.pitch_rad), 0.0, tr.pitch_rad, depth,
                  tr.delta_cmd_rad, tr.delta_rad, 0.0, n0])
    integ = 0.0
    dt_c = 0.1
    zs, ths, us = [s[4]], [s[3]], [s[0]]
    for _ in range(100):
        err = U - s[0]
        raw = n0 + kp * err + ki * (integ + err * dt_c)
        if pp.rpm_min / 60 <= raw <= pp.rpm_max / 60:
            integ += err * dt_c
        thrust.n_cmd = min(pp.rpm_max / 60, max(pp.rpm_min / 60, raw))
        sol = solve_ivp(_depth_plane_rhs(v, thrust, tr.delta_cmd_rad + step), (0.0, dt_c), s,
                        method="DOP853", rtol=1e-10, atol=1e-12)
        s = sol.y[:, -1]
        zs.append(s[4])
        ths.append(s[3])
        us.append(s[0])
    z_ref, th_ref, u_ref = np.array(zs), np.array(ths), np.array(us)
    dz = z_ref - depth
    assert abs(dz[-1]) > 0.5 and dz[-1] > 0  # it dives
    assert np.max(np.abs(res.depth_m - z_ref)) <= 0.02 * np.max(np.abs(dz))
    assert np.max(np.abs(res.pitch_rad - th_ref)) <= 0.02 * np.max(np.abs(th_ref - tr.pitch_rad))
    assert np.max(np.abs(res.speed_mps - u_ref)) <= max(0.02 * np.max(np.abs(u_ref - U)), 1e-3 * U)
    assert res.depth_change_m == pytest.approx(dz[-1], rel=0.02)


# -- the default vehicle is eq. 13 ---------------------------------------------------------
def test_default_vehicle_linearisation_is_eq13() -> None:
    """MuJoCo's linearisation of the default vehicle at 5 m/s equals eq. 13 within 1 % per
    non-zero entry, and its zero entries stay (numerically) zero."""
    lin = linearize_vehicle(Vehicle(), 5.0, 20.0)
    A, B = np.array(PAPER_A), np.array(PAPER_B).reshape(4, 1)
    for M_sim, M_ref in ((lin.A, A), (lin.B, B)):
        nz = M_ref != 0.0
        np.testing.assert_allclose(M_sim[nz], M_ref[nz], rtol=0.01)
        assert np.all(np.abs(M_sim[~nz]) < 1e-6 * np.abs(M_ref).max())
    assert lin.trim.delta_rad == pytest.approx(0.0, abs=1e-6)


# -- drag at incidence -------------------------------------------------------------------------
def test_drag_at_5_deg_matches_cross_flow_formula() -> None:
    """Hull drag at 5 deg incidence (lift off: lift_scale = 0 removes body lift and fins)
    within 5 % of Allen & Perkins' viscous cross-flow formula written here:
    D = 1/2 rho U^2 (C_D0 A_f cos^3 a + C_Dc A_p sin^3 a), A_f = pi b^2 from X_u|u|, A_p = pi a b
    the spheroid's planform.  (MuJoCo's ellipsoid model gives ~6 x its 0-deg drag here.)"""
    v = Vehicle(VehicleVariant(lift_scale=0.0))
    hm = v.hydro_model
    rho, U, al = 1025.0, 5.0, math.radians(5.0)
    a, b = 0.5 * hm.coefficients["hull.length"].value, 0.5 * hm.coefficients["hull.diameter"].value
    cdc = hm.cross_flow_drag_coefficient
    half_rho_CD0_Af = -hm.damping["Xu|u|"].value
    nu = np.array([U * math.cos(al), 0.0, U * math.sin(al), 0.0, 0.0, 0.0])
    w = maneuvering_wrench(v.hydro.p.maneuvering, nu, v.data.qpos)
    drag = -(w[0] * math.cos(al) + w[2] * math.sin(al))
    ref = U * U * (half_rho_CD0_Af * math.cos(al) ** 3 + 0.5 * rho * cdc * math.pi * a * b * math.sin(al) ** 3)
    assert abs(drag - ref) <= 0.05 * ref, (drag, ref)
    w0 = maneuvering_wrench(v.hydro.p.maneuvering, np.array([U, 0, 0, 0, 0, 0.0]), v.data.qpos)
    assert drag / -w0[0] < 1.2  # 5 deg costs ~4 % more drag, not the ellipsoid model's 6 x


# -- the two kernel paths --------------------------------------------------------------------
@pytest.mark.parametrize("name", MANEUVERING)
def test_native_kernel_bit_identical_to_python(name: str) -> None:
    """Compiled and Python manoeuvring kernels: identical trajectories, bit for bit, through
    a manoeuvre with a current and the propulsion / water-inertia hooks in use."""
    a, b = Vehicle.load(name, native=True), Vehicle.load(name, native=False)
    if not a.native:
        pytest.skip("no C compiler: native stepper unavailable")
    U = 1.5 if name == "remus100" else 5.0
    for v in (a, b):
        v.reset(20.0, U)
        v.set_current([0.2, -0.1, 0.05])
        v.hydro.set_propulsion(0.5, 0.01)
        v.hydro.set_water_inertia_wrench([0.3, -0.2, 0.4, 0.01, -0.02, 0.03])
    for k in range(40):
        for v in (a, b):
            v.set_plane_command(0.1 if k < 20 else -0.1)
            v.step(20)
    assert np.array_equal(a.data.qpos, b.data.qpos) and np.array_equal(a.data.qvel, b.data.qvel)


def test_hooks_act_on_the_vehicle() -> None:
    """Propulsion hook: a thrust T from rest accelerates the REMUS at T / (m - X_udot) (surge
    barely couples); water-inertia hook: a heave force gives the heave response of M^-1."""
    var = VehicleVariant(gravity_mps2=0.0)
    v = Vehicle.load("remus100", var)
    v.reset_rest(depth_m=20.0)
    v.hydro.set_propulsion(2.0)
    v.step(20)
    s = v.marine_state()
    m_u = v.mass_kg + v.added_mass_frd[0, 0]
    assert s.u / (20 * v.dt) == pytest.approx(2.0 / m_u, rel=0.01)
    v = Vehicle.load("remus100", var)
    v.reset_rest(depth_m=20.0)
    v.hydro.set_water_inertia_wrench([0.0, 0.0, 3.0, 0.0, 0.0, 0.0])
    v.step(20)
    acc = np.linalg.solve(v.rigid_mass_frd + v.added_mass_frd, [0, 0, 3.0, 0, 0, 0])
    assert v.marine_state().w / (20 * v.dt) == pytest.approx(acc[2], rel=0.01)
    with pytest.raises(ValueError, match="wrench_frd"):
        v.hydro.set_water_inertia_wrench([1.0, 2.0])


def test_manoeuvring_forces_off_in_air() -> None:
    """Fully out of the water the manoeuvring model's forces and added mass vanish (submerged
    fraction 0): a vehicle 1 m above the surface falls at g (1 %) and keeps its surge speed."""
    v = Vehicle()
    v.set_state_frd(-1.0, 0.0, [5.0, 0, 0, 0, 0, 0])
    v.step(10)
    g = float(np.linalg.norm(v.model.opt.gravity))
    t = 10 * v.dt
    w_down = -float(v.data.qvel[v.ids["free_dof"] + 2])  # MuJoCo z up
    assert w_down == pytest.approx(g * t, rel=0.01)
    assert float(v.data.qvel[v.ids["free_dof"]]) == pytest.approx(5.0, rel=1e-9)


# -- bad input --------------------------------------------------------------------------------
def _copy_vehicle(tmp_path, name="remus100"):
    dst = tmp_path / name
    shutil.copytree(vehicle_dir(name), dst)
    return dst


@pytest.mark.parametrize("edit,match", [
    (lambda t: t.replace('Zwdot = { value = -35.5, unit = "kg", ', 'Zwdot = { value = -35.5, ', 1),
     r"added_mass\.Zwdot\.unit: expected a non-empty string"),
    (lambda t: t.replace('"Zw|w|" =', '"Zwx" =', 1), r"damping\.Zwx: expected a name"),
    (lambda t: t.replace('Mwdot = { value = -1.93,', 'Mwdot = { value = -1.5,', 1), r"symmetric"),
    (lambda t: t.replace('kind = "maneuvering"', 'kind = "potential"', 1), r"model.kind"),
    (lambda t: t.replace('hinge = "stern_plane"', 'hinge = "flap"', 1), r"hinge 'flap'"),
])
def test_bad_coefficient_file_names_file_and_key(tmp_path, edit, match) -> None:
    d = _copy_vehicle(tmp_path)
    p = d / "hydro.toml"
    p.write_text(edit(p.read_text()))
    with pytest.raises(VehicleFileError, match=match) as exc:
        Vehicle(scene=d / "scene.xml")
    assert "hydro.toml" in str(exc.value)


def test_scene_timestep_limit_is_a_named_error(tmp_path) -> None:
    d = _copy_vehicle(tmp_path)
    p = d / "scene.xml"
    p.write_text(p.read_text().replace('timestep="0.005"', 'timestep="0.02"'))
    with pytest.raises(TimestepError, match=r"scene.xml: option timestep = 0.02"):
        Vehicle(scene=p)


def test_servo_hinge_divergence_is_caught() -> None:
    v = Vehicle()
    v.reset(20.0, 5.0)
    v.data.qvel[v.ids["hinge_dof"]] = 500.0
    with pytest.raises(VehicleDiverged, match="hinge"):
        v.step(1)


# -- scenarios and the main job ------------------------------------------------------------
def test_scenario_vehicle_key(tmp_path) -> None:
    s = Scenario().with_values({"plant.vehicle": "remus100", "plant.speed_mps": 1.5})
    plant = MujocoPlant.from_scenario(s)
    assert plant.vehicle.name == "remus100"
    with pytest.raises(ScenarioError, match=r"plant\.vehicle: expected a shipped vehicle .*got 'nope'"):
        Scenario().with_values({"plant.vehicle": "nope"})


def test_main_job_holds_surge_speed_in_the_dive() -> None:
    """The main job (experiments/configs/depth_change.toml, eq.-13 MPC, 10 m dive at 10 s) on
    the default vehicle: surge within 3 % of 5 m/s throughout the dive (first 60 s), thrust
    held at trim.  (The ellipsoid vehicle fell to 2.8 m/s here: its incidence-drag artefact.)"""
    s = load_scenario(CONFIG_DIR / "depth_change.toml")
    s = s.with_values({"run.duration_s": 60.0})
    res = run_closed_loop(s, build_plant(s), build_controller(s), seed=0)
    assert res.error is None
    t, u, z = res.signals["t"], res.signals["surge_mps"], res.signals["depth_m"]
    assert z.max() > 29.0  # the dive happened
    dive = t >= 10.0
    assert np.max(np.abs(u[dive] - 5.0)) <= 0.03 * 5.0


def test_step_response_comparison_records() -> None:
    """validation.json's step_response record: the default vehicle beside eq. 13 (small step,
    near-linear: depth change within 10 %, pitch within 2 %), the REMUS beside Prestero's own
    depth-plane equations (same trim to 1e-3 rad)."""
    c = step_response_comparison(Vehicle(), 5.0, -0.002, duration_s=5.0)
    d = c.as_dict()
    assert set(d) >= {"depth_change_m", "pitch_max_rad", "speed_min_mps", "reference_depth_change_m"}
    assert c.reference_source == "eq. 13"
    assert d["depth_change_m"] == pytest.approx(d["reference_depth_change_m"], rel=0.10)
    assert d["pitch_max_rad"] == pytest.approx(d["reference_pitch_max_rad"], rel=0.02)
    r = step_response_comparison(Vehicle.load("remus100"), 1.5, -math.radians(1.0), duration_s=3.0)
    assert "Prestero" in r.reference_source
    assert r.simulated.depth_change_m == pytest.approx(r.reference_depth_change_m, rel=0.15)


# -- variants change any physical quantity ------------------------------------------------
def test_variants_change_physical_quantities() -> None:
    """Mass, inertia, CG, plane position and any coefficient, through MjSpec / the coefficient
    file; each checked on the quantity it must change (derivatives from the linearisation)."""
    U = 1.5
    base = Vehicle.load("remus100")
    d0 = depth_plane_derivatives(base, U)
    v = Vehicle.load("remus100", VehicleVariant(mass_scale=1.1, inertia_scale=1.2, xg_m=0.01))
    assert v.mass_kg == pytest.approx(1.1 * base.mass_kg, rel=1e-12)
    assert v.buoyancy_N - v.weight_N == pytest.approx(base.buoyancy_N - base.weight_N, abs=1e-9)
    assert v.r_bg_frd[0] == pytest.approx(0.01, abs=1e-9)
    assert v.r_bg_frd[2] == pytest.approx(base.r_bg_frd[2], rel=1e-9)
    # about the CG the inertia scales by 1.1 x 1.2 (the CB-CG offset moves it a little about the CB)
    assert v.rigid_mass_frd[4, 4] == pytest.approx(1.32 * base.rigid_mass_frd[4, 4], rel=2e-3)
    # a coefficient: body lift Z_uw -28.6 kg/m as Table C.4 has it (instead of -18.96)
    v = Vehicle.load("remus100", VehicleVariant(coefficients=(("damping.Zuw", -28.6),)))
    d1 = depth_plane_derivatives(v, U)
    assert d1["Z_w"] - d0["Z_w"] == pytest.approx((-28.6 + 18.96) * U, rel=1e-6)
    assert v.hydro_model.damping["Zuw"].source.startswith("VehicleVariant override")
    # the plane moved forward to x = -0.5 m: its moment arm, hence M_delta = K x U^2
    v = Vehicle.load("remus100", VehicleVariant(plane_x_m=-0.5))
    d2 = depth_plane_derivatives(v, U)
    assert d2["M_delta"] == pytest.approx(9.64 * 0.5 * U * U, rel=1e-3)
    assert d2["Z_delta"] == pytest.approx(d0["Z_delta"], rel=1e-9)
    with pytest.raises(VehicleFileError, match=r"damping\.Zxx: expected a value of the file"):
        Vehicle.load("remus100", VehicleVariant(coefficients=(("damping.Zxx", 1.0),)))
    with pytest.raises(TypeError, match="coefficients"):
        VehicleVariant(coefficients=(("damping.Zuw", "x"),))


# -- Kirchhoff oracle: impulses ------------------------------------------------------------
def _impulse_drift(name: str, dt: float, nu0: np.ndarray, T: float = 10.0) -> tuple[float, float]:
    """Largest drift of the world-frame linear and angular impulse (Kirchhoff's, of rigid body
    plus added mass) over T in an ideal fluid, relative to their initial size."""
    var = VehicleVariant(gravity_mps2=0.0, drag_scale=0.0, lift_scale=0.0, timestep_s=dt)
    v = Vehicle.load(name, var)
    M = v.rigid_mass_frd + v.added_mass_frd
    v.set_state_frd(20.0, 0.0, nu0)

    def impulses() -> tuple[np.ndarray, np.ndarray]:
        s = v.marine_state()
        nu = np.array([s.u, s.v, s.w, s.p, s.q, s.r])
        R = frames.rotmat_from_quat_wxyz(s.quat_nb_wxyz)
        P = R @ (M[:3] @ nu)
        return P, R @ (M[3:] @ nu) + np.cross(s.position_ned_m, P)

    P0, H0 = impulses()
    L = 0.5 * v.hydro_model.hull.length_m
    dP = dH = 0.0
    for _ in range(int(round(T / 0.1))):
        v.step(int(round(0.1 / dt)))
        P, H = impulses()
        dP = max(dP, float(np.linalg.norm(P - P0)) / float(np.linalg.norm(P0)))
        dH = max(dH, float(np.linalg.norm(H - H0)) / (float(np.linalg.norm(H0)) + L * float(np.linalg.norm(P0))))
    return dP, dH


@pytest.mark.parametrize("name", vehicle_names())
def test_ideal_fluid_conserves_kirchhoff_impulses(name: str) -> None:
    """Gravity, drag and lift off: the world-frame linear and angular impulse of rigid body +
    added mass (Kirchhoff's equations' conserved quantities) drift < 2 % over a 10 s tumble
    from u = 1 m/s, q = 0.2 rad/s, w = 0.1 m/s, at first order in the step (halving it at least
    roughly halves the drift)."""
    nu0 = np.array([1.0, 0.0, 0.1, 0.0, 0.2, 0.0])
    dt0 = Vehicle.load(name).dt
    p1, h1 = _impulse_drift(name, dt0, nu0)
    p2, h2 = _impulse_drift(name, dt0 / 2, nu0)
    assert p1 < 0.02 and h1 < 0.02, (p1, h1)
    assert p2 <= 0.6 * p1 and h2 <= 0.6 * h1, (p1, p2, h1, h2)
