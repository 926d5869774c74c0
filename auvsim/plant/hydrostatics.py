"""The free surface: buoyancy and its centre from the submerged part of the hull.

The hull is a body of revolution about the body x axis, cut into sections (thin discs)
perpendicular to the axis.  Each section is a circle of radius r_i at station x_i (from the
body origin o) and length L_i.  The free surface is the plane z = 0 of MuJoCo's world W
(z up).  A section's plane meets the surface in a straight line; with the hull axis e_x
(world) and ``s = |e_z - (e_z . e_x) e_x| = sqrt(1 - R20^2)`` (R = R_WB, R20 = e_x . e_z), the
section centre c_i lies a distance ``d_i = -c_i,z / s`` (in the section plane, positive
when the centre is under water) below that line.  By Cavalieri's principle the submerged
volume and its first moment are exact integrals of the submerged circle segments, here by
the midpoint rule over the sections::

    A(d, r)   = r^2 (acos(-c) + c sqrt(1 - c^2)),  c = d / r in [-1, 1]  (segment area)
    M_n(d, r) = -(2/3) (r^2 - d^2)^(3/2)  for |d| < r, else 0             (its first moment
                                                                          along the in-plane
                                                                          up direction n)
    V_sub     = sum_i A_i L_i
    m         = sum_i L_i (A_i x_i e_x + M_n,i n),   n = (e_z - R20 e_x) / s

so the centre of buoyancy is ``r_B = m / V_sub``, in body axes
``(sum A L x, R21 S_n / s, R22 S_n / s) / V_sub`` with ``S_n = sum L M_n``.

Buoyancy is ``rho g V f`` upward at ``o + r_B - r_full``: ``V`` is the vehicle's displaced
volume (from its mass and net buoyancy, as before), ``f = V_sub / V_hull`` the submerged
fraction of the sectioned hull and ``r_full`` the sections' own centroid when fully
submerged, so that a submerged vehicle gets exactly ``rho g V`` at o and the surface changes
only what it must.  Heave and pitch waterplane stiffness (``rho g A_wp`` and ``rho g I_L``)
emerge from the integral; they are not put in by hand.

Fast path: the whole hull is under water when ``z_o + |R20| x_max + r_max s <= 0`` (and out
of it when ``z_o - |R20| x_max - r_max s >= 0``), tested with a few multiplications per step;
only then is the sectional sum skipped.

The hydrodynamic forces are scaled by ``f`` (the kernels multiply added mass, damping, lift
and the water-inertia force by it): off in air, full when submerged.  Left out, and so not
modelled near the surface: wave radiation damping and the change of added mass with
submergence depth and frequency (a floating vehicle keeps bobbing far longer than a real
one), wave diffraction, the incident wave's elevation in the hydrostatics (the surface is the
plane z = 0 even in waves; the waves act through the water velocity and acceleration only),
spray and ventilation, and the fins' and planes' own displaced volume.

Frames: MuJoCo world W (x north, y west, z up) and body B (x fwd, y port, z up) inside the
kernel (``auvsim.plant.frames`` converts at the public boundary); SI units.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["HullSections", "SurfaceState", "surface_wrench", "surface_kernel", "segment_area",
           "segment_moment", "C_SOURCE"]


def segment_area(d: float, r: float) -> float:
    """Area (m^2) of the part of a circle of radius ``r`` lying more than ``-d`` below a
    straight line at distance ``d`` (m) above its centre (d > 0: centre submerged)."""
    if d >= r:
        return math.pi * r * r
    if d <= -r:
        return 0.0
    c = d / r
    return r * r * (math.acos(-c) + c * math.sqrt(1.0 - c * c))


def segment_moment(d: float, r: float) -> float:
    """First moment (m^3) of that submerged segment about the centre, along the up direction
    toward the line: ``-(2/3) (r^2 - d^2)^(3/2)`` inside, 0 when fully wet or dry."""
    if d >= r or d <= -r:
        return 0.0
    q = r * r - d * d
    return -(2.0 / 3.0) * q * math.sqrt(q)


@dataclass(frozen=True)
class HullSections:
    """A hull of revolution about body x as ``n`` sections (midpoint rule).

    x_m: (n,) section centre stations from the body origin o along body x (m, forward +);
    radius_m: (n,) section radii (m); length_m: (n,) section lengths (m).
    """

    x_m: tuple[float, ...]
    radius_m: tuple[float, ...]
    length_m: tuple[float, ...]

    def __post_init__(self) -> None:
        n = len(self.x_m)
        if n < 2 or len(self.radius_m) != n or len(self.length_m) != n:
            raise ValueError("HullSections needs >= 2 sections and equal-length x, radius, length")
        if any(r < 0.0 or not math.isfinite(r) for r in self.radius_m):
            raise ValueError("HullSections.radius_m must be finite and >= 0")
        if any(L <= 0.0 or not math.isfinite(L) for L in self.length_m):
            raise ValueError("HullSections.length_m must be finite and > 0")

    @classmethod
    def from_profile(cls, x_m: Sequence[float], radius_m: Sequence[float], n: int = 48) -> "HullSections":
        """``n`` equal sections of the tabulated profile r(x) (piecewise linear between the
        given stations, m), radius taken at each section's midpoint."""
        x = np.asarray(x_m, dtype=float)
        r = np.asarray(radius_m, dtype=float)
        if x.ndim != 1 or x.shape != r.shape or x.size < 2 or np.any(np.diff(x) <= 0):
            raise ValueError("hull profile needs increasing stations x_m and radii of the same length")
        edges = np.linspace(x[0], x[-1], n + 1)
        mid = 0.5 * (edges[1:] + edges[:-1])
        return cls(tuple(mid.tolist()), tuple(np.interp(mid, x, r).tolist()),
                   tuple(np.diff(edges).tolist()))

    @classmethod
    def spheroid(cls, a_m: float, b_m: float, n: int = 48, x0_m: float = 0.0) -> "HullSections":
        """Prolate spheroid of semi-axes ``a_m`` (along x) and ``b_m``, centred at ``x0_m``."""
        edges = np.linspace(-a_m, a_m, n + 1)
        mid = 0.5 * (edges[1:] + edges[:-1])
        rad = b_m * np.sqrt(np.clip(1.0 - (mid / a_m) ** 2, 0.0, None))
        return cls(tuple((mid + x0_m).tolist()), tuple(rad.tolist()), tuple(np.diff(edges).tolist()))

    @property
    def n(self) -> int:
        return len(self.x_m)

    @property
    def volume_m3(self) -> float:
        """Volume of the sectioned hull, m^3."""
        return float(sum(math.pi * r * r * L for r, L in zip(self.radius_m, self.length_m, strict=False)))

    @property
    def centroid_x_m(self) -> float:
        """Station of the sectioned hull's centroid along body x, m."""
        return float(sum(math.pi * r * r * L * x
                         for x, r, L in zip(self.x_m, self.radius_m, self.length_m, strict=False))
                     / self.volume_m3)

    @property
    def x_absmax_m(self) -> float:
        """Largest |station| +- half a section length: bounds the hull's axial extent."""
        return max(abs(x) + 0.5 * L for x, L in zip(self.x_m, self.length_m, strict=False))

    @property
    def r_max_m(self) -> float:
        return max(self.radius_m)

    def as_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, r, L) as contiguous float64 arrays (for the native kernel)."""
        return (np.ascontiguousarray(self.x_m, dtype=float), np.ascontiguousarray(self.radius_m, dtype=float),
                np.ascontiguousarray(self.length_m, dtype=float))


@dataclass(frozen=True)
class SurfaceState:
    """Result of :func:`surface_wrench`: buoyancy force (world z, N), its torque about o in B
    axes (3,) N m, submerged fraction f (0..1) and the centre of buoyancy in B (3,) m (o when
    f = 0)."""

    force_z_N: float
    torque_B_Nm: tuple[float, float, float]
    fraction: float
    centre_B_m: tuple[float, float, float]


def surface_wrench(sec: HullSections, R_WB: Sequence[float], z_o_m: float, buoyancy_full_N: float,
                   r_full_B_m: Sequence[float] | None = None) -> SurfaceState:
    """Buoyancy of the submerged part of the hull (module docstring).

    R_WB: body-to-world rotation, 9 numbers row-major (``d.xmat``); z_o_m: world z of o
    (m, up, surface at 0); buoyancy_full_N: rho g V of the fully submerged vehicle (N);
    r_full_B_m: point of o's frame where the full buoyancy acts ((0, 0, x_c) of the
    sections by default, see module docstring).  The arithmetic is that of the C kernel
    (:data:`C_SOURCE`), operation for operation.
    """
    R = [float(v) for v in R_WB]
    R20, R21, R22 = R[6], R[7], R[8]
    if r_full_B_m is None:
        r_full_B_m = (sec.centroid_x_m, 0.0, 0.0)
    rf = [float(v) for v in r_full_B_m]
    s = math.sqrt(max(0.0, 1.0 - R20 * R20))
    inv_v = 1.0 / sec.volume_m3
    vs = sa = sx = sn = 0.0
    for x, r, L in zip(sec.x_m, sec.radius_m, sec.length_m, strict=False):
        cz = z_o_m + R20 * x
        if s < 1e-9:
            a = math.pi * r * r if cz < 0.0 else 0.0
            mn = 0.0
        else:
            d = -cz / s
            a = segment_area(d, r)
            mn = segment_moment(d, r)
        w = a * L
        vs += w
        sx += w * x
        sn += mn * L
    sa = vs
    f = sa * inv_v
    if f <= 0.0:
        return SurfaceState(0.0, (0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0))
    inv = 1.0 / sa
    cx = sx * inv - rf[0]
    if s < 1e-9:
        cy = -rf[1]
        cz_ = -rf[2]
    else:
        cy = sn * R21 / s * inv - rf[1]
        cz_ = sn * R22 / s * inv - rf[2]
    Fb = buoyancy_full_N * f
    # force in B: Fb * (R20, R21, R22); torque = c x F
    fbx, fby, fbz = Fb * R20, Fb * R21, Fb * R22
    tx = cy * fbz - cz_ * fby
    ty = cz_ * fbx - cx * fbz
    tz = cx * fby - cy * fbx
    return SurfaceState(Fb, (tx, ty, tz), f, (cx, cy, cz_))


def surface_kernel(sec: HullSections, r_full_B_m: Sequence[float] | None = None):
    """The per-step form for the Python kernel: ``f(R9, z_o, buoy) -> (frac, fz, tx, ty, tz)``
    with R9 the 9 floats of ``d.xmat`` (row-major), z_o the world z of o (m), buoy the full
    buoyancy rho g V (N); returns the submerged fraction, the buoyancy force along world z
    (N) and its torque about o in B axes (N m).  Fast path (module docstring): fully
    submerged gives (1, buoy, 0, 0, 0) after a handful of multiplications, fully dry
    (0, 0, 0, 0, 0); otherwise :func:`surface_wrench` (the C kernel's arithmetic)."""
    xmax, rmax = sec.x_absmax_m, sec.r_max_m
    rf = tuple(float(v) for v in (r_full_B_m if r_full_B_m is not None else (sec.centroid_x_m, 0.0, 0.0)))
    sqrt = math.sqrt

    def surface(R9: Sequence[float], z_o: float, buoy: float) -> tuple[float, float, float, float, float]:
        R20 = R9[6]
        s2 = 1.0 - R20 * R20
        reach = (R20 if R20 >= 0.0 else -R20) * xmax + rmax * sqrt(s2 if s2 > 0.0 else 0.0)
        if z_o + reach <= 0.0:
            return 1.0, buoy, 0.0, 0.0, 0.0
        if z_o - reach >= 0.0:
            return 0.0, 0.0, 0.0, 0.0, 0.0
        st = surface_wrench(sec, R9, z_o, buoy, rf)
        tx, ty, tz = st.torque_B_Nm
        return st.fraction, st.force_z_N, tx, ty, tz

    return surface


#: The same computation in C for the native stepper (see auvsim.plant.hydrodynamics): adds the
#: buoyancy force (world z) to ``*fz`` and its torque (B axes) to ``t[0..2]``, returns f.
C_SOURCE = r"""
static double auv_surface(const double* R, double z_o, int n, const double* xs, const double* rs,
                          const double* ls, double inv_v, const double* rf, double buoy,
                          double* fz, double* t) {
  double R20 = R[6], R21 = R[7], R22 = R[8];
  double s2 = 1.0 - R20 * R20; double s = sqrt(s2 > 0.0 ? s2 : 0.0);
  double vs = 0.0, sx = 0.0, sn = 0.0;
  for (int i = 0; i < n; ++i) {
    double x = xs[i], r = rs[i], L = ls[i];
    double cz = z_o + R20 * x, a, mn;
    if (s < 1e-9) { a = cz < 0.0 ? M_PI * r * r : 0.0; mn = 0.0; }
    else {
      double d = -cz / s;
      if (d >= r) { a = M_PI * r * r; mn = 0.0; }
      else if (d <= -r) { a = 0.0; mn = 0.0; }
      else {
        double c = d / r; a = r * r * (acos(-c) + c * sqrt(1.0 - c * c));
        double q = r * r - d * d; mn = -(2.0 / 3.0) * q * sqrt(q);
      }
    }
    double w = a * L; vs += w; sx += w * x; sn += mn * L;
  }
  double f = vs * inv_v;
  if (f <= 0.0) return 0.0;
  double inv = 1.0 / vs, cx = sx * inv - rf[0], cy, czz;
  if (s < 1e-9) { cy = -rf[1]; czz = -rf[2]; }
  else { cy = sn * R21 / s * inv - rf[1]; czz = sn * R22 / s * inv - rf[2]; }
  double Fb = buoy * f;
  double fbx = Fb * R20, fby = Fb * R21, fbz = Fb * R22;
  *fz += Fb;
  t[0] += cy * fbz - czz * fby; t[1] += czz * fbx - cx * fbz; t[2] += cx * fby - cy * fbx;
  return f;
}

/* surface_kernel's fast path, then auv_surface: returns f, adds force and torque. */
static double auv_surface_fast(const double* R, double z_o, int n, const double* xs, const double* rs,
                               const double* ls, double inv_v, const double* rf, double buoy,
                               double xmax, double rmax, double* fz, double* t) {
  double R20 = R[6], s2 = 1.0 - R20 * R20;
  double reach = (R20 >= 0.0 ? R20 : -R20) * xmax + rmax * sqrt(s2 > 0.0 ? s2 : 0.0);
  if (z_o + reach <= 0.0) { *fz += buoy; return 1.0; }
  if (z_o - reach >= 0.0) return 0.0;
  return auv_surface(R, z_o, n, xs, rs, ls, inv_v, rf, buoy, fz, t);
}
"""
