"""Free surface: buoyancy from the submerged part of the sectioned hull, against the closed
forms of a floating prolate spheroid (an affine image of a sphere: segment volume, centroid,
waterplane ellipse)."""

from __future__ import annotations

import math
import ctypes
import shutil
import subprocess

import numpy as np
import pytest
from scipy.optimize import brentq

from auvsim.plant.hydrostatics import (
    C_SOURCE, HullSections, segment_area, segment_moment, surface_kernel, surface_wrench,
)

RHO, G = 1025.0, 9.81
A, B = 0.8, 0.095  # REMUS-sized spheroid, m


def _rot_y(alpha: float) -> list[float]:
    c, s = math.cos(alpha), math.sin(alpha)
    return [c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c]  # rotation about body y (MuJoCo B, port)


def spheroid_closed_form(d: float) -> dict[str, float]:
    """Spheroid (a, b) with its axis level, centre a distance d below the surface."""
    R = B
    Vs = math.pi * (R * R * d - d ** 3 / 3 + 2 * R ** 3 / 3) * A / B
    M1 = -math.pi * (R * R - d * d) ** 2 / 4 * A / B  # first moment of height about the centre
    ap, bp = A * math.sqrt(1 - (d / B) ** 2), math.sqrt(B * B - d * d)
    return {"V": Vs, "zB": M1 / Vs, "I_L": math.pi * ap ** 3 * bp / 4, "A_wp": math.pi * ap * bp}


def test_segment_formulas_against_quadrature() -> None:
    r = 0.3
    s = np.linspace(-r, r, 200001)
    chord = 2 * np.sqrt(np.clip(r * r - s * s, 0, None))
    for d in (-0.25, -0.1, 0.0, 0.13, 0.29):
        wet = s < d
        assert segment_area(d, r) == pytest.approx(np.trapezoid(chord * wet, s), rel=1e-4)
        assert segment_moment(d, r) == pytest.approx(np.trapezoid(chord * s * wet, s), rel=1e-3, abs=1e-7)
    assert segment_area(0.5, r) == pytest.approx(math.pi * r * r)
    assert segment_area(-0.5, r) == 0.0


def test_submerged_and_dry() -> None:
    sec = HullSections.spheroid(A, B, 48)
    Bfull = RHO * G * 4 / 3 * math.pi * A * B * B
    st = surface_wrench(sec, _rot_y(0.3), -5.0, Bfull)
    assert st.fraction == 1.0 and st.force_z_N == Bfull
    assert max(abs(t) for t in st.torque_B_Nm) < 1e-9 * Bfull
    st = surface_wrench(sec, _rot_y(0.3), 2.0, Bfull)
    assert st.fraction == 0.0 and st.force_z_N == 0.0
    assert sec.volume_m3 == pytest.approx(4 / 3 * math.pi * A * B * B, rel=2e-3)


@pytest.mark.parametrize("mass_fraction", [0.3, 0.5, 0.8])
def test_floating_draft_and_pitch_stiffness(mass_fraction: float) -> None:
    sec = HullSections.spheroid(A, B, 48)
    V = sec.volume_m3  # the vehicle displaces its sectioned hull's volume when submerged
    Bfull = RHO * G * V
    W = mass_fraction * Bfull
    zg = 0.01  # CG 1 cm below the axis, m
    # closed-form draft: the centre depth d with rho g V_sub(d) = W (exact spheroid)
    d_exact = brentq(lambda d: RHO * G * spheroid_closed_form(d)["V"] - mass_fraction * RHO * G
                     * 4 / 3 * math.pi * A * B * B, -B, B)
    d_sim = brentq(lambda d: surface_wrench(sec, _rot_y(0.0), -d, Bfull).force_z_N - W, -B, B)
    draft_exact, draft_sim = B + d_exact, B + d_sim
    assert draft_sim == pytest.approx(draft_exact, rel=0.01)
    # heave stiffness rho g A_wp and pitch stiffness rho g (I_L + V_sub (z_B - z_G))
    cf = spheroid_closed_form(d_exact)
    h = 1e-4
    k_heave = -(surface_wrench(sec, _rot_y(0.0), -d_sim + h, Bfull).force_z_N
                - surface_wrench(sec, _rot_y(0.0), -d_sim - h, Bfull).force_z_N) / (2 * h)
    assert k_heave == pytest.approx(RHO * G * cf["A_wp"], rel=0.02)

    def moment_about_y(alpha: float) -> float:
        st = surface_wrench(sec, _rot_y(alpha), -d_sim, Bfull)
        # gravity at the CG (0, 0, -zg) in B: torque = r x R^T (0, 0, -W)
        c, s = math.cos(alpha), math.sin(alpha)
        Fg_B = np.array([-s, 0.0, c]) * (-W)  # R^T e_z = (R20, R21, R22) = (-s, 0, c)
        tg = np.cross([0.0, 0.0, -zg], Fg_B)
        return st.torque_B_Nm[1] + tg[1]

    e = 2e-3
    # +alpha about +y_B (port) is nose-down; the restoring moment is then about -y_B
    k_pitch = -(moment_about_y(e) - moment_about_y(-e)) / (2 * e)
    expected = RHO * G * (cf["I_L"] + cf["V"] * (cf["zB"] + zg))
    assert k_pitch == pytest.approx(expected, rel=0.05)
    assert RHO * G * cf["I_L"] > 5 * W * zg  # the waterplane term dominates, as it must


def test_centre_of_buoyancy_half_submerged_pitched() -> None:
    """Half-submerged spheroid pitched 20 deg: the submerged volume and its centroid against
    a direct Monte Carlo integration of the ellipsoid."""
    sec = HullSections.spheroid(A, B, 400)
    alpha = 0.35
    R = np.array(_rot_y(alpha)).reshape(3, 3)
    z_o = 0.02
    st = surface_wrench(sec, R.ravel(), z_o, 1.0, r_full_B_m=(0.0, 0.0, 0.0))
    rng = np.random.default_rng(1)
    p = rng.uniform(-1, 1, (2_000_000, 3)) * [A, B, B]
    p = p[(p[:, 0] / A) ** 2 + (p[:, 1] / B) ** 2 + (p[:, 2] / B) ** 2 <= 1]
    wet = (p @ R.T)[:, 2] + z_o < 0
    frac = wet.mean()
    assert st.fraction == pytest.approx(frac, abs=3e-3)
    c_mc = p[wet].mean(axis=0)
    assert np.allclose(st.centre_B_m, c_mc, atol=2e-3)


def test_c_kernel_matches_python_bit_for_bit(tmp_path) -> None:
    """The C twin of surface_wrench (hydrostatics.C_SOURCE, used by the native stepper) gives
    the same doubles."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    src = tmp_path / "s.c"
    src.write_text("#include <math.h>\n" + C_SOURCE + r"""
double surf(const double* R, double z_o, int n, const double* xs, const double* rs,
            const double* ls, double inv_v, const double* rf, double buoy, double* out) {
  double fz = 0.0; double t[3] = {0.0, 0.0, 0.0};
  double f = auv_surface(R, z_o, n, xs, rs, ls, inv_v, rf, buoy, &fz, t);
  out[0] = fz; out[1] = t[0]; out[2] = t[1]; out[3] = t[2]; return f;
}
""")
    so = tmp_path / "s.so"
    subprocess.run([cc, "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-std=c99", "-D_DEFAULT_SOURCE",
                    "-o", str(so), str(src), "-lm"], check=True, capture_output=True)
    lib = ctypes.CDLL(str(so))
    P = ctypes.POINTER(ctypes.c_double)
    lib.surf.argtypes = [P, ctypes.c_double, ctypes.c_int, P, P, P, ctypes.c_double, P, ctypes.c_double, P]
    lib.surf.restype = ctypes.c_double
    sec = HullSections.spheroid(A, B, 40)
    xs, rs, ls = sec.as_arrays()
    rf = np.array([sec.centroid_x_m, 0.0, 0.0])
    rng = np.random.default_rng(5)
    ptr = lambda a: a.ctypes.data_as(P)  # noqa: E731
    for _ in range(200):
        q = rng.standard_normal(4)
        q /= np.linalg.norm(q)
        w, x, y, z = q
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]).ravel()
        z_o = float(rng.uniform(-1.0, 1.0))
        out = np.zeros(4)
        f = lib.surf(ptr(R), z_o, sec.n, ptr(xs), ptr(rs), ptr(ls), 1.0 / sec.volume_m3, ptr(rf), 1234.5, ptr(out))
        st = surface_wrench(sec, R, z_o, 1234.5, rf)
        assert f == st.fraction
        assert out[0] == st.force_z_N and tuple(out[1:]) == st.torque_B_Nm


def test_fast_path_agrees_with_the_sections() -> None:
    sec = HullSections.spheroid(A, B, 48)
    f = surface_kernel(sec)
    rng = np.random.default_rng(4)
    hits = 0
    for _ in range(300):
        alpha = float(rng.uniform(-1.5, 1.5))
        z_o = float(rng.uniform(-1.2, 1.2))
        R = _rot_y(alpha)
        fast = f(R, z_o, 1000.0)
        st = surface_wrench(sec, R, z_o, 1000.0)
        assert fast[0] == pytest.approx(st.fraction, abs=1e-12)
        assert fast[1] == pytest.approx(st.force_z_N, abs=1e-9)
        assert np.allclose(fast[2:], st.torque_B_Nm, atol=1e-9)
        hits += fast[0] in (0.0, 1.0)
    assert 50 < hits < 300  # both the fast path and the sections were exercised
