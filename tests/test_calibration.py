"""The analytic longitudinal model (auvsim.plant.calibration) against MuJoCo, and the fit machinery.

References: MuJoCo's own fluid forces (qfrc_fluid) and virtual masses (geom_fluid), the
vehicle's mjd/finite-difference linearisation, and known parameters recovered from a
synthetic target (round trip).
"""

from __future__ import annotations

import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from auvsim.paths import CONFIG_DIR, EXPERIMENTS_DIR
from auvsim.plant import frames
from auvsim.plant.calibration import (
    CALIBRATION_PARAMETERS,
    ENTRY_NAMES,
    AUVDesign,
    FitParameter,
    FluidEllipsoid,
    calibrate,
    design_from_values,
    design_spec,
    ellipsoid_derivatives,
    ellipsoid_virtual_inertia,
    entries_of,
    eq13_required_forces,
    fit_least_squares,
    geometry_from_model,
    state_space_from_derivatives,
    write_design_scene,
)
from auvsim.cli import InputError
from auvsim.config.scenario import ScenarioError
from auvsim.config.script_config import load_script_config
from auvsim.plant.calibration.mjcf_edit import DEFAULT_DESIGN_SOURCE
from auvsim.plant.calibration.study import CalibrationStudyConfig
from auvsim.plant.eq13_design import DerivationConfig, derive_default_vehicle, lamb_spheroid_added_mass
from auvsim.plant.linearization_study import ComparisonConfig
from auvsim.plant.linearize import linearize_vehicle
from auvsim.plant.vehicle import Vehicle
from auvsim.plant.vehicles import load_hydro_model, vehicle_dir

U = 5.0

_TOY = """<mujoco><option density="1025" viscosity="0.00122" gravity="0 0 0"/>
<worldbody><body name="b"><freejoint/><inertial pos="0 0 0" mass="50" diaginertia="2 20 20"/>
<geom name="hull" type="ellipsoid" size="1.2 0.15 0.15" pos="0.1 0 0.02" fluidshape="ellipsoid"
 fluidcoef="0.5 0.25 1.5 0.01 0.7" contype="0" conaffinity="0"/>
<geom name="fin" type="ellipsoid" size="0.1 0.3 0.01" pos="-1.0 0 0.05" fluidshape="ellipsoid"
 fluidcoef="0.5 0.25 1.5 0.3 1.0" contype="0" conaffinity="0"/>
<geom name="vfin" type="ellipsoid" size="0.1 0.01 0.25" pos="-1.0 0 -0.03" fluidshape="ellipsoid"
 fluidcoef="0.4 0.2 1.5 0.5 1.0" contype="0" conaffinity="0"/>
<body name="plane" pos="-1.1 0 0" quat="QUAT"><inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/>
<geom name="plane" type="ellipsoid" size="0.08 0.25 0.01" pos="-0.04 0 0" fluidshape="ellipsoid"
 fluidcoef="0.6 0.01 1.5 0.4 0.5" contype="0" conaffinity="0"/></body>
</body></worldbody></mujoco>"""


def _toy(delta: float = 0.0) -> tuple[mujoco.MjModel, mujoco.MjData]:
    q = f"{np.cos(delta / 2)} 0 {np.sin(delta / 2)} 0"  # about MuJoCo +y (port)
    m = mujoco.MjModel.from_xml_string(_TOY.replace("QUAT", q))
    return m, mujoco.MjData(m)


def _qfrc_frd(m, d, w_frd: float = 0.0, q_frd: float = 0.0) -> tuple[float, float]:
    """(Z, M) in FRD at forward speed U, body level: heave force and pitch moment about O."""
    d.qvel[:] = 0.0
    d.qvel[0:3] = frames.vec_ned_to_mj([U, 0.0, w_frd])
    d.qvel[3:6] = frames.body_rates_frd_to_mj([0.0, q_frd, 0.0])
    mujoco.mj_forward(m, d)
    f = frames.vec_mj_to_ned(d.qfrc_fluid[0:3])
    t = frames.vec_mj_to_ned(d.qfrc_fluid[3:6])
    return f[2], t[1]


def _toy_geoms(m) -> list[FluidEllipsoid]:
    geo = geometry_from_model(m, root_body="b", plane_joint=None)
    return list(geo.geoms)


def test_closed_form_derivatives_match_mujoco_fluid_forces() -> None:
    m, d = _toy()
    h = 1e-6
    Zp, Mp = _qfrc_frd(m, d, w_frd=h)
    Zm, Mm = _qfrc_frd(m, d, w_frd=-h)
    Zqp, Mqp = _qfrc_frd(m, d, q_frd=h)
    Zqm, Mqm = _qfrc_frd(m, d, q_frd=-h)
    ref = {"Z_w": (Zp - Zm) / (2 * h), "M_w": (Mp - Mm) / (2 * h),
           "Z_q": (Zqp - Zqm) / (2 * h), "M_q": (Mqp - Mqm) / (2 * h)}
    tot = dict.fromkeys(ref, 0.0)
    for g in _toy_geoms(m):
        c = ellipsoid_derivatives(g, U, m.opt.density, m.opt.viscosity)
        for k in tot:
            tot[k] += c[k]
    for k in ref:
        assert tot[k] == pytest.approx(ref[k], rel=1e-5), k


def test_plane_derivative_matches_a_turned_plane() -> None:
    """Z_delta, M_delta of the closed form vs MuJoCo's forces on the plane turned by +-eps."""
    eps = 1e-5
    out = []
    for s in (+1, -1):
        m, d = _toy(s * eps)
        out.append(_qfrc_frd(m, d))
    Zd = (out[0][0] - out[1][0]) / (2 * eps)
    Md = (out[0][1] - out[1][1]) / (2 * eps)
    m, _ = _toy()
    plane = [g for g in geometry_from_model(m, root_body="b", plane_joint=None, plane_body="plane").geoms
             if g.plane_sign]
    assert len(plane) == 1
    c = ellipsoid_derivatives(plane[0], U, m.opt.density, m.opt.viscosity)
    assert c["Z_delta"] == pytest.approx(Zd, rel=1e-4)
    assert c["M_delta"] == pytest.approx(Md, rel=1e-4)


def test_virtual_inertia_matches_mujoco() -> None:
    m, _ = _toy()
    for g in range(m.ngeom):
        mA, IA = ellipsoid_virtual_inertia(m.geom_size[g])
        np.testing.assert_allclose(mA, m.geom_fluid[g, 6:9], rtol=2e-5)
        np.testing.assert_allclose(IA, m.geom_fluid[g, 9:12], rtol=2e-5, atol=1e-12)


def test_eq4_inversion_round_trip() -> None:
    geo = AUVDesign(length_m=3.0, diameter_m=0.35, xg_m=-0.01).geometry()
    der = geo.derivatives(U)
    A, B = state_space_from_derivatives(der)
    req = eq13_required_forces(A, B, der.mass_matrix())
    F = der.force_matrix()
    assert req["Z_w"] == pytest.approx(F[0, 1], rel=1e-10)
    assert req["M_q_total"] == pytest.approx(F[1, 2], rel=1e-10)
    assert req["M_theta"] == pytest.approx(F[1, 0], rel=1e-10)
    assert req["Z_delta"] == pytest.approx(der.Z_delta, rel=1e-10)
    assert req["M_delta"] == pytest.approx(der.M_delta, rel=1e-10)


# ------------------------------------------------------------------ against the vehicle
def _analytic_vs_mujoco(scene=None) -> float:
    v = Vehicle.load("auv_ellipsoid") if scene is None else Vehicle(scene=scene)
    lin = linearize_vehicle(v, U, 20.0)
    A, B = geometry_from_model(v.model).state_space(U, pitch_rad=lin.trim.pitch_rad)
    e_mj, e_an = entries_of(lin.A, lin.B), entries_of(A, B)
    row_scale = np.array([np.abs(lin.A[i]).max() if mat == "A" else np.abs(lin.B).max()
                          for _, mat, i, _ in
                          ENTRY_NAMES])
    return float(np.max(np.abs(e_an - e_mj) / np.maximum(np.abs(e_mj), 1e-3 * row_scale)))


def test_analytic_model_matches_vehicle_linearisation() -> None:
    """Closed-form eq. 4 of the compiled vehicle vs its MuJoCo linearisation: within 0.5 %."""
    assert _analytic_vs_mujoco() < 5e-3


def test_design_written_to_mjcf_matches_analytic(tmp_path) -> None:
    """A design written into the MJCF and compiled gives the analytic model's geometry, and
    its vehicle's linearisation matches the closed form (0.5 %)."""
    des = AUVDesign(length_m=3.0, diameter_m=0.33, k_pitch_over_length=0.2, bg_m=0.01,
                    plane_semichord_m=0.06, plane_semispan_m=0.12, plane_thickness_ratio=0.12,
                    plane_station=-0.9, plane_cl_alpha=2.5, hull_cn_alpha=1.2)
    scene = write_design_scene(des, tmp_path, thrust_max_N=2000.0, servo_scale=5.0)
    m = mujoco.MjModel.from_xml_path(str(scene))
    A1, B1 = geometry_from_model(m).state_space(U)
    A2, B2 = des.geometry().state_space(U)
    np.testing.assert_allclose(A1, A2, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(B1, B2, rtol=1e-4, atol=1e-6)
    assert _analytic_vs_mujoco(scene) < 5e-3


# ------------------------------------------------------------------ the fit
def _fit_model(values):
    des = AUVDesign(length_m=values["length_m"], diameter_m=values["length_m"] / 9.0,
                    bg_m=values["bg_m"], plane_semispan_m=values["plane_semispan_m"],
                    plane_cl_alpha=values["plane_cl_alpha"], plane_thickness_ratio=0.12)
    A, B = des.geometry().state_space(U)
    return entries_of(A, B)


def test_fit_recovers_known_parameters() -> None:
    """Target = the analytic entries of a known design; the bounded fit from elsewhere finds it."""
    truth = {"length_m": 2.7, "bg_m": 0.015, "plane_semispan_m": 0.09, "plane_cl_alpha": 2.2}
    params = [FitParameter("length_m", 1.5, 4.0, "m", "test"),
              FitParameter("bg_m", 0.005, 0.05, "m", "test"),
              FitParameter("plane_semispan_m", 0.04, 0.2, "m", "test"),
              FitParameter("plane_cl_alpha", 1.0, 4.0, "1/rad", "test")]
    target = _fit_model(truth)
    res = fit_least_squares(_fit_model, params, target, np.abs(target),
                            x0={"length_m": 2.0, "bg_m": 0.03, "plane_semispan_m": 0.15,
                                "plane_cl_alpha": 3.5}, n_starts=1)
    for k, v in truth.items():
        assert res.values[k] == pytest.approx(v, rel=1e-4), k
    assert res.cost < 1e-12
    assert not any(res.at_bound.values())


def test_fit_reports_parameters_at_their_bounds() -> None:
    """A target outside the box ends on the bound, and the fit says so."""
    truth = {"length_m": 2.7, "bg_m": 0.015, "plane_semispan_m": 0.09, "plane_cl_alpha": 2.2}
    target = _fit_model(truth)
    params = [FitParameter("length_m", 1.5, 2.0, "m", "test"),
              FitParameter("bg_m", 0.005, 0.05, "m", "test"),
              FitParameter("plane_semispan_m", 0.04, 0.2, "m", "test"),
              FitParameter("plane_cl_alpha", 1.0, 4.0, "1/rad", "test")]
    res = fit_least_squares(_fit_model, params, target, np.abs(target), n_starts=2)
    assert res.at_bound["length_m"] == "upper"
    assert res.cost > 1e-6


def test_bad_inputs_name_the_parameter() -> None:
    with pytest.raises(ValueError, match="semi_axes_m"):
        FluidEllipsoid("g", (1.0, -1.0, 1.0), (0, 0, 0), (0.5, 0.25, 1.5, 1, 1), (1, 1, 1), (1, 1, 1))
    with pytest.raises(ValueError, match="length_m"):
        FitParameter("length_m", 2.0, 1.0, "m", "")
    with pytest.raises(ValueError, match="diameter_m"):
        AUVDesign(length_m=1.0, diameter_m=2.0)
    with pytest.raises(ValueError, match="speed_mps"):
        ellipsoid_derivatives(_toy_geoms(_toy()[0])[0], 0.0, 1025.0)


def test_calibrate_round_trip_through_the_full_objective() -> None:
    """calibrate() on the (A, B) of a known interior design finds a design with the same
    (A, B). (The 10 parameters are not all identifiable from one linear model - e.g. length
    trades against fineness and the plane's size - so the check is on the model, which is
    what the calibration promises; the parameter round trip is the 4-parameter test above.)"""
    truth = {"length_m": 2.8, "fineness": 8.0, "k_pitch_over_length": 0.22, "bg_over_diameter": 0.05,
             "plane_chord_over_diameter": 0.4, "plane_span_over_diameter": 0.5, "plane_station": -0.88,
             "plane_cl_alpha": 2.6, "hull_cn_alpha": 1.4, "hull_cd0": 0.25}
    assert set(truth) == {p.name for p in CALIBRATION_PARAMETERS}
    A, B = design_from_values(truth).geometry().state_space(U)
    cal = calibrate(A, B, U, n_starts=2, seed=1)
    assert cal.fit.cost < 1e-10
    np.testing.assert_allclose(cal.A, A, rtol=1e-4, atol=1e-8)
    np.testing.assert_allclose(cal.B, B, rtol=1e-4, atol=1e-8)
    assert np.max(np.abs(cal.io_log_ratio)) < 1e-4


# ------------------------------------------------------------------ MJCF edits by MjSpec
def _numeric_fields(m: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Every numeric array and scalar of a compiled model and of its options."""
    out = {}
    for obj, prefix in ((m, ""), (m.opt, "opt.")):
        for k in dir(obj):
            if k.startswith("_"):
                continue
            try:
                v = getattr(obj, k)
            except Exception:  # some accessors raise for absent plugins
                continue
            if isinstance(v, np.ndarray) and v.dtype.kind in "fiub":
                out[prefix + k] = v
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                out[prefix + k] = np.asarray(v)
    return out


def _differing_fields(m1: mujoco.MjModel, m2: mujoco.MjModel) -> list[str]:
    f1, f2 = _numeric_fields(m1), _numeric_fields(m2)
    return sorted(k for k in set(f1) | set(f2)
                  if k not in f1 or k not in f2 or f1[k].shape != f2[k].shape
                  or not np.array_equal(f1[k], f2[k], equal_nan=True))


_TEST_DESIGN = dict(length_m=3.0, diameter_m=0.33, k_pitch_over_length=0.2, bg_m=0.01,
                    plane_semichord_m=0.06, plane_semispan_m=0.12, plane_thickness_ratio=0.12,
                    plane_station=-0.9, plane_cl_alpha=2.5, hull_cn_alpha=1.2)


def test_written_vehicle_file_compiles_to_the_edited_spec(tmp_path) -> None:
    """Round trip: the auv.xml that MjSpec writes compiles to exactly the model of the edited
    spec (every numeric field); a different design does not (the comparison can fail)."""
    des = AUVDesign(**_TEST_DESIGN)
    write_design_scene(des, tmp_path / "a", thrust_max_N=2000.0, servo_scale=5.0)
    m_file = mujoco.MjModel.from_xml_path(str(tmp_path / "a" / "auv.xml"))
    m_spec = design_spec(des, thrust_max_N=2000.0, servo_scale=5.0).compile()
    assert _differing_fields(m_file, m_spec) == []
    other = design_spec(des.replace(bg_m=0.02), thrust_max_N=2000.0, servo_scale=5.0).compile()
    assert "body_ipos" in _differing_fields(m_file, other)


def test_mjspec_edit_writes_the_design_numbers(tmp_path) -> None:
    """The compiled scene holds the design's numbers (6 significant digits, as the file: relative
    error <= 5e-6) and the
    actuator edits: thruster range, servo kp and kv and hinge armature scaled together."""
    des = AUVDesign(**_TEST_DESIGN)
    m0 = mujoco.MjModel.from_xml_path(str(DEFAULT_DESIGN_SOURCE / "scene.xml"))
    m = mujoco.MjModel.from_xml_path(str(write_design_scene(des, tmp_path, thrust_max_N=2000.0, servo_scale=5.0)))
    vals = des.mjcf_values()

    def geom(name):
        return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)

    def body(name):
        return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)

    np.testing.assert_allclose(m.geom_size[geom("hull")], vals["hull.size"], rtol=5e-6)
    for name in ("fin_top", "plane_port"):
        cls = "fin" if name.startswith("fin") else "plane"
        np.testing.assert_allclose(m.geom_size[geom(name)], vals[f"{cls}.size"], rtol=5e-6)
        np.testing.assert_allclose(m.geom_fluid[geom(name), 1:6], vals["fluidcoef"][cls], rtol=5e-6, atol=1e-12)
    assert m.body_mass[body("auv")] == pytest.approx(vals["hull.inertial.mass"], rel=5e-6)
    assert m.body_mass[body("stern_plane")] == pytest.approx(vals["stern_plane.inertial.mass"], rel=5e-6)
    np.testing.assert_allclose(m.body_pos[body("stern_plane")], vals["stern_plane.body.pos"], rtol=5e-6, atol=1e-12)
    servo = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "stern_plane_servo")
    assert m.actuator_gainprm[servo, 0] == pytest.approx(5.0 * m0.actuator_gainprm[servo, 0], rel=5e-6)
    assert m.actuator_biasprm[servo, 1] == -m.actuator_gainprm[servo, 0]
    assert m.actuator_biasprm[servo, 2] == pytest.approx(5.0 * m0.actuator_biasprm[servo, 2], rel=5e-6)
    hinge = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "stern_plane")
    assert m.dof_armature[m.jnt_dofadr[hinge]] == pytest.approx(5.0 * m0.dof_armature[m0.jnt_dofadr[hinge]], rel=5e-6)
    thr = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "thruster")
    np.testing.assert_array_equal(m.actuator_ctrlrange[thr], [0.0, 2000.0])
    with pytest.raises(ValueError, match="servo_scale"):
        write_design_scene(des, tmp_path / "bad", servo_scale=0.0)


# ------------------------------------------------------------------ eq. 13 design of the default vehicle
def test_lamb_added_mass_matches_mujocos_virtual_inertia() -> None:
    """Lamb's closed form for a prolate spheroid (eq13_design) and MuJoCo's ellipsoid formula
    (Carlson integrals, calibration) are two derivations of the same added mass."""
    for a, b in ((1.8218, 0.151816), (1.0, 0.5), (3.0, 0.2)):
        Xud, Zwd, Mqd = lamb_spheroid_added_mass(a, b, 1025.0)
        mA, IA = ellipsoid_virtual_inertia((a, b, b))
        assert -Xud == pytest.approx(1025.0 * mA[0], rel=1e-9)
        assert -Zwd == pytest.approx(1025.0 * mA[2], rel=1e-9)
        assert -Mqd == pytest.approx(1025.0 * IA[1], rel=1e-9)


def test_derivation_reproduces_the_default_vehicle_files() -> None:
    """The derivation of experiments/derive_default_vehicle.py, run on models/auv, gives the
    numbers those files hold (to the digits written there): the files are its fixed point."""
    d = derive_default_vehicle(5.0)
    spec = mujoco.MjSpec.from_file(str(vehicle_dir("auv") / "scene.xml"))
    assert spec.body("stern_plane").pos[0] == pytest.approx(d.design.plane_x_m, abs=1e-6)
    np.testing.assert_allclose(spec.body("auv").ipos, d.hull_inertial_pos_m, atol=1e-6)
    plane = [f for f in load_hydro_model(vehicle_dir("auv") / "hydro.toml").fins if f.hinge][0]
    assert plane.x_m == pytest.approx(d.design.plane_x_m, abs=1e-6)
    assert plane.lift_gain_kg_per_m == pytest.approx(d.design.plane_lift_gain_kg_per_m, rel=1e-5)


# ------------------------------------------------------------------ the scripts' configuration files
def test_script_configs_load_and_errors_name_file_key_and_option(tmp_path) -> None:
    configs = CONFIG_DIR
    cal = load_script_config(CalibrationStudyConfig, configs / "calibrate_vehicle.toml",
                             {"--starts": 3, "--skip-offnominal": False},
                             {"--starts": "starts", "--skip-offnominal": "offnominal"})
    assert (cal.starts, cal.offnominal, cal.speed_mps) == (3, False, 5.0)
    cmp_ = load_script_config(ComparisonConfig, configs / "compare_linearization.toml")
    assert cmp_.vehicle is None and cmp_.scene is None
    assert load_script_config(DerivationConfig, configs / "derive_default_vehicle.toml").vehicle == "auv"
    with pytest.raises(InputError, match=r"--starts 0: starts: expected an integer >= 1, got 0"):
        load_script_config(CalibrationStudyConfig, configs / "calibrate_vehicle.toml", {"--starts": 0},
                           {"--starts": "starts"})
    bad = tmp_path / "bad.toml"
    text = (configs / "compare_linearization.toml").read_text()
    bad.write_text(text.replace("depth_m = 20.0", "depht_m = 20.0"))
    with pytest.raises(ScenarioError, match=r"bad.toml: depth_m: expected a value, got none"):
        load_script_config(ComparisonConfig, bad)
    bad.write_text(text + "\nspeed = 3.0\n")
    with pytest.raises(ScenarioError, match=r"bad.toml: speed: unknown key"):
        load_script_config(ComparisonConfig, bad)
    bad.write_text(text + '\nvehicle = "auv"\nscene = "x.xml"\n')
    with pytest.raises(ScenarioError, match=r"bad.toml: keys 'vehicle' and 'scene' exclude each other"):
        load_script_config(ComparisonConfig, bad)


def test_scripts_refuse_bad_options_in_one_line_before_any_work(tmp_path) -> None:
    """A bad option is exit 2 with one line naming the option and the key; nothing is written."""
    env = dict(os.environ, MUJOCO_GL="disable")
    for script, argv, needle in (
            ("calibrate_vehicle.py", ["--out", str(tmp_path / "cal"), "--starts", "0"], "--starts 0: starts: expected"),
            ("compare_linearization.py", ["--out", str(tmp_path / "cmp"), "--depth", "0.5"],
             "--depth 0.5: depth_m: expected"),
            ("derive_default_vehicle.py", ["--speed", "-1"], "--speed -1.0: speed_mps: expected")):
        r = subprocess.run([sys.executable, str(EXPERIMENTS_DIR / script), *argv], capture_output=True,
                           text=True, timeout=120, env=env)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2, (script, r.stderr)
        assert len(lines) == 1 and lines[0].startswith("error:") and needle in lines[0], (script, lines)
    assert not (tmp_path / "cal").exists() and not (tmp_path / "cmp").exists()
