"""Vehicle-level checks: variants, current (relative velocity), servo, surface, divergence,
linearisation hook.  Expected values come from the loaded model or closed forms."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from auvsim.paths import MODELS_SCENE
from auvsim.plant.hydrodynamics import submerged_fraction
from auvsim.plant.vehicle import Vehicle, VehicleDiverged, VehicleVariant
from auvsim.plant import frames
from auvsim.plant.trim import TrimError

DEPTH = 30.0


@pytest.fixture(scope="module")
def nominal() -> Vehicle:
    return Vehicle()


# -- variants ------------------------------------------------------------------------------
@pytest.mark.parametrize("field,value", [
    ("drag_scale", -1.0), ("lift_scale", float("nan")), ("added_mass_scale", -0.1),
    ("plane_effectiveness", -2.0), ("servo_timeconst_s", 0.0), ("servo_rate_limit_rad_s", -1.0),
    ("timestep_s", 0.02), ("gravity_mps2", -9.81), ("zgb_m", 3.0), ("net_buoyancy_N", float("inf")),
    ("integrator", "RK4"),
])
def test_bad_variant_names_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        VehicleVariant(**{field: value})


def test_variant_type_error_names_field() -> None:
    with pytest.raises(TypeError, match="drag_scale"):
        VehicleVariant(drag_scale="1.0")  # type: ignore[arg-type]


def test_variants_edit_the_model(nominal: Vehicle) -> None:
    m0 = nominal.model
    v = Vehicle(VehicleVariant(net_buoyancy_N=-3.0, zgb_m=0.05, added_mass_scale=1.5,
                               drag_scale=0.5, lift_scale=2.0, plane_effectiveness=0.5,
                               servo_timeconst_s=0.2, servo_rate_limit_rad_s=0.3,
                               timestep_s=0.004, gravity_mps2=9.7))
    m = v.model
    assert math.isclose(v.buoyancy_N - v.weight_N, -3.0, rel_tol=1e-9)
    assert math.isclose(v.r_bg_frd[2], 0.05, rel_tol=1e-9)
    assert math.isclose(v.r_bg_frd[0], nominal.r_bg_frd[0], abs_tol=1e-12)
    np.testing.assert_allclose(v.added_mass_frd, 1.5 * nominal.added_mass_frd, rtol=1e-12)
    assert math.isclose(v.mass_kg, nominal.mass_kg)
    plane = {m.geom("plane_port").id, m.geom("plane_stbd").id}
    for g in range(m.ngeom):
        if m0.geom_fluid[g, 0] == 0.0:
            continue
        np.testing.assert_allclose(m.geom_fluid[g, 1:4], 0.5 * m0.geom_fluid[g, 1:4])
        kutta = 2.0 * m0.geom_fluid[g, 4] * (0.5 if g in plane else 1.0)
        assert math.isclose(m.geom_fluid[g, 4], kutta)
    assert math.isclose(m.opt.viscosity, 0.5 * m0.opt.viscosity)
    assert math.isclose(v.servo_timeconst_s, 0.2)
    assert math.isclose(v.plane_rate_limit_rad_s, 0.3)
    assert math.isclose(v.dt, 0.004)
    assert math.isclose(float(np.linalg.norm(m.opt.gravity)), 9.7)
    # the nominal model is untouched (variants never share a model)
    assert m0.opt.timestep != m.opt.timestep


def test_reset_bad_input_names_parameter(nominal: Vehicle) -> None:
    with pytest.raises(ValueError, match="depth_m"):
        nominal.reset(depth_m=-1.0, speed_mps=2.0)
    with pytest.raises(ValueError, match="speed_mps"):
        nominal.reset(depth_m=10.0, speed_mps=float("nan"))
    with pytest.raises(ValueError, match="delta_rad"):
        nominal.reset(depth_m=10.0, speed_mps=2.0, delta_rad=1.0)
    with pytest.raises(ValueError, match="current_ned_mps"):
        nominal.set_current([1.0, 0.0])
    with pytest.raises(ValueError, match="n must"):
        nominal.step(-1)


# -- current -------------------------------------------------------------------------------
def test_uniform_current_is_galilean() -> None:
    """A uniform current changes nothing relative to the water (drag, lift and both added-mass
    terms use relative velocity): the marine state of a plane manoeuvre is the same with and
    without current, and the position differs by current * t."""
    c = np.array([0.4, -0.3, 0.05])

    def run(current: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v = Vehicle()
        v.set_current(current)
        v.reset(depth_m=DEPTH, speed_mps=3.0)
        tr = v.trim(3.0, DEPTH)
        rows, pos = [], []
        for k in range(60):
            if k == 5:
                v.set_plane_command(tr.delta_cmd_rad + 0.1)
            if k == 25:
                v.set_plane_command(tr.delta_cmd_rad - 0.1)
            v.step(20)
            s = v.marine_state()
            rows.append([s.theta, s.w, s.q, s.u, s.v, s.delta, s.phi, s.psi])
            pos.append(s.position_ned_m)
        return np.array(rows), np.array(pos)

    a, pa = run(np.zeros(3))
    b, pb = run(c)
    assert np.ptp(a[:, 0]) > 0.1  # the manoeuvre pitches the vehicle
    np.testing.assert_allclose(b, a, atol=1e-7)
    t = 0.1 * np.arange(1, 61)[:, None]
    np.testing.assert_allclose(pb - pa, t * c[None, :], atol=1e-6)


# -- servo ---------------------------------------------------------------------------------
def test_servo_lag_and_rate_limit(nominal: Vehicle) -> None:
    """Small step: first-order lag with the model's time constant.  Large step: the plane
    moves at the rate limit, never faster.  Both read the actual hinge angle."""
    v = nominal
    tau, rate = v.servo_timeconst_s, v.plane_rate_limit_rad_s
    # small step (inside the linear band r * tau): the filtered setpoint (MuJoCo act, exact
    # discretisation) is A (1 - exp(-t/tau)); the hinge follows it through the stiff position
    # loop (lag ~ 2/omega_n ~ 0.03 s) and settles within the hinge-moment droop.
    v.reset_rest(depth_m=DEPTH)
    A = 0.2 * rate * tau
    v.set_plane_command(A)
    t, dl, ac = [], [], []
    for _ in range(int(round(8 * tau / v.dt))):
        v.step(1)
        s = v.marine_state()
        t.append(s.t)
        dl.append(s.delta)
        ac.append(float(v.data.act[v.ids["servo_act"]]))
    t_arr, d_arr, a_arr = np.array(t), np.array(dl), np.array(ac)
    ref = A * (1.0 - np.exp(-t_arr / tau))
    np.testing.assert_allclose(a_arr, ref, atol=1e-12 + 1e-9 * A)
    assert np.max(np.abs(d_arr - ref)) < 0.2 * A
    assert abs(d_arr[-1] - A) < 0.05 * A
    # large step: slope limited to the rate limit; reaches the command
    v.reset_rest(depth_m=DEPTH)
    big = 0.3
    v.set_plane_command(big)
    prev, max_rate = 0.0, 0.0
    for _ in range(int(round(1.0 / v.dt))):
        v.step(1)
        dnow = v.marine_state().delta
        max_rate = max(max_rate, (dnow - prev) / v.dt)
        prev = dnow
    assert max_rate <= rate * 1.02
    assert max_rate >= rate * 0.9
    assert abs(prev - big) < 0.01
    # command beyond the limit is clamped
    v.set_plane_command(10.0)
    assert v.marine_state().delta_cmd == v.plane_limit_rad[1]


# -- buoyancy near the surface ---------------------------------------------------------------
def test_buoyancy_reduced_at_surface(nominal: Vehicle) -> None:
    r = nominal.hull_semi_axes_m[1]
    assert submerged_fraction(0.0, r) == pytest.approx(0.5)
    assert submerged_fraction(r, r) == 1.0 and submerged_fraction(-r, r) == 0.0
    for h in (0.3 * r, 0.8 * r):
        assert submerged_fraction(h, r) + submerged_fraction(-h, r) == pytest.approx(1.0)
    v = nominal
    b = v.ids["free_dof"]
    for depth in (5.0, 0.5 * r, 0.0, -0.5 * r):
        v.reset_rest(depth_m=max(depth, 0.0))
        d = v.data
        d.qpos[v.ids["free_qpos"] + 2] = -depth
        with v.physics():
            mujoco.mj_forward(v.model, d)
        # level spheroid hull (auvsim.plant.hydrostatics sections): the submerged fraction of the
        # affinely stretched sphere, (2 + 3c - c^3) / 4 with c = depth / b
        c = max(-1.0, min(1.0, depth / r))
        f_expected = v.buoyancy_N * (2.0 + 3.0 * c - c ** 3) / 4.0
        assert d.qfrc_passive[b + 2] == pytest.approx(f_expected, rel=5e-3, abs=1e-9)  # the hull strips of hydro.toml


# -- divergence ----------------------------------------------------------------------------
def test_divergence_raises_with_time_and_reason() -> None:
    v = Vehicle()
    v.reset(depth_m=DEPTH, speed_mps=2.0)
    v.step(100)
    v.data.qvel[0] = float("nan")
    with pytest.raises(VehicleDiverged) as exc:
        v.step(10)
    assert exc.value.time_s == pytest.approx(100 * v.dt)
    assert "BADQACC" in exc.value.reason or "non-finite" in exc.value.reason
    v.reset(depth_m=DEPTH, speed_mps=2.0)
    v.data.qvel[0] = 80.0
    with pytest.raises(VehicleDiverged, match="speed"):
        v.step(1)


# -- linearisation hook --------------------------------------------------------------------
def test_transition_fd_includes_added_mass(nominal: Vehicle) -> None:
    """Inside Vehicle.physics(), mjd_transitionFD sees the added mass: the velocity response
    to a heave force over one step is dt / (m + m_A,zz) (approximately, at rest), not dt/m."""
    v = nominal
    v.reset_rest(depth_m=DEPTH)
    m, d = v.model, v.data
    nx = 2 * m.nv + m.na
    A = np.zeros((nx, nx))
    B = np.zeros((nx, m.nu))
    with v.physics():
        mujoco.mjd_transitionFD(m, d, 1e-6, True, A, B, None, None)
    # heave velocity row vs. heave velocity column: ~1 at rest (no damping at zero speed);
    # the thruster column (surge force) gives dv_x = dt/(m + m_A,xx) per N
    dv = m.nv + v.ids["free_dof"]
    th = v.ids["thruster_actuator"]
    expected = v.dt / (v.mass_kg + v.added_mass_frd[0, 0])
    assert B[dv, th] == pytest.approx(expected, rel=0.01)
    # and repeated FD calls give the same answer (the callback is idempotent under skips)
    A2 = np.zeros_like(A)
    with v.physics():
        mujoco.mjd_transitionFD(m, d, 1e-6, True, A2, None, None, None)
    np.testing.assert_allclose(A2, A, atol=1e-9)


def test_no_global_callback_left_installed(nominal: Vehicle) -> None:
    """A Python passive callback left installed would make every later model compile fail."""
    nominal.reset(depth_m=DEPTH, speed_mps=2.0)
    nominal.step(5)
    assert mujoco.get_mjcb_passive() is None
    mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><freejoint/><geom size='.1'/>"
                                   "</body></worldbody></mujoco>")
    with nominal.physics():
        assert mujoco.get_mjcb_passive() is not None
        nominal.step(5)  # stepping inside the context takes the mj_step path
    assert mujoco.get_mjcb_passive() is None


def test_marine_state_matches_frames_module() -> None:
    """The plain-float marine_state equals the auvsim.plant.frames conversions on random states."""
    v = Vehicle()
    rng = np.random.default_rng(3)
    c = rng.normal(size=3)
    v.set_current(c)
    d = v.data
    a, b = v.ids["free_qpos"], v.ids["free_dof"]
    for _ in range(5):
        q = rng.normal(size=4)
        d.qpos[a:a + 3] = rng.normal(size=3) - [0, 0, 10]
        d.qpos[a + 3:a + 7] = q / np.linalg.norm(q)
        d.qvel[b:b + 6] = rng.normal(size=6)
        s = v.marine_state()
        q_nb = frames.quat_mj_to_ned(d.qpos[a + 3:a + 7])
        R_nb = frames.rotmat_from_quat_wxyz(q_nb)
        uvw = R_nb.T @ (frames.vec_mj_to_ned(d.qvel[b:b + 3]) - c)
        pqr = frames.body_rates_mj_to_frd(d.qvel[b + 3:b + 6])
        phi, theta, psi = frames.quat_ned_to_euler_zyx(q_nb)
        np.testing.assert_allclose([s.u, s.v, s.w], uvw, atol=1e-12)
        np.testing.assert_allclose([s.p, s.q, s.r], pqr, atol=1e-12)
        np.testing.assert_allclose([s.phi, s.theta, s.psi], [phi, theta, psi], atol=1e-12)
        np.testing.assert_allclose(s.position_ned_m, frames.pos_mj_to_ned(d.qpos[a:a + 3]))
        np.testing.assert_allclose(s.quat_nb_wxyz, q_nb, atol=1e-15)
        assert s.z == pytest.approx(frames.depth_from_mj_z(d.qpos[a + 2]))


def test_split_step_equals_callback_step() -> None:
    """Vehicle.step's mj_step1/kernel/mj_step2 path and the passive-callback path (inside
    physics()) are the same physics, bit for bit."""
    v1, v2 = Vehicle(), Vehicle()
    for v in (v1, v2):
        v.set_current([0.2, 0.1, 0.0])
        v.reset(depth_m=DEPTH, speed_mps=4.0)
        v.set_plane_command(0.1)
    v1.step(200)
    with v2.physics():
        v2.step(200)
    np.testing.assert_array_equal(v1.data.qpos, v2.data.qpos)
    np.testing.assert_array_equal(v1.data.qvel, v2.data.qvel)


def test_native_stepper_is_bit_identical_to_python_kernel() -> None:
    """The compiled batch stepper (when a C compiler is available) repeats the Python kernel
    operation for operation: identical trajectories, also with current and plane motion."""
    v_nat, v_py = Vehicle(), Vehicle(native=False)
    if not v_nat.native:
        pytest.skip("no C compiler: the native stepper is unavailable (Python path in use)")
    assert not v_py.native
    for v in (v_nat, v_py):
        v.set_current([0.3, -0.2, 0.05])
        v.reset(depth_m=DEPTH, speed_mps=5.0)
    for k in range(40):
        cmd = 0.2 if (k // 10) % 2 == 0 else -0.2
        for v in (v_nat, v_py):
            v.set_plane_command(cmd)
            v.step(20)
    np.testing.assert_array_equal(v_nat.data.qpos, v_py.data.qpos)
    np.testing.assert_array_equal(v_nat.data.qvel, v_py.data.qvel)
    np.testing.assert_array_equal(v_nat.data.act, v_py.data.act)
    # near the surface too (buoyancy reduction branch)
    for v in (v_nat, v_py):
        v.reset_rest(depth_m=0.02)
        v.step(200)
    np.testing.assert_array_equal(v_nat.data.qpos, v_py.data.qpos)


def test_level_circle_surface_native_equals_python_kernel() -> None:
    """A scene without hydro.toml has no hull sections: its free surface is the level circle
    of the hull radius (the Python kernel's ``_level_circle``, the C kernel's own branch).
    Through the surface and back under, the two kernels agree bit for bit."""
    scene = MODELS_SCENE
    v_nat, v_py = Vehicle(scene=scene), Vehicle(scene=scene, native=False)
    if not v_nat.native:
        pytest.skip("no C compiler: the native stepper is unavailable (Python path in use)")
    assert v_py.hydro_model is None and not v_py.native
    for v in (v_nat, v_py):
        v.reset_rest(depth_m=0.02, pitch_rad=0.1)  # partly out of the water
        v.step(300)
    assert -v_py.data.qpos[2] > max(v_py.hull_semi_axes_m[1:])  # it went under: both branches ran
    np.testing.assert_array_equal(v_nat.data.qpos, v_py.data.qpos)
    np.testing.assert_array_equal(v_nat.data.qvel, v_py.data.qvel)


def test_positive_plane_gives_nose_up_moment() -> None:
    """The paper's sign: +delta -> nose-up pitch moment (eq. 13 B[2] > 0): from trim, a
    positive plane step pitches the nose up first, then the vehicle climbs (depth falls)."""
    v = Vehicle()
    v.reset(depth_m=DEPTH, speed_mps=5.0)
    tr = v.trim(5.0, DEPTH)
    v.set_plane_command(tr.delta_cmd_rad + 0.03)
    v.step(int(round(0.3 / v.dt)))
    s = v.marine_state()
    assert s.delta > tr.delta_rad and s.q > 0.0 and s.theta > tr.pitch_rad
    v.step(int(round(3.0 / v.dt)))
    assert v.marine_state().z < DEPTH - 0.1


def test_speed_hold_keeps_surge_speed() -> None:
    """With the surge-speed loop on (default 2 rad/s bandwidth), a plane manoeuvre's induced
    drag costs much less speed than with trimmed thrust, and the speed returns to the
    setpoint."""
    def run(hold: bool) -> tuple[float, float]:
        v = Vehicle()
        v.reset(depth_m=DEPTH, speed_mps=5.0)
        v.set_speed_hold(hold)
        tr = v.trim(5.0, DEPTH)
        worst = 0.0
        for k in range(300):
            v.set_plane_command(tr.delta_cmd_rad + (0.05 if 10 <= k < 30 else
                                                    (-0.05 if 30 <= k < 50 else 0.0)))
            v.step(20)
            worst = max(worst, abs(v.marine_state().u - 5.0))
        return worst, abs(v.marine_state().u - 5.0)

    worst_open, _ = run(False)
    worst_hold, final_hold = run(True)
    assert worst_hold < 0.5 * worst_open
    assert final_hold < 1e-3
    with pytest.raises(ValueError, match="bandwidth_rad_s"):
        Vehicle().set_speed_hold(True, bandwidth_rad_s=0.0)


def test_model_hygiene(nominal: Vehicle) -> None:
    """Every element is named, the keyframe is the documented pose, the vehicle's geoms carry
    no mass or contacts (the <inertial> elements do), and the scene is deterministic."""
    m = nominal.model
    for objtype, count in ((mujoco.mjtObj.mjOBJ_BODY, m.nbody), (mujoco.mjtObj.mjOBJ_GEOM, m.ngeom),
                           (mujoco.mjtObj.mjOBJ_JOINT, m.njnt), (mujoco.mjtObj.mjOBJ_SITE, m.nsite),
                           (mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu), (mujoco.mjtObj.mjOBJ_KEY, m.nkey)):
        start = 1 if objtype == mujoco.mjtObj.mjOBJ_BODY else 0  # world body
        for i in range(start, count):
            assert mujoco.mj_id2name(m, objtype, i), (objtype, i)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("level_10m").id)
    mujoco.mj_kinematics(m, d)
    assert d.xpos[nominal.ids["body"]][2] == pytest.approx(-10.0)
    np.testing.assert_allclose(d.xquat[nominal.ids["body"]], [1, 0, 0, 0])
    for g in range(m.ngeom):
        assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0
    # two runs from the same state are identical (no hidden randomness)
    a, b = Vehicle(), Vehicle()
    for v in (a, b):
        v.reset(depth_m=DEPTH, speed_mps=3.0)
        v.set_plane_command(0.1)
        v.step(300)
    np.testing.assert_array_equal(a.data.qpos, b.data.qpos)


def test_trim_beyond_thruster_limit_says_so(nominal: Vehicle) -> None:
    with pytest.raises(TrimError, match="thrust"):
        nominal.trim(12.0, DEPTH)
