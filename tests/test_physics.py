"""Physics verification of the MuJoCo vehicle against closed-form references (issue 3, sec. 6).

Every expected value is derived from the loaded model (masses, inertia, added mass,
volume, CG-CB distance, fluid coefficients), never hard-coded, so the tests stay valid
when the calibration changes the numbers in models/auv.xml.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auvsim.plant import frames
from auvsim.plant.vehicle import Vehicle, VehicleVariant
from auvsim.plant.vehicles import vehicle_names

DEPTH = 20.0  # m: deep enough that the surface never matters
#: The MuJoCo-ellipsoid-fluid-model vehicle: tests of that model's own formulas use it.
ELLIPSOID = "auv_ellipsoid"


def _nu_frd(v: Vehicle) -> np.ndarray:
    s = v.marine_state()
    return np.array([s.u, s.v, s.w, s.p, s.q, s.r])


def _total_mass_frd(v: Vehicle) -> np.ndarray:
    return v.rigid_mass_frd + v.added_mass_frd


# ---------------------------------------------------------------------------------------
def test_neutral_vehicle_at_rest_stays_put() -> None:
    """Neutral, at rest, no current: CB drift < 1 mm in 60 s."""
    v = Vehicle(VehicleVariant(net_buoyancy_N=0.0))
    assert math.isclose(v.buoyancy_N, v.weight_N, rel_tol=1e-12)
    # level and plane at 0, not the trimmed rest attitude: the servo droop and the tiny CG
    # offset left by rounding move it a little (~1e-6 m), a wrong buoyancy or CB would a lot
    v.reset_rest(depth_m=DEPTH)
    p0 = v.marine_state().position_ned_m
    v.step(int(round(60.0 / v.dt)))
    s = v.marine_state()
    assert math.isclose(s.t, 60.0, abs_tol=1e-9)
    assert np.linalg.norm(s.position_ned_m - p0) < 1e-3


def test_small_pitch_offset_period() -> None:
    """Pitch oscillation period = 2 pi / sqrt(W BG [M^-1]_qq), M = M_RB + M_A (within 2 %).

    With B = W acting at the CB (body origin) and W at the CG, the only stiffness of the
    linearised (surge, heave, pitch) system is the restoring moment W*BG in pitch, so the
    natural frequency is omega^2 = W BG (M^-1)_qq with M the 6x6 rigid + added mass at the CB
    (couplings through m z_G and Z_qdot included).  MuJoCo's fluid model adds only weak
    quadratic damping at this amplitude.
    """
    v = Vehicle(VehicleVariant(net_buoyancy_N=0.0))
    r_bg = v.r_bg_frd
    bg = float(np.linalg.norm(r_bg))
    assert r_bg[2] > 0.0  # CG below CB
    theta_eq = math.atan2(-r_bg[0], r_bg[2])
    M = _total_mass_frd(v)
    omega = math.sqrt(v.weight_N * bg * np.linalg.inv(M)[4, 4])
    T_ref = 2.0 * math.pi / omega
    v.reset_rest(depth_m=DEPTH, pitch_rad=theta_eq + 0.03)
    n_per = int(round(T_ref / v.dt))
    t, q = [], []
    for _ in range(int(3.2 * n_per)):
        v.step(1)
        s = v.marine_state()
        t.append(s.t)
        q.append(s.q)
    t_arr, q_arr = np.array(t), np.array(q)
    up = np.nonzero((q_arr[:-1] < 0.0) & (q_arr[1:] >= 0.0))[0]
    assert len(up) >= 3
    tc = t_arr[up] - q_arr[up] * (t_arr[up + 1] - t_arr[up]) / (q_arr[up + 1] - q_arr[up])
    T_sim = float(np.mean(np.diff(tc)))
    assert abs(T_sim - T_ref) / T_ref < 0.02, (T_sim, T_ref)
    # and the added inertia matters: the rigid-body-only period is clearly different
    T_rigid = 2.0 * math.pi / math.sqrt(v.weight_N * bg * np.linalg.inv(v.rigid_mass_frd)[4, 4])
    assert abs(T_sim - T_rigid) / T_rigid > 0.1


@pytest.mark.parametrize("pitch_deg", [0.0, 30.0])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_step_force_acceleration(axis: int, pitch_deg: float) -> None:
    """From rest, a force F along body axis k at the CB: body acceleration = M^-1 [F e_k; 0]
    with M = M_RB + M_A (6x6 at the CB), within 1 %, at 0 and 30 deg pitch.

    For surge and heave this is F/(m + m_A,kk) to within the small m z_G / Z_qdot couplings
    (asserted too).  For sway the force at the CB, above the CG, also rolls the vehicle
    (roll inertia is tiny), which makes the sway response ~(m z_G)^2/(I_xx M_vv) faster than
    F/(m + m_A,vv): the full 6x6 form is the closed-form reference.  Gravity (and buoyancy) is
    off so the attitude needs no equilibrium; the acceleration is measured through the
    integrator, as the body-frame velocity change over 20 steps.
    """
    v = Vehicle(VehicleVariant(gravity_mps2=0.0))
    theta = math.radians(pitch_deg)
    v.reset_rest(depth_m=DEPTH, pitch_rad=theta)
    F = 5.0  # N
    f_frd = np.zeros(3)
    f_frd[axis] = F
    R_nb = frames.rotmat_from_quat_wxyz(v.marine_state().quat_nb_wxyz)
    f_world_mj = frames.vec_ned_to_mj(R_nb @ f_frd)
    d = v.data
    b = v.ids["free_dof"]
    n = 20
    d.qfrc_applied[:] = 0.0
    d.qfrc_applied[b:b + 3] = f_world_mj  # a force at the CB = free joint's reference point
    v.step(n)
    d.qfrc_applied[:] = 0.0
    acc_sim = _nu_frd(v) / (n * v.dt)
    M = _total_mass_frd(v)
    acc_ref = np.linalg.solve(M, np.concatenate([f_frd, np.zeros(3)]))
    assert abs(acc_sim[axis] - acc_ref[axis]) / abs(acc_ref[axis]) < 0.01, (acc_sim, acc_ref)
    # induced rotation (coupling) agrees too, relative to the translational response
    assert np.max(np.abs(acc_sim[3:] - acc_ref[3:])) < 0.01 * abs(acc_ref[axis]) + 0.01 * np.max(
        np.abs(acc_ref[3:]))
    m_eff = v.mass_kg + v.added_mass_frd[axis, axis]
    # coupling of this axis to pitch through M (m z_G, Z_qdot): small for a physical hull, not
    # for the default vehicle's eq.-13 Z_qdot (models/auv/README.md)
    small = M[axis, 4] ** 2 / (M[axis, axis] * M[4, 4]) < 2e-3
    if axis != 1 and small:
        assert abs(acc_sim[axis] - F / m_eff) / (F / m_eff) < 0.01
    else:
        assert acc_sim[axis] > F / m_eff  # the roll coupling described above
    # the rigid mass alone would be far off for sway/heave (added mass ~ displaced mass)
    if axis > 0:
        assert abs(acc_sim[axis] - F / v.mass_kg) / (F / v.mass_kg) > 0.3


# ---------------------------------------------------------------------------------------
def _kirchhoff_rhs(M: np.ndarray):
    Minv = np.linalg.inv(M)

    def f(_t: float, nu: np.ndarray) -> np.ndarray:
        p = M @ nu
        v, w = nu[:3], nu[3:]
        return Minv @ np.concatenate([-np.cross(w, p[:3]), -np.cross(w, p[3:]) - np.cross(v, p[:3])])

    return f


def _ideal_fluid_run(dt: float, nu0: np.ndarray, T: float, name: str | None = None
                     ) -> tuple[np.ndarray, float, np.ndarray]:
    var = VehicleVariant(gravity_mps2=0.0, drag_scale=0.0, lift_scale=0.0, timestep_s=dt)
    v = Vehicle(var) if name is None else Vehicle.load(name, var)
    M = _total_mass_frd(v)
    v.set_state_frd(DEPTH, 0.0, nu0)
    E0 = 0.5 * nu0 @ M @ nu0
    n_sub = int(round(0.1 / dt))
    drift = 0.0
    for _ in range(int(round(T / 0.1))):
        v.step(n_sub)
        nu = _nu_frd(v)
        drift = max(drift, abs(0.5 * nu @ M @ nu - E0) / E0)
    return _nu_frd(v), drift, M


@pytest.mark.parametrize("name", vehicle_names())
def test_ideal_fluid_kirchhoff_energy_and_convergence(name: str) -> None:
    """Gravity, drag and lift off: Kirchhoff's equations conserve T = 1/2 nu^T (M_RB + M_A) nu.

    Every shipped vehicle, whichever hydrodynamics model (the manoeuvring model's C_A terms
    and MuJoCo's per-geom ellipsoid terms alike).  From u = 1 m/s with q = 0.2 rad/s the
    Munk moment tumbles the vehicle within 10 s.  Energy drift at the default step < 3 %, at
    least halving with the step; body velocities converge to a tight scipy integration of
    Kirchhoff's equations at first order.
    """
    dt0 = Vehicle.load(name).dt
    nu0 = np.array([1.0, 0.0, 0.0, 0.0, 0.2, 0.0])
    T = 10.0
    nu1, drift1, M = _ideal_fluid_run(dt0, nu0, T, name)
    nu2, drift2, _ = _ideal_fluid_run(dt0 / 2, nu0, T, name)
    ref = solve_ivp(_kirchhoff_rhs(M), (0.0, T), nu0, method="DOP853", rtol=1e-11, atol=1e-12)
    nu_ref = ref.y[:, -1]
    # the reference really tumbles (the test is demanding): pitch rate changes sign/size
    q_ref = solve_ivp(_kirchhoff_rhs(M), (0.0, T), nu0, method="DOP853", rtol=1e-10,
                      atol=1e-12, dense_output=True).sol(np.linspace(0, T, 201))[4]
    assert q_ref.max() > 2.0 * nu0[4]
    assert drift1 < 0.03, drift1
    assert drift2 <= 0.55 * drift1, (drift1, drift2)
    e1 = np.linalg.norm(nu1 - nu_ref) / np.linalg.norm(nu_ref)
    e2 = np.linalg.norm(nu2 - nu_ref) / np.linalg.norm(nu_ref)
    assert e2 <= 0.6 * e1, (e1, e2)


def test_added_mass_matrix_is_mujocos_kinetic_energy() -> None:
    """The lumped M_A reproduces sum_g 1/2 nu_g^T M_g nu_g over MuJoCo's fluid geoms, with the
    geom velocities from mj_objectVelocity (an independent route to the geom frames)."""
    v = Vehicle.load(ELLIPSOID)
    m = v.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(7)
    M_A = v.added_mass_mj
    for _ in range(5):
        d.qpos[:] = m.qpos0
        q = rng.normal(size=4)
        d.qpos[3:7] = q / np.linalg.norm(q)
        d.qvel[:6] = rng.normal(size=6)
        d.qvel[6:] = 0.0
        mujoco.mj_forward(m, d)
        R = d.xmat[v.ids["body"]].reshape(3, 3)
        nu = np.concatenate([R.T @ d.qvel[:3], d.qvel[3:6]])
        T_lumped = 0.5 * nu @ M_A @ nu
        T_geoms = 0.0
        for g in range(m.ngeom):
            fl = m.geom_fluid[g]
            if fl[0] == 0.0:
                continue
            vel = np.zeros(6)
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, g, vel, 1)  # [w; v] local
            T_geoms += 0.5 * m.opt.density * (fl[6:9] @ vel[3:] ** 2 + fl[9:12] @ vel[:3] ** 2)
        assert math.isclose(T_lumped, T_geoms, rel_tol=1e-10)


def test_hull_virtual_mass_matches_lamb_spheroid() -> None:
    """MuJoCo's hull virtual masses equal Lamb's prolate-spheroid coefficients (Lamb 1932,
    art. 373; Fossen 2021 sec. 8.4.2): k1 = a0/(2-a0), k2 = b0/(2-b0), k' inertia."""
    v = Vehicle.load(ELLIPSOID)
    m = v.model
    g = v.ids["hull_geom"]
    a, b, c = (float(x) for x in m.geom_size[g])
    assert math.isclose(b, c)
    e = math.sqrt(1.0 - (b / a) ** 2)
    L = math.log((1 + e) / (1 - e))
    a0 = 2 * (1 - e * e) / e ** 3 * (0.5 * L - e)
    b0 = 1 / e ** 2 - (1 - e * e) / (2 * e ** 3) * L
    k1, k2 = a0 / (2 - a0), b0 / (2 - b0)
    kp = e ** 4 * (b0 - a0) / ((2 - e * e) * (2 * e * e - (2 - e * e) * (b0 - a0)))
    rho = m.opt.density
    m_disp = rho * 4.0 / 3.0 * math.pi * a * b * c
    Iy_disp = m_disp * (a * a + b * b) / 5.0
    fl = m.geom_fluid[g]
    assert math.isclose(rho * fl[6], k1 * m_disp, rel_tol=1e-3)
    assert math.isclose(rho * fl[7], k2 * m_disp, rel_tol=1e-3)
    assert math.isclose(rho * fl[10], kp * Iy_disp, rel_tol=1e-3)


# ---------------------------------------------------------------------------------------
def _heave_drag_coefficients(v: Vehicle) -> tuple[float, float]:
    """Closed-form drag law for pure motion along body z (MuJoCo ellipsoid model [M]):
    F = rho |w| w sum_g (c_blunt A_proj + c_slender (A_max - A_proj)) + w sum_g beta 3 pi D_g,
    A_proj = pi s_i s_j of the two semi-axes normal to the motion, A_max = pi d_max d_mid,
    D_g = 2/3 (s0 + s1 + s2).  Kutta and Magnus terms vanish along a principal axis at rest."""
    m = v.model
    mujoco.mj_kinematics(m, d := mujoco.MjData(m))
    R_WB = d.xmat[v.ids["body"]].reshape(3, 3)
    k2 = k1 = 0.0
    for g in range(m.ngeom):
        fl = m.geom_fluid[g]
        if fl[0] == 0.0:
            continue
        s = m.geom_size[g]
        R_Bg = R_WB.T @ d.geom_xmat[g].reshape(3, 3)
        zg = R_Bg.T @ np.array([0.0, 0.0, 1.0])
        k = int(np.argmax(np.abs(zg)))
        assert abs(abs(zg[k]) - 1.0) < 1e-12  # geoms aligned with the body axes
        i, j = [x for x in range(3) if x != k]
        A_proj = math.pi * s[i] * s[j]
        srt = sorted(s)
        A_max = math.pi * srt[2] * srt[1]
        k2 += m.opt.density * (fl[1] * A_proj + fl[2] * (A_max - A_proj))
        k1 += m.opt.viscosity * 3.0 * math.pi * (2.0 / 3.0) * float(sum(s))
    return k2, k1


def test_heavy_vehicle_sinks_at_terminal_speed() -> None:
    """A vehicle 0.5 % heavy sinks at w_t solving k2 w^2 + k1 w = W - B (drag law above), 2 %.

    It is measured after ten time constants of the linearised approach to w_t,
    tau = (m + m_A,w) / (k1 + 2 k2 w_t), so the check holds whatever the vehicle's size.
    """
    dW = 0.005 * Vehicle.load(ELLIPSOID).weight_N
    v = Vehicle.load(ELLIPSOID, VehicleVariant(net_buoyancy_N=-dW))
    assert math.isclose(v.weight_N - v.buoyancy_N, dW, rel_tol=1e-9)
    k2, k1 = _heave_drag_coefficients(v)
    w_t = (-k1 + math.sqrt(k1 * k1 + 4.0 * k2 * dW)) / (2.0 * k2)
    tau = (v.mass_kg + float(v.added_mass_frd[2, 2])) / (k1 + 2.0 * k2 * w_t)
    v.reset_rest(depth_m=DEPTH)
    v.step(int(round(10.0 * tau / v.dt)))
    s1 = v.marine_state()
    v.step(int(round(2.0 / v.dt)))
    s2 = v.marine_state()
    w_sink = (s2.z - s1.z) / (s2.t - s1.t)  # NED vertical speed of the CB
    assert abs(w_sink - w_t) / w_t < 0.02, (w_sink, w_t)
    assert abs(s2.theta) < 0.1  # it sinks nearly level


def test_trimmed_vehicle_holds_depth() -> None:
    """Trimmed level flight (plane held at trim): depth within 1 cm and speed within 0.1 %
    of the trim for 60 s, and the trim pitch/plane satisfy the steady-state equations."""
    v = Vehicle()
    U = 5.0
    v.reset(depth_m=DEPTH, speed_mps=U)
    tr = v.trim(U, DEPTH)
    assert tr.residual < 1e-8
    s0 = v.marine_state()
    assert math.isclose(s0.theta, tr.pitch_rad, abs_tol=1e-12)
    zs = []
    for _ in range(60):
        v.step(int(round(1.0 / v.dt)))
        s = v.marine_state()
        zs.append(s.z)
        assert abs(s.delta_cmd - tr.delta_cmd_rad) < 1e-12
    s = v.marine_state()
    assert max(abs(z - DEPTH) for z in zs) < 0.01
    assert abs(s.u - U) / U < 1e-3
    assert abs(s.theta - tr.pitch_rad) < 1e-3
    assert tr.thrust_N > 0.0


def test_small_perturbation_follows_fd_linearisation() -> None:
    """A 0.01 rad pitch offset from trim (5 m/s, plane held at trim) evolves, for 30 s, as
    the one-step linearisation mjd_transitionFD (taken inside Vehicle.physics()) predicts:
    pitch and depth deviations within 5 % (about 1.5 % here: the rest is nonlinearity).  Ties the nonlinear
    simulation to the linearisation the eq. 13 comparison uses."""
    U = 5.0
    ref, per = Vehicle(), Vehicle()
    tr = ref.trim(U, DEPTH)
    ref.reset(depth_m=DEPTH, speed_mps=U)
    per.reset(depth_m=DEPTH, speed_mps=U, pitch_rad=tr.pitch_rad + 0.01)
    m, d = ref.model, ref.data
    nx = 2 * m.nv + m.na
    A = np.zeros((nx, nx))
    with ref.physics():
        mujoco.mjd_transitionFD(m, d, 1e-6, True, A, None, None, None)
    dx0 = np.zeros(nx)
    mujoco.mj_differentiatePos(m, dx0[:m.nv], 1.0, d.qpos, per.data.qpos)
    n = int(round(30.0 / ref.dt))
    dx_lin = np.linalg.matrix_power(A, n) @ dx0
    ref.step(n)
    per.step(n)
    dq = np.zeros(m.nv)
    mujoco.mj_differentiatePos(m, dq, 1.0, ref.data.qpos, per.data.qpos)
    b = ref.ids["free_dof"]
    # pitch: rotation about body y (tangent space), depth: world z (both MuJoCo axes)
    assert abs(dx0[b + 4]) == pytest.approx(0.01, rel=1e-6)
    assert abs(dq[b + 2]) > 0.1  # the offset really moved the vehicle (m)
    assert abs(dq[b + 4] - dx_lin[b + 4]) < 0.05 * abs(dx_lin[b + 4]), (dq[b + 4], dx_lin[b + 4])
    assert abs(dq[b + 2] - dx_lin[b + 2]) < 0.05 * abs(dx_lin[b + 2]), (dq[b + 2], dx_lin[b + 2])


def test_dt_halving_changes_manoeuvre_under_one_percent() -> None:
    """Standard manoeuvre: from trim at 5 m/s, a stern-plane doublet of 0.05 rad (2 s up,
    2 s down, then back to trim), 20 s.  Halving the physics step changes the depth
    trajectory by < 1 % of its largest excursion (README: ~0.1 %)."""
    dt0 = Vehicle().dt

    def manoeuvre(dt: float) -> np.ndarray:
        v = Vehicle(VehicleVariant(timestep_s=dt))
        v.reset(depth_m=40.0, speed_mps=5.0)
        tr = v.trim(5.0, 40.0)
        zs = []
        n = int(round(0.1 / dt))
        for k in range(200):
            if k == 10:
                v.set_plane_command(tr.delta_cmd_rad + 0.05)
            if k == 30:
                v.set_plane_command(tr.delta_cmd_rad - 0.05)
            if k == 50:
                v.set_plane_command(tr.delta_cmd_rad)
            v.step(n)
            zs.append(v.marine_state().z)
        return np.array(zs)

    z1, z2 = manoeuvre(dt0), manoeuvre(dt0 / 2)
    span = float(np.max(np.abs(z1 - 40.0)))
    assert span > 1.0  # the manoeuvre moves the vehicle
    assert float(np.max(np.abs(z1 - z2))) / span < 0.01


# ---------------------------------------------------------------------------------------
# Wider coverage: more initial conditions, a finer step, more speeds and attitudes.
@pytest.mark.parametrize("nu0", [
    [0.5, 0.0, 0.0, 0.0, 0.1, 0.0],
    [1.0, 0.0, 0.1, 0.0, -0.2, 0.0],
    [1.0, 0.1, 0.0, 0.05, 0.1, 0.1],  # with lateral motion: roll/yaw added inertia too
])
def test_ideal_fluid_convergence_three_steps(nu0: list[float]) -> None:
    """Kirchhoff energy drift and velocity error at dt, dt/2, dt/4: both first order."""
    dt0 = Vehicle().dt
    nu0a = np.array(nu0)
    runs = [_ideal_fluid_run(dt0 / k, nu0a, 10.0) for k in (1, 2, 4)]
    M = runs[0][2]
    nu_ref = solve_ivp(_kirchhoff_rhs(M), (0.0, 10.0), nu0a, method="DOP853", rtol=1e-11,
                       atol=1e-12).y[:, -1]
    errs = [np.linalg.norm(nu - nu_ref) / np.linalg.norm(nu_ref) for nu, _, _ in runs]
    drifts = [dr for _, dr, _ in runs]
    assert drifts[0] < 0.03
    for i in (1, 2):
        assert drifts[i] <= 0.6 * drifts[i - 1], drifts
        assert errs[i] <= 0.6 * errs[i - 1], errs


@pytest.mark.parametrize("speed", [1.5, 3.0, 5.0])
def test_trimmed_vehicle_holds_depth_across_speeds(speed: float) -> None:
    v = Vehicle()
    v.reset(depth_m=DEPTH, speed_mps=speed)
    v.step(int(round(60.0 / v.dt)))
    s = v.marine_state()
    assert abs(s.z - DEPTH) < 0.01
    assert abs(s.u - speed) / speed < 1e-3


@pytest.mark.parametrize("pitch_deg", [-45.0, 60.0, 89.0])
def test_step_force_heave_steep_attitudes(pitch_deg: float) -> None:
    """Heave step force at steep attitudes: the world-frame linear block R M_A R^T is far from
    diagonal here, so a frame error in the mass-matrix term would show."""
    v = Vehicle(VehicleVariant(gravity_mps2=0.0))
    v.reset_rest(depth_m=DEPTH, pitch_rad=math.radians(pitch_deg))
    f_frd = np.array([0.0, 0.0, 5.0])
    R_nb = frames.rotmat_from_quat_wxyz(v.marine_state().quat_nb_wxyz)
    b = v.ids["free_dof"]
    v.data.qfrc_applied[b:b + 3] = frames.vec_ned_to_mj(R_nb @ f_frd)
    v.step(20)
    v.data.qfrc_applied[:] = 0.0
    acc = _nu_frd(v) / (20 * v.dt)
    acc_ref = np.linalg.solve(_total_mass_frd(v), np.concatenate([f_frd, np.zeros(3)]))
    assert abs(acc[2] - acc_ref[2]) / acc_ref[2] < 0.01
    assert abs(acc[0]) < 0.01 * acc_ref[2]  # no spurious surge from a mis-rotated block


@pytest.mark.parametrize("net_N,speed", [(-3.0, 3.0), (3.0, 2.0)])
def test_trim_of_heavy_and_light_vehicle(net_N: float, speed: float) -> None:
    """Off-neutral trim: heavy -> nose up and plane up (hydrodynamic lift carries W - B),
    light -> nose and plane down; the trimmed vehicle holds depth and pitch for 30 s.
    (The ellipsoid vehicle: the default vehicle's eq.-13 coefficients include a destabilising
    residual body lift, so the plane's sign at trim is not this simple there.)"""
    v = Vehicle.load(ELLIPSOID, VehicleVariant(net_buoyancy_N=net_N))
    tr = v.trim(speed, DEPTH)
    assert np.sign(tr.pitch_rad) == -np.sign(net_N)
    assert np.sign(tr.delta_rad) == -np.sign(net_N)
    v.reset(depth_m=DEPTH, speed_mps=speed)
    v.step(int(round(30.0 / v.dt)))
    s = v.marine_state()
    assert abs(s.z - DEPTH) < 1e-3
    assert abs(s.theta - tr.pitch_rad) < 1e-4
