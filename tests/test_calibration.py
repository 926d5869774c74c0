"""The analytic longitudinal model (auvsim.calibration) against MuJoCo, and the fit machinery.

References: MuJoCo's own fluid forces (qfrc_fluid) and virtual masses (geom_fluid), the
vehicle's mjd/finite-difference linearisation, and known parameters recovered from a
synthetic target (round trip).
"""

from __future__ import annotations


import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from auvsim import frames  # noqa: E402
from auvsim.calibration import (  # noqa: E402
    AUVDesign,
    FitParameter,
    FluidEllipsoid,
    ellipsoid_derivatives,
    ellipsoid_virtual_inertia,
    entries_of,
    eq13_required_forces,
    fit_least_squares,
    geometry_from_model,
    state_space_from_derivatives,
    write_design_scene,
)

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
    from auvsim.linearize import linearize_vehicle
    from auvsim.vehicle import Vehicle

    v = Vehicle.load("auv_ellipsoid") if scene is None else Vehicle(scene=scene)
    lin = linearize_vehicle(v, U, 20.0)
    A, B = geometry_from_model(v.model).state_space(U, pitch_rad=lin.trim.pitch_rad)
    e_mj, e_an = entries_of(lin.A, lin.B), entries_of(A, B)
    row_scale = np.array([np.abs(lin.A[i]).max() if mat == "A" else np.abs(lin.B).max()
                          for _, mat, i, _ in
                          __import__("auvsim.calibration", fromlist=["ENTRY_NAMES"]).ENTRY_NAMES])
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
    from auvsim.calibration import CALIBRATION_PARAMETERS, calibrate, design_from_values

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
