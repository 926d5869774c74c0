"""Analytic linearisation of the vehicle's longitudinal dynamics, and its calibration to eq. 13.

The paper's model (eq. 3/4) in SNAME/Fossen notation, body FRD frame, origin O = the
vehicle's reference point (where the marine state's ``w`` and ``z`` are measured)::

    [m - Z_wdot        -(m x_G + Z_qdot)] [dw/dt]   [Z_theta  Z_w  Z_q + m U        ] [theta]   [Z_delta]
    [-(m x_G + M_wdot)  I_y - M_qdot    ] [dq/dt] = [M_theta  M_w  M_q - m x_G U    ] [w    ] + [M_delta] delta
                                                                                       [q    ]
    dtheta/dt = q,        dz/dt = -U theta + w

Here the hydrodynamic derivatives are *dimensional* (Z_w in kg/s, Z_q in kg m/s, M_w in
kg m/s, M_q in kg m^2/s, Z_delta in N/rad, M_delta in N m/rad); the paper writes them as
``Z_w U`` etc. with U factored out, which is the same thing at one speed.

This module derives every entry from the same physics the MuJoCo vehicle runs:
MuJoCo's ellipsoid fluid model (drag, Kutta lift, Magnus lift, velocity-dependent
added-mass terms, per geom, at the geom centre), the added-mass acceleration term
``-M_A dnu/dt`` the project adds, and buoyancy at the centre of buoyancy.  For an
ellipsoid whose semi-axes are aligned with the body axes, moving at the trim velocity
``(U, 0, 0)``, the first-order terms are closed-form (derived from
``mj_viscousForces``/``mj_addedMassForces`` in MuJoCo's ``engine_passive.c``):

Notation (per geom g; FRD body axes; semi-axes s = (s_x, s_y, s_z) along body x, y, z)

=================  =========================================================  ==========
symbol             meaning                                                    unit
=================  =========================================================  ==========
U                  trim surge speed relative to the water                     m/s
rho, beta          fluid density, MuJoCo's ``viscosity``                      kg/m^3, Pa s
A_x                pi s_y s_z, frontal projected area                         m^2
A_max              pi d_max d_mid (two largest semi-axes)                     m^2
D                  rho (C_blunt A_x + C_slender (A_max - A_x)), drag factor   kg/m
D_lin              beta 3 pi (2/3)(s_x+s_y+s_z), Stokes drag factor           kg/s
K                  C_K rho pi s_y (s_x^2 - s_z^2) / s_z, Kutta lift slope     kg/m
V                  4/3 pi s_x s_y s_z, volume                                 m^3
m_Ax, m_Az, I_Ay   virtual masses / pitch inertia (rho * geom_fluid[6:12])    kg, kg m^2
x_g, z_g           geom centre relative to O                                  m
w_l = w - x_g q    heave velocity of the geom centre                          m/s
=================  =========================================================  ==========

First-order local forces at (U, 0, w_l), pitch rate q::

    f_z   = -(D U + D_lin + K U) w_l  - C_M rho V U q  + m_Ax U q
    f_x   = -(2 D U + D_lin) z_g q                         (axial drag change, u_l = U + z_g q)
    g_y   = (m_Az - m_Ax) U w_l  - beta pi D_eq^3 q       (Munk moment, Stokes torque)

and the stern plane (rotated by ``s * delta`` about body +y, s = +-1 from its hinge axis)
adds ``Z_delta = -s K U^2`` and ``M_delta = -x_p Z_delta + s (m_Az - m_Ax) U^2 + s (x_p - x_h) D U^2``
(drag stays along the flow, so only the Kutta lift, the plane's own Munk moment and the
drag moment arm about the hinge survive).  Moments about O are ``M = z f_x - x f_z + g_y``.
The quadratic angular drag has zero slope at q = 0.

The added mass matrix of a geom about O (w, q block) is
``[[m_Az, -x_g m_Az], [-x_g m_Az, I_Ay + x_g^2 m_Az + z_g^2 m_Ax]]`` (exactly how
``auvsim.hydrodynamics`` lumps M_A). With surge free (constant thrust) a CG below O couples
pitch to surge (``M_uq = m z_G - X_qdot``); the effective pitch inertia is the Schur
complement ``I_y - M_qdot - M_uq^2 / M_uu`` (:meth:`HydroDerivatives.mass_matrix`). With
that, the closed form matches the MuJoCo linearisation to ~1e-6 (tests/test_calibration.py).

Contents: the closed-form model (geom -> derivatives -> eq. 4 -> (A, B)); reading it from a
compiled model (:func:`geometry_from_model`); the physical design of ``models/auv.xml``
(:class:`AUVDesign`) and writing it into the MJCF (:func:`apply_design_to_mjcf`); the bounded
fit (:func:`fit_least_squares`, :func:`calibrate`) with its parameters and bounds
(:data:`CALIBRATION_PARAMETERS`).

References: Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control* (2011),
ch. 6-8 (notation, restoring forces g(eta)); MuJoCo documentation, "Fluid forces /
Ellipsoid model" and ``src/engine/engine_passive.c``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np
from scipy import optimize

__all__ = [
    "FluidEllipsoid",
    "RigidBodyLongitudinal",
    "HydroDerivatives",
    "VehicleGeometry",
    "ellipsoid_derivatives",
    "ellipsoid_virtual_inertia",
    "longitudinal_derivatives",
    "state_space_from_derivatives",
    "geometry_from_model",
    "ENTRY_NAMES",
    "FEATURE_NAMES",
    "entries_of",
    "char_poly",
    "calibration_features",
    "frequency_responses",
    "IO_FREQUENCIES_RAD_S",
    "row_shares",
    "eq13_required_forces",
    "FitParameter",
    "FitResult",
    "fit_least_squares",
    "AUVDesign",
    "CALIBRATION_PARAMETERS",
    "CALIBRATION_FIXED",
    "design_from_values",
    "values_from_design",
    "symlog",
    "Calibration",
    "calibrate",
    "apply_design_to_mjcf",
    "write_design_scene",
    "actuator_sizing",
]

#: The entries of (A, B) that carry physics (rows theta and z are kinematic), as
#: (name, matrix, row, column).
ENTRY_NAMES: tuple[tuple[str, str, int, int], ...] = (
    ("A[w,theta]", "A", 1, 0),
    ("A[w,w]", "A", 1, 1),
    ("A[w,q]", "A", 1, 2),
    ("A[q,theta]", "A", 2, 0),
    ("A[q,w]", "A", 2, 1),
    ("A[q,q]", "A", 2, 2),
    ("B[w]", "B", 1, 0),
    ("B[q]", "B", 2, 0),
)


def entries_of(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """The 8 physical entries of ``(A, B)`` in :data:`ENTRY_NAMES` order.

    Args:
        A: (4, 4) continuous state matrix for x = [theta, w, q, z], 1/s.
        B: (4,) or (4, 1) input matrix for delta (rad).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(4, 1)
    if A.shape != (4, 4):
        raise ValueError(f"A: expected shape (4, 4), got {A.shape}")
    return np.array([(A if mat == "A" else B)[i, j] for _, mat, i, j in ENTRY_NAMES])


def _vec3(value: Sequence[float], name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected 3 finite numbers, got {value!r}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class FluidEllipsoid:
    """One geom of MuJoCo's ellipsoid fluid model, as seen in the vehicle's body frame.

    Attributes:
        name: geom name (for reports).
        semi_axes_m: (3,) semi-axes along the body FRD axes x, y, z, m (already permuted
            when the geom is rotated by multiples of 90 degrees).
        position_m: (3,) geom centre in body FRD relative to the reference point O, m.
        fluidcoef: (5,) MuJoCo ``fluidcoef`` = [C_blunt, C_slender, C_angular, C_K, C_M].
        added_mass_kg: (3,) virtual masses along body x, y, z, kg (rho * geom_fluid[6:9]).
        added_inertia_kgm2: (3,) virtual inertias about body x, y, z, kg m^2.
        plane_sign: 0 for a fixed geom; +1 / -1 for the stern plane when a positive
            delta rotates it about body +y / -y (FRD).
        hinge_position_m: (3,) a point on the plane's hinge axis, body FRD rel. O, m
            (only used when ``plane_sign != 0``).
    """

    name: str
    semi_axes_m: np.ndarray
    position_m: np.ndarray
    fluidcoef: np.ndarray
    added_mass_kg: np.ndarray
    added_inertia_kgm2: np.ndarray
    plane_sign: int = 0
    hinge_position_m: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        s = _vec3(self.semi_axes_m, f"{self.name}.semi_axes_m")
        if np.any(s <= 0):
            raise ValueError(f"{self.name}.semi_axes_m: must be positive, got {s}")
        object.__setattr__(self, "semi_axes_m", s)
        object.__setattr__(self, "position_m", _vec3(self.position_m, f"{self.name}.position_m"))
        c = np.asarray(self.fluidcoef, dtype=float).reshape(-1)
        if c.shape != (5,) or not np.all(np.isfinite(c)):
            raise ValueError(f"{self.name}.fluidcoef: expected 5 finite numbers, got {self.fluidcoef!r}")
        c.setflags(write=False)
        object.__setattr__(self, "fluidcoef", c)
        object.__setattr__(self, "added_mass_kg", _vec3(self.added_mass_kg, f"{self.name}.added_mass_kg"))
        object.__setattr__(self, "added_inertia_kgm2",
                           _vec3(self.added_inertia_kgm2, f"{self.name}.added_inertia_kgm2"))
        object.__setattr__(self, "hinge_position_m",
                           _vec3(self.hinge_position_m, f"{self.name}.hinge_position_m"))
        if self.plane_sign not in (-1, 0, 1):
            raise ValueError(f"{self.name}.plane_sign: must be -1, 0 or +1, got {self.plane_sign}")

    def replace(self, **changes) -> "FluidEllipsoid":
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class RigidBodyLongitudinal:
    """Rigid-body and hydrostatic data of the whole vehicle (plane locked) about O.

    Attributes:
        mass_kg: total rigid-body mass m, kg.
        cg_m: (3,) centre of gravity in body FRD rel. O, m (x_G, y_G, z_G).
        iyy_o_kgm2: rigid-body pitch inertia about the axis through O along body y, kg m^2.
        buoyancy_N: buoyancy B (N, positive) at full submergence.
        cb_m: (3,) centre of buoyancy in body FRD rel. O, m.
        gravity_mps2: magnitude of g, m/s^2.
    """

    mass_kg: float
    cg_m: tuple[float, float, float]
    iyy_o_kgm2: float
    buoyancy_N: float
    cb_m: tuple[float, float, float]
    gravity_mps2: float = 9.81

    def __post_init__(self) -> None:
        for name in ("mass_kg", "iyy_o_kgm2", "buoyancy_N", "gravity_mps2"):
            v = float(getattr(self, name))
            positive = name in ("mass_kg", "iyy_o_kgm2")
            if not np.isfinite(v) or v < 0 or (positive and v == 0):
                raise ValueError(f"{name}: must be finite and {'positive' if positive else '>= 0'}, got {v}")
            object.__setattr__(self, name, v)
        object.__setattr__(self, "cg_m", tuple(_vec3(self.cg_m, "cg_m").tolist()))
        object.__setattr__(self, "cb_m", tuple(_vec3(self.cb_m, "cb_m").tolist()))

    @property
    def weight_N(self) -> float:
        """W = m g, N."""
        return self.mass_kg * self.gravity_mps2


@dataclass(frozen=True)
class HydroDerivatives:
    """Dimensional longitudinal derivatives at one operating point (see module docstring).

    All about the reference point O, FRD. ``Z_q`` and ``M_q`` are hydrodynamic only; the
    rigid-body terms ``m U`` and ``-m x_G U`` are added in :func:`state_space_from_derivatives`.
    """

    speed_mps: float
    mass_kg: float
    x_g_m: float
    iyy_o_kgm2: float
    Z_wdot: float
    Z_qdot: float
    M_wdot: float
    M_qdot: float
    Z_theta: float
    M_theta: float
    Z_w: float
    Z_q: float
    M_w: float
    M_q: float
    Z_delta: float
    M_delta: float
    pitch_rad: float = 0.0
    surge_mass_kg: float = float("inf")
    surge_pitch_coupling_kgm: float = 0.0

    def mass_matrix(self) -> np.ndarray:
        """(2, 2) effective mass matrix of (w, q) about O, [[kg, kg m], [kg m, kg m^2]].

        Eq. 4's rigid + added mass, less the share that goes into surge when the CG (or an
        added-mass centre) is off the x axis: with surge free (constant thrust) the pitch
        acceleration drags the surge acceleration along through ``M_uq = m z_G - X_qdot``,
        so the pitch inertia is the Schur complement ``I_y - M_qdot - M_uq^2 / M_uu``
        (``M_uu = m - X_udot``). The paper's eq. 4 drops this (u-dot = 0).
        """
        m, xg = self.mass_kg, self.x_g_m
        schur = self.surge_pitch_coupling_kgm ** 2 / self.surge_mass_kg
        return np.array([[m - self.Z_wdot, -(m * xg + self.Z_qdot)],
                         [-(m * xg + self.M_wdot), self.iyy_o_kgm2 - self.M_qdot - schur]])

    def force_matrix(self) -> np.ndarray:
        """(2, 3) right-hand side of eq. 4 for (theta, w, q) including the rigid-body terms."""
        m, xg, U = self.mass_kg, self.x_g_m, self.speed_mps
        return np.array([[self.Z_theta, self.Z_w, self.Z_q + m * U],
                         [self.M_theta, self.M_w, self.M_q - m * xg * U]])

    def as_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in dataclasses.fields(self)}


def _geom_terms(g: FluidEllipsoid, U: float, rho: float, beta: float) -> dict[str, float]:
    """Closed-form first-order fluid terms of one geom (see module docstring)."""
    sx, sy, sz = (float(v) for v in g.semi_axes_m)
    c_blunt, c_slender, _c_ang, c_k, c_m = (float(v) for v in g.fluidcoef)
    srt = sorted((sx, sy, sz))
    a_x = np.pi * sy * sz
    a_max = np.pi * srt[2] * srt[1]
    D = rho * (c_blunt * a_x + c_slender * (a_max - a_x))
    d_eq = 2.0 / 3.0 * (sx + sy + sz)
    D_lin = beta * 3.0 * np.pi * d_eq
    K = c_k * rho * np.pi * sy * (sx * sx - sz * sz) / sz
    V = 4.0 / 3.0 * np.pi * sx * sy * sz
    m_ax, _m_ay, m_az = (float(v) for v in g.added_mass_kg)
    return {
        "D": D, "D_lin": D_lin, "K": K, "V": V,
        "Zw_local": -(D * U + D_lin + K * U),
        "Zq_magnus": -c_m * rho * V * U,
        "Zq_addedmass": m_ax * U,
        "Mw_munk": (m_az - m_ax) * U,
        "Mq_stokes": -beta * np.pi * d_eq ** 3,
        "axial_slope": -(2.0 * D * U + D_lin),
    }


def ellipsoid_derivatives(g: FluidEllipsoid, speed_mps: float, density_kgm3: float,
                          viscosity: float = 0.0) -> dict[str, float]:
    """Contribution of one geom to the dimensional derivatives about O.

    Args:
        g: the geom.
        speed_mps: trim surge speed U relative to the water, m/s (> 0).
        density_kgm3: fluid density rho (MuJoCo ``opt.density``), kg/m^3.
        viscosity: MuJoCo ``opt.viscosity`` (Stokes terms), Pa s.

    Returns:
        Dict with Z_w, Z_q, M_w, M_q (fluid only, no rigid-body terms), Z_delta, M_delta
        (zero unless ``g.plane_sign``), and the added-mass entries Z_wdot, Z_qdot, M_wdot,
        M_qdot (negative-definite convention: M_A = -[[Z_wdot, Z_qdot], [M_wdot, M_qdot]]).
    """
    U = float(speed_mps)
    if not np.isfinite(U) or U <= 0:
        raise ValueError(f"speed_mps: must be finite and positive, got {speed_mps}")
    if density_kgm3 <= 0:
        raise ValueError(f"density_kgm3: must be positive, got {density_kgm3}")
    t = _geom_terms(g, U, float(density_kgm3), float(viscosity))
    xg, _yg, zg = (float(v) for v in g.position_m)
    Zw = t["Zw_local"]
    Zq = -xg * Zw + t["Zq_magnus"] + t["Zq_addedmass"]
    Mw = -xg * Zw + t["Mw_munk"]
    Mq = (-xg * Zq + zg * zg * t["axial_slope"] - xg * t["Mw_munk"] + t["Mq_stokes"])
    m_ax, _m_ay, m_az = (float(v) for v in g.added_mass_kg)
    i_ay = float(g.added_inertia_kgm2[1])
    out = {
        "Z_w": Zw, "Z_q": Zq, "M_w": Mw, "M_q": Mq, "Z_delta": 0.0, "M_delta": 0.0,
        "Z_wdot": -m_az, "Z_qdot": xg * m_az, "M_wdot": xg * m_az,
        "M_qdot": -(i_ay + xg * xg * m_az + zg * zg * m_ax),
    }
    if g.plane_sign:
        s = float(g.plane_sign)
        dx_hinge = xg - float(g.hinge_position_m[0])
        Zd = -s * t["K"] * U * U
        out["Z_delta"] = Zd
        out["M_delta"] = (-xg * Zd + s * (m_az - m_ax) * U * U + s * dx_hinge * t["D"] * U * U)
    return out


def longitudinal_derivatives(rigid: RigidBodyLongitudinal, geoms: Sequence[FluidEllipsoid],
                             speed_mps: float, density_kgm3: float, viscosity: float = 0.0,
                             pitch_rad: float = 0.0,
                             added_mass_wq: np.ndarray | None = None) -> HydroDerivatives:
    """Sum the geoms' contributions and the restoring terms into :class:`HydroDerivatives`.

    Args:
        rigid: rigid-body / hydrostatic data about O.
        geoms: the fluid geoms of the whole vehicle (hull, fins, stern plane).
        speed_mps: trim surge speed U, m/s.
        density_kgm3: fluid density, kg/m^3.
        viscosity: MuJoCo ``opt.viscosity``, Pa s.
        pitch_rad: trim pitch theta_0, rad (enters the restoring derivatives only).
        added_mass_wq: optional (2, 2) added-mass matrix of (w, q) about O that replaces
            the per-geom sum (use the one the vehicle's hydrodynamics module applies).
    """
    keys = ("Z_w", "Z_q", "M_w", "M_q", "Z_delta", "M_delta", "Z_wdot", "Z_qdot", "M_wdot", "M_qdot")
    tot = dict.fromkeys(keys, 0.0)
    n_plane = 0
    for g in geoms:
        contrib = ellipsoid_derivatives(g, speed_mps, density_kgm3, viscosity)
        for k in keys:
            tot[k] += contrib[k]
        n_plane += bool(g.plane_sign)
    if n_plane == 0:
        raise ValueError("geoms: no stern-plane geom (plane_sign != 0) among them")
    if added_mass_wq is not None:
        MA = np.asarray(added_mass_wq, dtype=float)
        if MA.shape != (2, 2):
            raise ValueError(f"added_mass_wq: expected shape (2, 2), got {MA.shape}")
        tot["Z_wdot"], tot["Z_qdot"] = -MA[0, 0], -MA[0, 1]
        tot["M_wdot"], tot["M_qdot"] = -MA[1, 0], -MA[1, 1]
    W, B = rigid.weight_N, rigid.buoyancy_N
    xG, _, zG = rigid.cg_m
    m_uu = rigid.mass_kg + sum(float(g.added_mass_kg[0]) for g in geoms)
    m_uq = rigid.mass_kg * zG + sum(float(g.position_m[2] * g.added_mass_kg[0]) for g in geoms)
    xB, _, zB = rigid.cb_m
    th = float(pitch_rad)
    # Fossen (2011) eq. 4.6, tau_restoring = -g(eta), derivative wrt theta at phi = 0.
    Z_theta = -(W - B) * np.sin(th)
    M_theta = -(zG * W - zB * B) * np.cos(th) + (xG * W - xB * B) * np.sin(th)
    return HydroDerivatives(
        speed_mps=float(speed_mps), mass_kg=rigid.mass_kg, x_g_m=xG, iyy_o_kgm2=rigid.iyy_o_kgm2,
        Z_theta=Z_theta, M_theta=M_theta, pitch_rad=th, surge_mass_kg=m_uu,
        surge_pitch_coupling_kgm=m_uq, **tot,
    )


def state_space_from_derivatives(der: HydroDerivatives) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 4 solved for the state derivative: continuous (A (4, 4), B (4, 1)).

    Rows theta and z are the kinematics ``dtheta/dt = q`` and
    ``dz/dt = -U cos(theta_0) theta + cos(theta_0) w`` (eq. 3 at theta_0 = 0).
    """
    Mm = der.mass_matrix()
    F = der.force_matrix()
    G = np.array([der.Z_delta, der.M_delta])
    rows = np.linalg.solve(Mm, F)
    b = np.linalg.solve(Mm, G)
    c = np.cos(der.pitch_rad)
    A = np.zeros((4, 4))
    A[0, 2] = 1.0
    A[1, :3] = rows[0]
    A[2, :3] = rows[1]
    A[3, 0] = -der.speed_mps * c
    A[3, 1] = c
    B = np.array([[0.0], [b[0]], [b[1]], [0.0]])
    return A, B


def eq13_required_forces(A: np.ndarray, B: np.ndarray, mass_matrix: np.ndarray) -> dict[str, float]:
    """Invert eq. 4: the force derivatives a given (A, B) requires for a given mass matrix.

    ``F = M [A rows w, q]`` and ``G = M [B rows w, q]``; returned per unit of the heave mass
    ``M[0, 0]`` is not applied: values are dimensional for the mass matrix given.

    Args:
        A: (4, 4) state matrix; B: (4,) or (4, 1) input matrix.
        mass_matrix: (2, 2) rigid + added mass of (w, q) about O.

    Returns:
        Dict with Z_theta, Z_w, Z_q_total (= Z_q + m U), M_theta, M_w, M_q_total
        (= M_q - m x_G U), Z_delta, M_delta, and ``lever_m`` = M_delta / Z_delta.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(4)
    Mm = np.asarray(mass_matrix, dtype=float)
    F = Mm @ A[1:3, :3]
    G = Mm @ B[1:3]
    return {
        "Z_theta": F[0, 0], "Z_w": F[0, 1], "Z_q_total": F[0, 2],
        "M_theta": F[1, 0], "M_w": F[1, 1], "M_q_total": F[1, 2],
        "Z_delta": G[0], "M_delta": G[1],
        "lever_m": G[1] / G[0] if G[0] != 0 else float("nan"),
    }


# --------------------------------------------------------------------------------------
# Generic bounded least-squares fit on normalised entries
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FitParameter:
    """One fitted physical parameter with its plausible range.

    Attributes:
        name: parameter name (a field of the design dataclass being fitted).
        lower, upper: plausible bounds in SI units (the justification lives in ``why``).
        unit: unit string for reports.
        why: one-line justification of the bounds (source or physical argument).
    """

    name: str
    lower: float
    upper: float
    unit: str
    why: str

    def __post_init__(self) -> None:
        if not (np.isfinite(self.lower) and np.isfinite(self.upper) and self.lower < self.upper):
            raise ValueError(f"{self.name}: bounds must be finite with lower < upper, "
                             f"got [{self.lower}, {self.upper}]")


@dataclass(frozen=True, eq=False)
class FitResult:
    """Outcome of :func:`fit_least_squares`.

    Attributes:
        values: fitted value per parameter name, SI units.
        at_bound: per parameter, "lower", "upper" or "" (interior), with a relative
            tolerance of 1e-3 of the range.
        entries_fit: (8,) model entries at the optimum (:data:`ENTRY_NAMES` order).
        entries_target: (8,) target entries.
        residuals: (8,) normalised residuals (model - target) / scale.
        scales: (8,) the normalisation used per entry.
        cost: 0.5 * sum(residuals**2) (before any robust loss).
        success, message, nfev: from scipy.optimize.least_squares.
        starts: number of multi-start runs; the best is kept.
    """

    values: Mapping[str, float]
    at_bound: Mapping[str, str]
    entries_fit: np.ndarray
    entries_target: np.ndarray
    residuals: np.ndarray
    scales: np.ndarray
    cost: float
    success: bool
    message: str
    nfev: int
    starts: int


def fit_least_squares(model_entries, params: Sequence[FitParameter], target: np.ndarray,
                      scales: np.ndarray, x0: Mapping[str, float] | None = None,
                      weights: np.ndarray | None = None, n_starts: int = 8,
                      seed: int = 0, loss: str = "linear") -> FitResult:
    """Bounded least squares of normalised entries over physical parameters.

    The fit works in the unit box: each parameter is mapped linearly from [lower, upper]
    to [0, 1] so that the solver's steps and tolerances are scale free.

    Args:
        model_entries: callable ``dict[name -> value] -> (8,) entries`` (raise ValueError
            for a parameter set that does not make a vehicle; it is scored as a large residual).
        params: the fitted parameters and their bounds.
        target: (n,) target entries.
        scales: (n,) normalisation of each residual (> 0).
        x0: optional starting values (interior of the bounds); otherwise the box centre.
        weights: optional (n,) extra weights of the normalised residuals.
        n_starts: number of starts (the first is x0 / the centre, the others uniformly
            random in the box from ``numpy.random.default_rng(seed)``).
        seed: seed of the multi-start draws.
        loss: scipy least_squares loss ("linear", "soft_l1", ...).

    Returns:
        A :class:`FitResult` for the best start.
    """
    target = np.asarray(target, dtype=float)
    scales = np.asarray(scales, dtype=float)
    if target.shape != scales.shape:
        raise ValueError(f"scales: shape {scales.shape} does not match target {target.shape}")
    if np.any(scales <= 0):
        raise ValueError("scales: must be positive")
    w = np.ones_like(target) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != target.shape or np.any(w < 0):
        raise ValueError("weights: must be non-negative with the shape of target")
    if not params:
        raise ValueError("params: at least one parameter is needed")
    lo = np.array([p.lower for p in params])
    hi = np.array([p.upper for p in params])
    names = [p.name for p in params]

    def to_values(u: np.ndarray) -> dict[str, float]:
        return {n: float(v) for n, v in zip(names, lo + np.clip(u, 0.0, 1.0) * (hi - lo))}

    def resid(u: np.ndarray) -> np.ndarray:
        try:
            e = np.asarray(model_entries(to_values(u)), dtype=float)
        except (ValueError, np.linalg.LinAlgError):
            return np.full_like(target, 1e3)
        if e.shape != target.shape or not np.all(np.isfinite(e)):
            return np.full_like(target, 1e3)
        return w * (e - target) / scales

    rng = np.random.default_rng(seed)
    starts = []
    if x0 is not None:
        missing = [n for n in names if n not in x0]
        if missing:
            raise ValueError(f"x0: missing parameters {missing}")
        u0 = np.array([(x0[n] - l) / (h - l) for n, l, h in zip(names, lo, hi)])
        starts.append(np.clip(u0, 1e-3, 1 - 1e-3))
    else:
        starts.append(np.full(len(names), 0.5))
    for _ in range(max(0, n_starts - 1)):
        starts.append(rng.uniform(0.02, 0.98, len(names)))

    best = None
    for u0 in starts:
        sol = optimize.least_squares(resid, u0, bounds=(0.0, 1.0), loss=loss, x_scale=1.0,
                                     xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=4000)
        c = 0.5 * float(np.sum(resid(sol.x) ** 2))
        if best is None or c < best[0]:
            best = (c, sol)
    cost, sol = best
    values = to_values(sol.x)
    at_bound = {}
    for n, u in zip(names, sol.x):
        at_bound[n] = "lower" if u <= 1e-3 else ("upper" if u >= 1 - 1e-3 else "")
    e = np.asarray(model_entries(values), dtype=float)
    return FitResult(
        values=values, at_bound=at_bound, entries_fit=e, entries_target=target,
        residuals=(e - target) / scales, scales=scales, cost=cost, success=bool(sol.success),
        message=str(sol.message), nfev=int(sol.nfev), starts=len(starts),
    )


# --------------------------------------------------------------------------------------
# Reading the analytic model's inputs from a compiled MuJoCo model
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class VehicleGeometry:
    """What the analytic model needs from a compiled vehicle, in body FRD about O.

    Attributes:
        rigid: rigid-body / hydrostatic data (plane included, locked at delta = 0).
        geoms: the fluid geoms (the stern plane's with ``plane_sign != 0``).
        added_mass_wq: (2, 2) added mass of (w, q) about O from the same per-geom virtual
            masses the engine uses (lumped exactly like ``auvsim.hydrodynamics``).
        density_kgm3, viscosity: fluid properties (``m.opt``).
    """

    rigid: RigidBodyLongitudinal
    geoms: tuple[FluidEllipsoid, ...]
    added_mass_wq: np.ndarray
    density_kgm3: float
    viscosity: float

    def derivatives(self, speed_mps: float, pitch_rad: float = 0.0) -> HydroDerivatives:
        """:func:`longitudinal_derivatives` of this geometry at ``speed_mps``."""
        return longitudinal_derivatives(self.rigid, self.geoms, speed_mps, self.density_kgm3,
                                        self.viscosity, pitch_rad=pitch_rad,
                                        added_mass_wq=self.added_mass_wq)

    def state_space(self, speed_mps: float, pitch_rad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Analytic continuous (A (4, 4), B (4, 1)) at ``speed_mps``."""
        return state_space_from_derivatives(self.derivatives(speed_mps, pitch_rad))


def _semi_axes(geom_type: int, size: np.ndarray) -> np.ndarray:
    """MuJoCo's ``mju_geomSemiAxes`` for the primitive types."""
    import mujoco

    t = int(geom_type)
    if t == int(mujoco.mjtGeom.mjGEOM_SPHERE):
        return np.array([size[0]] * 3)
    if t == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
        return np.array([size[0], size[0], size[1] + size[0]])
    if t == int(mujoco.mjtGeom.mjGEOM_CYLINDER):
        return np.array([size[0], size[0], size[1]])
    return np.array(size[:3], dtype=float)


def geometry_from_model(m, root_body: str | int = "auv", plane_joint: str | None = "stern_plane",
                        buoyancy_N: float | None = None, plane_body: str | None = None,
                        ) -> VehicleGeometry:
    """Extract :class:`VehicleGeometry` from a compiled ``mujoco.MjModel``.

    Every geom of the vehicle's subtree with fluid interaction on is read at the reference
    configuration (free joint at identity attitude, all hinges at 0): its centre relative
    to the root body's origin O and the permutation taking its axes to the body axes
    (geoms must be aligned with the body axes up to 90-degree turns). Positions and axes
    are converted to FRD with :mod:`auvsim.frames`. Geoms of the body moved by
    ``plane_joint`` are the stern plane; their ``plane_sign`` comes from the hinge axis.

    Args:
        m: compiled model (``opt.density`` > 0).
        root_body: name or id of the vehicle body (with the free joint).
        plane_joint: name of the stern-plane hinge; None with ``plane_body`` for a plane
            welded to the vehicle (hinge axis taken as MuJoCo body +y through the plane
            body's origin); None without it: no plane.
        buoyancy_N: buoyancy at full submergence, N; default ``m g`` (neutral).
        plane_body: name of the plane's body when ``plane_joint`` is None.
    """
    import mujoco

    from auvsim import frames

    bid = root_body if isinstance(root_body, int) else mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, root_body)
    if bid < 0:
        raise ValueError(f"root_body: no body {root_body!r}")
    rho = float(m.opt.density)
    if rho <= 0:
        raise ValueError("m.opt.density: must be positive for the fluid model")
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    fj = int(m.body_jntadr[bid])
    qa = int(m.jnt_qposadr[fj])
    d.qpos[qa + 3:qa + 7] = [1.0, 0.0, 0.0, 0.0]
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    R_WB = d.xmat[bid].reshape(3, 3)
    p_WB = d.xpos[bid].copy()
    if plane_joint is not None:
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, plane_joint)
        if jid < 0:
            raise ValueError(f"plane_joint: no joint {plane_joint!r}")
        plane_bid = int(m.jnt_bodyid[jid])
        axis_W, anchor_W = d.xaxis[jid].copy(), d.xanchor[jid].copy()
    elif plane_body is not None:
        plane_bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, plane_body)
        if plane_bid < 0:
            raise ValueError(f"plane_body: no body {plane_body!r}")
        axis_W = d.xmat[plane_bid].reshape(3, 3)[:, 1].copy()
        anchor_W = d.xpos[plane_bid].copy()
    else:
        plane_bid, axis_W, anchor_W = -1, R_WB[:, 1].copy(), p_WB.copy()
    axis_frd = frames.vec_mj_to_ned(R_WB.T @ axis_W)
    if abs(abs(axis_frd[1]) - 1.0) > 1e-6:
        raise ValueError(f"plane_joint: hinge axis {axis_frd} (FRD) is not along body y")
    plane_sign = int(np.sign(axis_frd[1]))
    hinge_frd = frames.vec_mj_to_ned(R_WB.T @ (anchor_W - p_WB))

    def in_subtree(b: int) -> bool:
        while b > 0:
            if b == bid:
                return True
            b = int(m.body_parentid[b])
        return False

    geoms = []
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if not in_subtree(b) or m.geom_fluid[g, 0] == 0.0:
            continue
        R_Bg = R_WB.T @ d.geom_xmat[g].reshape(3, 3)
        R_bg = frames.S @ R_Bg  # geom axes expressed in FRD
        perm = np.abs(R_bg)
        if not np.allclose(perm, np.round(perm), atol=1e-6):
            raise ValueError(f"geom {g}: not aligned with the body axes (R_bg = {R_bg.round(4)})")
        P = np.round(perm)  # P[i, k] = 1 when geom axis k lies along body axis i
        semi_g = _semi_axes(m.geom_type[g], m.geom_size[g])
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        geoms.append(FluidEllipsoid(
            name=name,
            semi_axes_m=P @ semi_g,
            position_m=frames.vec_mj_to_ned(R_WB.T @ (d.geom_xpos[g] - p_WB)),
            fluidcoef=m.geom_fluid[g, 1:6].copy(),
            added_mass_kg=P @ (rho * m.geom_fluid[g, 6:9]),
            added_inertia_kgm2=P @ (rho * m.geom_fluid[g, 9:12]),
            plane_sign=plane_sign if b == plane_bid else 0,
            hinge_position_m=hinge_frd,
        ))
    # rigid body of the subtree about O, FRD
    mass = 0.0
    first = np.zeros(3)
    iyy = 0.0
    e_y_W = R_WB @ frames.vec_ned_to_mj(np.array([0.0, 1.0, 0.0]))
    for b in range(1, m.nbody):
        if not in_subtree(b):
            continue
        mb = float(m.body_mass[b])
        r_W = d.xipos[b] - p_WB
        R_i = d.ximat[b].reshape(3, 3)
        I_W = R_i @ np.diag(m.body_inertia[b]) @ R_i.T
        mass += mb
        first += mb * r_W
        r_perp = r_W - (r_W @ e_y_W) * e_y_W
        iyy += float(e_y_W @ I_W @ e_y_W) + mb * float(r_perp @ r_perp)
    cg_frd = frames.vec_mj_to_ned(R_WB.T @ (first / mass))
    gmag = float(np.linalg.norm(m.opt.gravity))
    rigid = RigidBodyLongitudinal(
        mass_kg=mass, cg_m=tuple(cg_frd), iyy_o_kgm2=iyy,
        buoyancy_N=mass * gmag if buoyancy_N is None else float(buoyancy_N),
        cb_m=(0.0, 0.0, 0.0), gravity_mps2=gmag,
    )
    # (w, q) added mass about O in FRD from the per-geom sum (same lumping as hydrodynamics)
    MA = np.zeros((2, 2))
    for g in geoms:
        x, _, z = g.position_m
        m_ax, _, m_az = g.added_mass_kg
        MA += np.array([[m_az, -x * m_az], [-x * m_az, g.added_inertia_kgm2[1] + x * x * m_az + z * z * m_ax]])
    return VehicleGeometry(rigid=rigid, geoms=tuple(geoms), added_mass_wq=MA,
                           density_kgm3=rho, viscosity=float(m.opt.viscosity))


# --------------------------------------------------------------------------------------
# Ellipsoid virtual inertia (MuJoCo's compile-time formulas, Tuckerman 1925)
# --------------------------------------------------------------------------------------


def ellipsoid_virtual_inertia(semi_axes_m: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Virtual masses and inertias per unit density of an ellipsoid, in its own axes.

    ``kappa_i = int_0^inf r_i r_j r_k / sqrt((r_i^2+l)^3 (r_j^2+l) (r_k^2+l)) dl``,
    ``m_A,i = V kappa_i / (2 - kappa_i)``,
    ``I_A,i = V/5 (r_j^2 - r_k^2)^2 (kappa_k - kappa_j) / (2 (r_j^2 - r_k^2) + (r_j^2 + r_k^2)(kappa_j - kappa_k))``
    (MuJoCo documentation, "Fluid forces / Added mass"); multiply by rho for kg, kg m^2.

    Args:
        semi_axes_m: (3,) semi-axes, m.

    Returns:
        (m_A / rho (3,) in m^3, I_A / rho (3,) in m^5) - what MuJoCo stores in geom_fluid[6:12].
    """
    from scipy.special import elliprd

    r = _vec3(semi_axes_m, "semi_axes_m").astype(float)
    if np.any(r <= 0):
        raise ValueError(f"semi_axes_m: must be positive, got {r}")
    # Carlson's R_D(x, y, z) = 3/2 int_0^inf dt / ((t+x)^1/2 (t+y)^1/2 (t+z)^3/2), hence
    # kappa_i = 2/3 r_i r_j r_k R_D(r_j^2, r_k^2, r_i^2)
    kap = np.empty(3)
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        kap[i] = 2.0 / 3.0 * r[0] * r[1] * r[2] * float(elliprd(r[j] ** 2, r[k] ** 2, r[i] ** 2))
    V = 4.0 / 3.0 * np.pi * np.prod(r)
    mA = V * kap / (2.0 - kap)
    IA = np.zeros(3)
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        dr = r[j] ** 2 - r[k] ** 2
        den = 2.0 * dr + (r[j] ** 2 + r[k] ** 2) * (kap[j] - kap[k])
        IA[i] = V / 5.0 * dr * dr * (kap[k] - kap[j]) / den if abs(den) > 1e-300 else 0.0
    return mA, IA


# --------------------------------------------------------------------------------------
# The calibrated design: physical parameters of models/auv.xml
# --------------------------------------------------------------------------------------

#: Density of the stern-plane material (aluminium), kg/m^3 (as in models/auv.xml).
PLANE_MATERIAL_DENSITY = 2700.0
#: Mean structural thickness of a plane half / its root chord: an aluminium plate standing in
#: for a 12 %-thick section (the fluid ellipsoid's thickness is a separate, fluid-only number).
PLANE_PLATE_THICKNESS_OVER_CHORD = 0.08


@dataclass(frozen=True)
class AUVDesign:
    """Physical parameters of the torpedo AUV of ``models/auv.xml`` that the fit may change.

    Geometry follows the MJCF: a prolate-spheroid hull (semi-axes L/2, D/2, D/2) whose centre
    is the CB and body origin O; two vertical fins and a two-half all-moving stern plane of
    the same elliptic planform at the tail; mass = rho * hull volume (neutral buoyancy).

    Attributes (SI):
        length_m: hull length L, m.
        diameter_m: hull diameter D, m.
        k_pitch_over_length: hull body's pitch radius of gyration about its CG / L (-).
        bg_m: CG below CB (z_G - z_B, FRD), m.
        xg_m: whole-vehicle CG ahead of the CB (x_G, FRD), m.
        plane_semichord_m, plane_semispan_m: semi-axes of each plane half's ellipse, m.
        plane_thickness_ratio: semi-thickness / semi-chord of the plane ellipsoids (-).
        plane_station: hinge position x_h / (L/2) (negative: aft), (-).
        plane_cl_alpha: small-angle lift slope of the plane halves (and fins) per rad on
            their planform area pi c s (sets MuJoCo's Kutta coefficient, see ``kutta_for``).
        hull_cn_alpha: hull normal-force slope per rad on the frontal area pi D^2/4.
        hull_cd0: hull axial drag coefficient on the frontal area (blunt coef = C_D0 / 2).
        plane_cd0: profile drag coefficient of fins/plane on their planform area at zero
            incidence (sets the blunt coefficient, see ``fluidcoefs``).
        plane_cf: skin-friction coefficient of fins/plane (slender coefficient).
    """

    length_m: float = 1.6
    diameter_m: float = 0.19
    k_pitch_over_length: float = 0.2236
    bg_m: float = 0.02
    xg_m: float = 0.0
    plane_semichord_m: float = 0.039
    plane_semispan_m: float = 0.054
    plane_thickness_ratio: float = 0.003 / 0.039
    plane_station: float = -0.875
    plane_cl_alpha: float = 3.12
    hull_cn_alpha: float = 1.53
    hull_cd0: float = 0.2
    plane_cd0: float = 0.03
    plane_cf: float = 0.0056

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = float(getattr(self, f.name))
            if not np.isfinite(v):
                raise ValueError(f"AUVDesign.{f.name}: must be finite, got {v}")
            object.__setattr__(self, f.name, v)
        for name in ("length_m", "diameter_m", "k_pitch_over_length", "plane_semichord_m",
                     "plane_semispan_m", "plane_thickness_ratio", "plane_cl_alpha"):
            if getattr(self, name) <= 0:
                raise ValueError(f"AUVDesign.{name}: must be positive, got {getattr(self, name)}")
        if self.diameter_m >= self.length_m:
            raise ValueError("AUVDesign.diameter_m: must be smaller than length_m")
        if not (-1.0 < self.plane_station < 0.0):
            raise ValueError(f"AUVDesign.plane_station: must be in (-1, 0), got {self.plane_station}")
        if self.plane_thickness_ratio >= 1.0:
            raise ValueError("AUVDesign.plane_thickness_ratio: must be < 1 (a thin plane)")
        for name in ("bg_m", "hull_cn_alpha", "hull_cd0", "plane_cd0", "plane_cf"):
            if name != "bg_m" and getattr(self, name) < 0:
                raise ValueError(f"AUVDesign.{name}: must be >= 0, got {getattr(self, name)}")

    def replace(self, **changes) -> "AUVDesign":
        return dataclasses.replace(self, **changes)

    # ---- derived geometry ----------------------------------------------------------------
    @property
    def a(self) -> float:
        """Hull semi-length, m."""
        return 0.5 * self.length_m

    @property
    def b(self) -> float:
        """Hull radius, m."""
        return 0.5 * self.diameter_m

    @property
    def hinge_x_m(self) -> float:
        """Stern-plane shaft position (FRD x rel. CB), m."""
        return self.plane_station * self.a

    def hull_radius_at(self, x_m: float) -> float:
        """Radius of the spheroid at station x (m)."""
        return self.b * float(np.sqrt(max(0.0, 1.0 - (x_m / self.a) ** 2)))

    @property
    def plane_semithickness_m(self) -> float:
        return self.plane_thickness_ratio * self.plane_semichord_m

    @property
    def plane_centre_x_m(self) -> float:
        """Centre of each plane half (mid-chord), m: a quarter chord aft of the shaft."""
        return self.hinge_x_m - 0.5 * self.plane_semichord_m

    @property
    def plane_offset_y_m(self) -> float:
        """Lateral offset of each plane half's centre (and vertical one of each fin), m."""
        return self.hull_radius_at(self.hinge_x_m) + self.plane_semispan_m

    def volume_m3(self) -> float:
        """Hull displaced volume (the fins' is neglected, as in the vehicle), m^3."""
        return 4.0 / 3.0 * np.pi * self.a * self.b * self.b

    def plane_half_mass_kg(self) -> float:
        """One plane half: an aluminium elliptic plate of mean thickness
        ``PLANE_PLATE_THICKNESS_OVER_CHORD`` x chord, kg (not the fluid ellipsoid's thickness)."""
        return (PLANE_MATERIAL_DENSITY * np.pi * self.plane_semichord_m * self.plane_semispan_m
                * self.plane_plate_thickness_m)

    @property
    def plane_plate_thickness_m(self) -> float:
        """Structural thickness of the plane halves, m."""
        return PLANE_PLATE_THICKNESS_OVER_CHORD * 2.0 * self.plane_semichord_m

    def kutta_coefficient(self, cl_alpha: float, semi_axes: Sequence[float]) -> float:
        """MuJoCo Kutta coefficient that gives lift slope ``cl_alpha`` (per rad, planform pi a s)
        for flow along axis 0 and incidence in the (0, 2) plane of an ellipsoid (a, s, c).

        Small-angle Kutta lift of the ellipsoid model: ``L = C_K rho pi s (a^2 - c^2)/c U^2 alpha``
        (module docstring), so ``C_K = cl_alpha a c / (2 (a^2 - c^2))``.  Beyond
        ``alpha ~ c/a`` the model's lift slope falls to ``2 C_K`` (see models/auv_ellipsoid/README.md).
        """
        a, _s, c = (float(v) for v in semi_axes)
        return cl_alpha * a * c / (2.0 * (a * a - c * c))

    def fluidcoefs(self) -> dict[str, tuple[float, float, float, float, float]]:
        """MJCF ``fluidcoef`` of the hull, fin and plane classes."""
        a, b = self.a, self.b
        hull_k = 0.5 * b * b * self.hull_cn_alpha / (a * a - b * b)  # pi b^2/2 C_Na = C_K pi (a^2-b^2)
        cs = (self.plane_semichord_m, self.plane_semispan_m, self.plane_semithickness_m)
        plane_k = self.kutta_coefficient(self.plane_cl_alpha, cs)
        # zero-incidence drag rho pi s (C_b c + C_s (a - c)) = 1/2 rho C_D0 pi a s  (A_max = pi a s)
        r = self.plane_thickness_ratio
        blunt_p = 0.5 * self.plane_cd0 / r - self.plane_cf * (1.0 / r - 1.0)
        if blunt_p < 0:
            raise ValueError(f"AUVDesign.plane_cd0: {self.plane_cd0} is below the friction drag of "
                             f"plane_cf = {self.plane_cf} at thickness ratio {r}")
        return {
            "hull": (0.5 * self.hull_cd0, 0.0, 0.175, hull_k, 0.0),
            "fin": (blunt_p, self.plane_cf, 1.5, plane_k, 0.0),
            "plane": (blunt_p, self.plane_cf, 1.5, plane_k, 0.0),
        }

    def geometry(self, density_kgm3: float = 1025.0, gravity_mps2: float = 9.81,
                 viscosity: float = 0.00122) -> VehicleGeometry:
        """The analytic model's inputs for this design (no MuJoCo involved)."""
        rho = float(density_kgm3)
        coefs = self.fluidcoefs()
        a, b = self.a, self.b
        c_p, s_p, t_p = self.plane_semichord_m, self.plane_semispan_m, self.plane_semithickness_m
        x_p, y_p = self.plane_centre_x_m, self.plane_offset_y_m
        mA_h, IA_h = ellipsoid_virtual_inertia((a, b, b))
        mA_p, IA_p = ellipsoid_virtual_inertia((c_p, s_p, t_p))
        mA_f, IA_f = ellipsoid_virtual_inertia((c_p, t_p, s_p))
        geoms = [FluidEllipsoid("hull", (a, b, b), (0.0, 0.0, 0.0), coefs["hull"], rho * mA_h, rho * IA_h)]
        for name, z in (("fin_top", -y_p), ("fin_bottom", y_p)):
            geoms.append(FluidEllipsoid(name, (c_p, t_p, s_p), (x_p, 0.0, z), coefs["fin"],
                                        rho * mA_f, rho * IA_f))
        hinge = (self.hinge_x_m, 0.0, 0.0)
        # hinge about MuJoCo body +y = FRD -y (auvsim.frames): plane_sign = -1
        for name, y in (("plane_port", -y_p), ("plane_stbd", y_p)):
            geoms.append(FluidEllipsoid(name, (c_p, s_p, t_p), (x_p, y, 0.0), coefs["plane"],
                                        rho * mA_p, rho * IA_p, plane_sign=-1, hinge_position_m=hinge))
        m_tot = rho * self.volume_m3()
        m_pl = 2.0 * self.plane_half_mass_kg()
        if m_pl >= m_tot:
            raise ValueError("AUVDesign: the plane outweighs the displacement")
        m_h = m_tot - m_pl
        # whole-vehicle CG at (xg, 0, bg) FRD: hull CG carries the offset of the plane's mass
        x_h = (m_tot * self.xg_m - m_pl * x_p) / m_h
        z_h = (m_tot * self.bg_m) / m_h
        iyy_h = m_h * (self.k_pitch_over_length * self.length_m) ** 2
        iyy_plane_own = 2.0 * self.plane_half_mass_kg() * (c_p * c_p / 4.0 + self.plane_plate_thickness_m ** 2 / 12.0)
        iyy = iyy_h + m_h * (x_h * x_h + z_h * z_h) + iyy_plane_own + m_pl * x_p * x_p
        rigid = RigidBodyLongitudinal(mass_kg=m_tot, cg_m=(self.xg_m, 0.0, self.bg_m),
                                      iyy_o_kgm2=iyy, buoyancy_N=m_tot * gravity_mps2,
                                      cb_m=(0.0, 0.0, 0.0), gravity_mps2=gravity_mps2)
        MA = np.zeros((2, 2))
        for g in geoms:
            x, _, z = g.position_m
            m_ax, _, m_az = g.added_mass_kg
            MA += np.array([[m_az, -x * m_az], [-x * m_az, g.added_inertia_kgm2[1] + x * x * m_az + z * z * m_ax]])
        return VehicleGeometry(rigid=rigid, geoms=tuple(geoms), added_mass_wq=MA,
                               density_kgm3=rho, viscosity=float(viscosity))

    def mjcf_values(self) -> dict[str, object]:
        """Every MJCF number this design sets, keyed by element/attribute (see
        :func:`apply_design_to_mjcf`)."""
        rho = 1025.0
        m_tot = rho * self.volume_m3()
        m_half = self.plane_half_mass_kg()
        m_pl = 2.0 * m_half
        m_h = m_tot - m_pl
        c_p, s_p, t_p = self.plane_semichord_m, self.plane_semispan_m, self.plane_semithickness_m
        x_p = self.plane_centre_x_m
        y_p = self.plane_offset_y_m
        x_h = (m_tot * self.xg_m - m_pl * x_p) / m_h
        z_h_up = -(m_tot * self.bg_m) / m_h
        iyy_h = m_h * (self.k_pitch_over_length * self.length_m) ** 2
        ixx_h = 0.4 * m_h * self.b ** 2
        # elliptic plates of the structural thickness (the thickness term keeps A + B > C)
        th2 = self.plane_plate_thickness_m ** 2 / 12.0
        pl_ixx = 2.0 * (m_half * (s_p ** 2 / 4.0 + th2) + m_half * y_p ** 2)
        pl_iyy = 2.0 * m_half * (c_p ** 2 / 4.0 + th2)
        pl_izz = 2.0 * (m_half * (c_p ** 2 + s_p ** 2) / 4.0 + m_half * y_p ** 2)
        return {
            "hull.size": (self.a, self.b, self.b),
            "hull.inertial.pos": (x_h, 0.0, z_h_up),
            "hull.inertial.mass": m_h,
            "hull.inertial.diaginertia": (ixx_h, iyy_h, iyy_h),
            "fin.size": (c_p, t_p, s_p),
            "plane.size": (c_p, s_p, t_p),
            "fin_top.pos": (x_p, 0.0, y_p),
            "fin_bottom.pos": (x_p, 0.0, -y_p),
            "stern_plane.body.pos": (self.hinge_x_m, 0.0, 0.0),
            "stern_plane.inertial.pos": (-0.5 * c_p, 0.0, 0.0),
            "stern_plane.inertial.mass": m_pl,
            "stern_plane.inertial.diaginertia": (pl_ixx, pl_iyy, pl_izz),
            "plane_port.pos": (-0.5 * c_p, y_p, 0.0),
            "plane_stbd.pos": (-0.5 * c_p, -y_p, 0.0),
            "thruster.pos": (-self.a, 0.0, 0.0),
            "fluidcoef": self.fluidcoefs(),
        }


# --------------------------------------------------------------------------------------
# Writing a design into the MJCF text (structure, names and comments kept)
# --------------------------------------------------------------------------------------


def _fmt(v: float) -> str:
    s = f"{float(v):.6g}"
    return "0" if s in ("-0", "0") else s


def _fmt_vec(vals: Sequence[float]) -> str:
    return " ".join(_fmt(v) for v in vals)


def _element_span(text: str, pattern: str, after: int = 0, name: str = "") -> tuple[int, int]:
    """(start, end) of the first element matching regex ``pattern`` (its opening tag) after ``after``."""
    import re

    mt = re.compile(pattern).search(text, after)
    if mt is None:
        raise ValueError(f"mjcf: element {name or pattern!r} not found")
    end = text.index(">", mt.start())
    return mt.start(), end + 1


def _set_attr(text: str, span: tuple[int, int], attr: str, value: str, name: str) -> str:
    import re

    start, end = span
    elem = text[start:end]
    pat = re.compile(r'(\s' + re.escape(attr) + r'=")([^"]*)(")')
    if not pat.search(elem):
        raise ValueError(f"mjcf: element {name!r} has no attribute {attr!r}")
    elem = pat.sub(lambda mm: mm.group(1) + value + mm.group(3), elem, count=1)
    return text[:start] + elem + text[end:]


def apply_design_to_mjcf(text: str, design: AUVDesign, thrust_max_N: float | None = None,
                         servo_scale: float | None = None) -> str:
    """Return ``models/auv.xml`` text with every number of ``design`` written in.

    Only attribute values change (element structure, names and comments are kept); the
    elements are found by their names / default classes. Comments quoting old numbers must
    be updated by the caller when the file is edited for good.

    Args:
        text: the MJCF text of models/auv.xml.
        design: the design to write.
        thrust_max_N: new upper thruster ``ctrlrange`` (N); None keeps it.
        servo_scale: factor on the stern-plane servo's ``kp``, ``kv`` and the hinge
            ``armature`` together (same bandwidth and damping ratio, a stronger servo for a
            bigger plane); None keeps them.
    """
    vals = design.mjcf_values()
    coefs = vals["fluidcoef"]
    for cls in ("hull", "fin", "plane"):
        blk = _element_span(text, r'<default class="' + cls + r'">', name=f"default {cls}")
        g = _element_span(text, r"<geom\b", after=blk[1], name=f"default {cls} geom")
        text = _set_attr(text, g, "fluidcoef", _fmt_vec(coefs[cls]), f"default {cls} geom")
        if cls in ("fin", "plane"):
            g = _element_span(text, r"<geom\b", after=blk[1], name=f"default {cls} geom")
            text = _set_attr(text, g, "size", _fmt_vec(vals[f"{cls}.size"]), f"default {cls} geom")
    body = _element_span(text, r'<body name="auv"', name="body auv")
    inert = _element_span(text, r"<inertial\b", after=body[1], name="auv inertial")
    for attr, key in (("pos", "hull.inertial.pos"), ("mass", "hull.inertial.mass"),
                      ("diaginertia", "hull.inertial.diaginertia")):
        v = vals[key]
        text = _set_attr(text, inert, attr, _fmt_vec(v) if isinstance(v, tuple) else _fmt(v), "auv inertial")
        inert = _element_span(text, r"<inertial\b", after=body[1], name="auv inertial")
    for nm, attr, key in (("hull", "size", "hull.size"), ("fin_top", "pos", "fin_top.pos"),
                          ("fin_bottom", "pos", "fin_bottom.pos"),
                          ("plane_port", "pos", "plane_port.pos"),
                          ("plane_stbd", "pos", "plane_stbd.pos")):
        sp = _element_span(text, r'<geom name="' + nm + r'"', name=f"geom {nm}")
        text = _set_attr(text, sp, attr, _fmt_vec(vals[key]), f"geom {nm}")
    sp = _element_span(text, r'<site name="thruster"', name="site thruster")
    text = _set_attr(text, sp, "pos", _fmt_vec(vals["thruster.pos"]), "site thruster")
    pb = _element_span(text, r'<body name="stern_plane"', name="body stern_plane")
    text = _set_attr(text, pb, "pos", _fmt_vec(vals["stern_plane.body.pos"]), "body stern_plane")
    pb = _element_span(text, r'<body name="stern_plane"', name="body stern_plane")
    for attr, key in (("pos", "stern_plane.inertial.pos"), ("mass", "stern_plane.inertial.mass"),
                      ("diaginertia", "stern_plane.inertial.diaginertia")):
        inert = _element_span(text, r"<inertial\b", after=pb[1], name="stern_plane inertial")
        v = vals[key]
        text = _set_attr(text, inert, attr, _fmt_vec(v) if isinstance(v, tuple) else _fmt(v),
                         "stern_plane inertial")
    if thrust_max_N is not None:
        sp = _element_span(text, r'<motor name="thruster"', name="motor thruster")
        text = _set_attr(text, sp, "ctrlrange", f"0 {_fmt(thrust_max_N)}", "motor thruster")
    if servo_scale is not None:
        import re

        if not servo_scale > 0:
            raise ValueError(f"servo_scale: must be > 0, got {servo_scale}")
        sp = _element_span(text, r'<position name="stern_plane_servo"', name="servo")
        elem = text[sp[0]:sp[1]]
        kp0 = float(re.search(r'\skp="([^"]*)"', elem).group(1))
        kv0 = float(re.search(r'\skv="([^"]*)"', elem).group(1))
        text = _set_attr(text, sp, "kp", _fmt(servo_scale * kp0), "servo")
        sp = _element_span(text, r'<position name="stern_plane_servo"', name="servo")
        text = _set_attr(text, sp, "kv", _fmt(servo_scale * kv0), "servo")
        jp = _element_span(text, r'<joint name="stern_plane"', name="joint stern_plane")
        arm0 = float(re.search(r'\sarmature="([^"]*)"', text[jp[0]:jp[1]]).group(1))
        text = _set_attr(text, jp, "armature", _fmt(servo_scale * arm0), "joint stern_plane")
    return text


def write_design_scene(design: AUVDesign, out_dir, models_dir=None, **mjcf_kwargs):
    """Write ``auv.xml`` (with ``design``) and ``scene.xml`` into ``out_dir``; return the scene path.

    Args:
        design: the design.
        out_dir: folder to write into (created).
        models_dir: folder with the source ``auv.xml`` / ``scene.xml`` (default: the calibrated
            ellipsoid vehicle's, models/auv_ellipsoid/).
        **mjcf_kwargs: passed to :func:`apply_design_to_mjcf`.
    """
    from pathlib import Path

    src = Path(models_dir) if models_dir is not None else Path(__file__).resolve().parents[3] / "models" / "auv_ellipsoid"
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "auv.xml").write_text(apply_design_to_mjcf((src / "auv.xml").read_text(), design, **mjcf_kwargs))
    (out / "scene.xml").write_text((src / "scene.xml").read_text())
    return out / "scene.xml"


def actuator_sizing(design: AUVDesign, max_speed_mps: float = 7.0, density_kgm3: float = 1025.0,
                    viscosity: float = 0.00122, kp_per_hinge_stiffness: float = 200.0,
                    servo_kp0: float = 100.0) -> dict[str, float]:
    """Thruster range and servo strength a design needs up to ``max_speed_mps``.

    Returns ``thrust_max_N`` = 1.5 x the axial drag at ``max_speed_mps`` (sum of the geoms'
    ``D U^2 + D_lin U``), ``hinge_stiffness_Nm_rad`` = the plane's Kutta-lift hinge moment per
    rad at that speed (lift at the half-chord centres, a quarter chord aft of the shaft), and
    ``servo_scale`` so that the servo kp is ``kp_per_hinge_stiffness`` times that (servo droop
    0.5 % of the angle; a geared fin actuator is far stiffer than the flow), never below 1
    (relative to ``servo_kp0``). A softer servo lets the plane turn under hydrodynamic hinge
    moments, which the lumped added-mass term (plane at delta = 0) does not follow.
    """
    geo = design.geometry(density_kgm3, 9.81, viscosity)
    U = float(max_speed_mps)
    drag = 0.0
    k_plane = 0.0
    for g in geo.geoms:
        t = _geom_terms(g, U, density_kgm3, viscosity)
        drag += t["D"] * U * U + t["D_lin"] * U
        if g.plane_sign:
            k_plane += t["K"] * U * U * abs(g.position_m[0] - g.hinge_position_m[0])
    scale = max(1.0, kp_per_hinge_stiffness * k_plane / servo_kp0)
    return {"thrust_max_N": 1.5 * drag, "hinge_stiffness_Nm_rad": k_plane, "servo_scale": scale}


# --------------------------------------------------------------------------------------
# The calibration against eq. 13
# --------------------------------------------------------------------------------------

#: Fitted parameters, their plausible ranges and why (the design is built by
#: :func:`design_from_values`; diameter, BG, plane size follow from the ratios).
CALIBRATION_PARAMETERS: tuple[FitParameter, ...] = (
    FitParameter("length_m", 1.0, 6.0, "m",
                 "torpedo AUVs: REMUS 100 1.6 m, REMUS 600 3.3 m, Bluefin-21 4.9 m, HUGIN 1000 4.5-5.5 m"),
    FitParameter("fineness", 5.0, 12.0, "-",
                 "L/D: HUGIN 1000 ~6.9, REMUS 100 8.4, Bluefin-21 9.3, Mk 48 torpedo 11"),
    FitParameter("k_pitch_over_length", 0.18, 0.28, "-",
                 "hull pitch radius of gyration / L: homogeneous spheroid 0.224 +-25 % for mass "
                 "concentrated amidships / at the ends"),
    FitParameter("bg_over_diameter", 0.01, 0.20, "-",
                 "CG below CB / D: REMUS 100 0.105; below 1 % D ballast tolerance dominates, "
                 "above 20 % D leaves no room for payload"),
    FitParameter("plane_chord_over_diameter", 0.1, 0.6, "-",
                 "plane root chord 2c / D: REMUS 100 0.41"),
    FitParameter("plane_span_over_diameter", 0.1, 0.8, "-",
                 "span of one plane half / D: REMUS 100 0.57; beyond 0.8 D a side the tail "
                 "planes outspan the hull's handling envelope"),
    FitParameter("plane_station", -0.95, -0.80, "-",
                 "plane shaft x / (L/2): on the tail cone, REMUS 100 -0.85"),
    FitParameter("plane_cl_alpha", 1.5, 3.5, "1/rad",
                 "low-aspect-ratio fin lift slope: Helmbold AR 1.8 gives 2.4, Prestero's REMUS "
                 "fin with body carry-over 3.12"),
    FitParameter("hull_cn_alpha", 0.5, 2.5, "1/rad",
                 "hull normal-force slope on pi D^2/4: Prestero/Hoerner REMUS 1.5-2"),
    FitParameter("hull_cd0", 0.1, 0.4, "-",
                 "hull axial drag on the frontal area: streamlined bodies 0.1, up to 0.4 (REMUS 100 with its appendages 0.42 [F])"),
)

#: The fixed (not fitted) values, with why.
CALIBRATION_FIXED: dict[str, tuple[float, str]] = {
    "xg_m": (0.0, "CG under the CB: the vehicle is ballasted to trim level with the plane at zero "
                  "(an offset only buys A[w,theta] at the price of a trimmed plane angle)"),
    "plane_thickness_ratio": (0.5, "semi-thickness / semi-chord of the fins' and plane's FLUID "
                                   "ellipsoid: MuJoCo's Kutta lift of an ellipsoid is linear only for "
                                   "tan(alpha) < (c/a)^2 and plateaus beyond; 0.5 keeps it within 5 % "
                                   "of linear to 5 deg and 15 % to 10 deg (0.12, a NACA 0012's real "
                                   "thickness, loses 36 % by 1 deg)"),
    "plane_cd0": (0.03, "fin profile drag on the planform incl. hull interference (Hoerner: "
                        "0.01-0.02 section drag, plus gaps)"),
    "plane_cf": (0.0056, "turbulent flat-plate friction at Re ~ 4e5 (Hoerner)"),
}


def design_from_values(values: Mapping[str, float], base: AUVDesign | None = None) -> AUVDesign:
    """The :class:`AUVDesign` of a set of :data:`CALIBRATION_PARAMETERS` values."""
    base = AUVDesign() if base is None else base
    L = float(values["length_m"])
    D = L / float(values["fineness"])
    fixed = {k: v for k, (v, _why) in CALIBRATION_FIXED.items()}
    return base.replace(
        length_m=L, diameter_m=D,
        k_pitch_over_length=float(values["k_pitch_over_length"]),
        bg_m=float(values["bg_over_diameter"]) * D,
        plane_semichord_m=0.5 * float(values["plane_chord_over_diameter"]) * D,
        plane_semispan_m=0.5 * float(values["plane_span_over_diameter"]) * D,
        plane_station=float(values["plane_station"]),
        plane_cl_alpha=float(values["plane_cl_alpha"]),
        hull_cn_alpha=float(values["hull_cn_alpha"]),
        hull_cd0=float(values["hull_cd0"]),
        **fixed,
    )


def values_from_design(design: AUVDesign) -> dict[str, float]:
    """Inverse of :func:`design_from_values` (for starting points and reports)."""
    D, L = design.diameter_m, design.length_m
    return {
        "length_m": L, "fineness": L / D, "k_pitch_over_length": design.k_pitch_over_length,
        "bg_over_diameter": design.bg_m / D,
        "plane_chord_over_diameter": 2.0 * design.plane_semichord_m / D,
        "plane_span_over_diameter": 2.0 * design.plane_semispan_m / D,
        "plane_station": design.plane_station, "plane_cl_alpha": design.plane_cl_alpha,
        "hull_cn_alpha": design.hull_cn_alpha, "hull_cd0": design.hull_cd0,
    }


def symlog(x: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Signed logarithm ``sign(x) ln(1 + |x| / scale)``: differences of it are log-ratios
    for entries well above ``scale`` and stay finite through a sign change."""
    return np.sign(x) * np.log1p(np.abs(x) / scale)


def char_poly(A: np.ndarray) -> np.ndarray:
    """(3,) coefficients [c2, c1, c0] of det(sI - A3) = s^3 + c2 s^2 + c1 s + c0 of the
    (theta, w, q) block of A (4, 4); the z integrator is left out. Their signs and sizes fix
    the three non-trivial poles (all positive: stable)."""
    A = np.asarray(A, dtype=float)
    if A.shape != (4, 4):
        raise ValueError(f"A: expected shape (4, 4), got {A.shape}")
    return np.poly(A[:3, :3])[1:].real


def calibration_features(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(11,) what the calibration matches: the 8 entries of :data:`ENTRY_NAMES`, then the
    characteristic-polynomial coefficients of :func:`char_poly`."""
    return np.concatenate([entries_of(A, B), char_poly(A)])


FEATURE_NAMES: tuple[str, ...] = tuple(n for n, *_ in ENTRY_NAMES) + ("charpoly c2", "charpoly c1",
                                                                      "charpoly c0")


@dataclass(frozen=True, eq=False)
class Calibration:
    """Result of :func:`calibrate`.

    Attributes:
        design: the best-fitting plausible design.
        fit: the :class:`FitResult`; ``residuals`` / ``entries_fit`` / ``entries_target`` are
            per feature of :func:`calibration_features` (unweighted symlog differences,
            ~ log-ratios); ``cost`` includes the weights and frequency-response terms.
        target_A, target_B: the matrices fitted (eq. 13 unless told otherwise).
        A, B: the analytic model of ``design`` at ``speed_mps``.
        speed_mps: the fit's speed, m/s.
        symlog_floor: relative floor of the symlog normalisation.
        pole_weight: total squared weight of the characteristic-polynomial residuals.
        weights: (11,) the weights of the feature residuals.
        io_weight: total squared weight of the frequency-response terms.
        io_log_ratio: (2, 5) complex ln(G / G_target) of theta/delta, z/delta at
            :data:`IO_FREQUENCIES_RAD_S`.
    """

    design: AUVDesign
    fit: FitResult
    target_A: np.ndarray
    target_B: np.ndarray
    A: np.ndarray
    B: np.ndarray
    speed_mps: float
    symlog_floor: float
    pole_weight: float
    weights: np.ndarray
    io_weight: float
    io_log_ratio: np.ndarray


#: Frequencies (rad/s) at which the calibration compares theta/delta and z/delta: the band
#: of a depth autopilot (eq. 13's pitch-heave mode is at 2.8 rad/s, its slow pole 0.0055 1/s).
IO_FREQUENCIES_RAD_S: tuple[float, ...] = (0.2, 0.5, 1.0, 2.0, 5.0)


def frequency_responses(A: np.ndarray, B: np.ndarray,
                        freqs_rad_s: Sequence[float] = IO_FREQUENCIES_RAD_S) -> np.ndarray:
    """(2, n) complex theta/delta (rad/rad, of the (theta, w, q) block) and z/delta (m/rad)
    at the frequencies ``freqs_rad_s``."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(4, 1)
    out = np.empty((2, len(freqs_rad_s)), dtype=complex)
    for r, (idx, n) in enumerate(((0, 3), (3, 4))):
        for k, w in enumerate(freqs_rad_s):
            out[r, k] = np.linalg.solve(1j * w * np.eye(n) - A[:n, :n], B[:n, 0])[idx]
    return out


def row_shares(A: np.ndarray, B: np.ndarray, pulse_s: float = 1.0, horizon_s: float = 10.0
               ) -> np.ndarray:
    """(8,) dynamical share of each physical entry in its row (:data:`ENTRY_NAMES` order).

    Share of entry (i, j) = ``|A_ij| rms(x_j) / sum_j' |A_ij'| rms(x_j')`` (B with rms(delta)),
    the RMS values taken over the model's own response to a unit plane pulse of ``pulse_s``
    seconds, over ``horizon_s`` seconds. Each of the two rows (w, q) sums to 1. For eq. 13:
    w row [0.007, 0.37, 0.62, 0.003], q row [0.012, 0.23, 0.28, 0.48]: B[w] and A[w,theta]
    hardly move the heave rate, B[q] is half of the pitch acceleration.
    """
    from scipy import signal

    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(4, 1)
    if not (pulse_s > 0 and horizon_s > pulse_s):
        raise ValueError(f"pulse_s/horizon_s: need 0 < pulse_s < horizon_s, got {pulse_s}, {horizon_s}")
    t = np.linspace(0.0, horizon_s, 2001)
    u = np.where(t < pulse_s, 1.0, 0.0)
    _, y, _ = signal.lsim(signal.StateSpace(A, B, np.eye(4), np.zeros((4, 1))), u, t)
    x = np.array([*np.sqrt(np.mean(y[:, :3] ** 2, axis=0)), np.sqrt(np.mean(u ** 2))])
    out = np.zeros(8)
    for r, i in enumerate((1, 2)):
        c = np.abs(np.array([A[i, 0], A[i, 1], A[i, 2], B[i, 0]])) * x
        out[4 * r:4 * r + 4] = c / c.sum()
    return out


def calibrate(target_A: np.ndarray, target_B: np.ndarray, speed_mps: float = 5.0,
              params: Sequence[FitParameter] = CALIBRATION_PARAMETERS,
              base: AUVDesign | None = None, n_starts: int = 8, seed: int = 0,
              symlog_floor: float = 0.1, pole_weight: float = 1.0,
              density_kgm3: float = 1025.0, gravity_mps2: float = 9.81,
              viscosity: float = 0.00122, x0: Mapping[str, float] | None = None,
              fixed_values: Mapping[str, float] | None = None,
              weighting: str = "shares", io_weight: float = 4.0) -> Calibration:
    """Fit the plausible design whose analytic linearisation is closest to (A, B).

    Residual of feature k (:func:`calibration_features`: the 8 physical entries, then the 3
    characteristic-polynomial coefficients): ``w_k (symlog(model_k, s_k) - symlog(target_k, s_k))``
    with ``s_k = symlog_floor * |target_k|``, i.e. close to ``w_k ln(model_k / target_k)``:
    a factor 3 too small costs as much as a factor 3 too large, a sign error about twice
    the log-ratio.

    Weights (``weighting="shares"``, default): ``w_k^2`` = the entry's dynamical share of
    its row (:func:`row_shares` of the target; each row sums to 1) and ``pole_weight / 3``
    for each polynomial coefficient, so the heave row, the pitch row and the poles count
    one unit each (with ``pole_weight = 1``). Equal weights (``"equal"``) let the fit trade
    B[w] = 0.085, which moves eq. 13's heave rate by 0.3 %, one for one against the
    plane's pitch authority B[q]: as the ratio B[q]/B[w] ~ (plane lever) / (pitch radius of
    gyration)^2 is ~2/m for any torpedo against eq. 13's 256/m, the equal-weight optimum
    simply shrinks the plane until both are off by the same factor. The polynomial terms
    keep the poles in view (entries alone can be matched "on average" by an open-loop
    unstable vehicle, while eq. 13 is stable).

    Input-output terms (``io_weight``, default 4: two units per transfer function): the
    complex log-ratios ``ln(G(jw) / G_13(jw))`` (real part: gain, imaginary: phase in rad) of
    theta/delta and z/delta at :data:`IO_FREQUENCIES_RAD_S`. Eq. 13's entry pattern is not
    one a torpedo can have (see models/auv_ellipsoid/README.md), so entries alone pick an arbitrary
    compromise - with share weights a vehicle whose theta/delta is 1/37 of eq. 13's at every
    frequency; the frequency-response terms ask for the plant the eq. 13 controller expects.
    With weight 2 the optimum is a small-plane vehicle whose theta/delta gain is still a
    factor 4 low; with 4 it is within a factor 1.1-1.9 over 0.2-5 rad/s (the report of
    experiments/calibrate_vehicle.py lists the alternatives).

    Args:
        target_A: (4, 4) target state matrix; target_B: (4,) or (4, 1) target input matrix.
        speed_mps: speed of the fit, m/s.
        params: the fitted parameters (default :data:`CALIBRATION_PARAMETERS`).
        base: design supplying every field not fitted.
        n_starts, seed: multi-start of :func:`fit_least_squares`.
        symlog_floor: relative floor of the normalisation (> 0).
        pole_weight: total squared weight of the 3 characteristic-polynomial residuals
            (>= 0; 0: entries only).
        weighting: "shares" (default) or "equal" weights of the 8 entries.
        io_weight: total squared weight of the frequency-response terms (>= 0).
        density_kgm3, gravity_mps2, viscosity: fluid and gravity of the scene.
        x0: starting values (default: ``base``'s, clipped into the box).
        fixed_values: values of :data:`CALIBRATION_PARAMETERS` names held fixed (leave them
            out of ``params``), e.g. ``{"length_m": 1.6}`` for the best vehicle of that length.
    """
    if symlog_floor <= 0:
        raise ValueError(f"symlog_floor: must be > 0, got {symlog_floor}")
    if pole_weight < 0:
        raise ValueError(f"pole_weight: must be >= 0, got {pole_weight}")
    target = calibration_features(target_A, target_B)
    if np.any(target == 0):
        raise ValueError("target_A/target_B: every physical entry must be non-zero")
    s = symlog_floor * np.abs(target)
    if weighting == "shares":
        w = np.concatenate([np.sqrt(row_shares(target_A, target_B)), np.full(3, np.sqrt(pole_weight / 3.0))])
    elif weighting == "equal":
        w = np.concatenate([np.ones(8), np.full(3, np.sqrt(pole_weight / 3.0))])
    else:
        raise ValueError(f"weighting: must be 'shares' or 'equal', got {weighting!r}")

    fixed = dict(fixed_values or {})
    clash = [p.name for p in params if p.name in fixed]
    if clash:
        raise ValueError(f"fixed_values: {clash} are also fitted parameters")

    if io_weight < 0:
        raise ValueError(f"io_weight: must be >= 0, got {io_weight}")
    g13 = frequency_responses(target_A, target_B)
    w_io = np.sqrt(io_weight / (2 * g13.size)) if io_weight > 0 else 0.0
    s_target = symlog(target, s)

    def residual(values: Mapping[str, float]) -> np.ndarray:
        des = design_from_values({**values, **fixed}, base)
        A, B = des.geometry(density_kgm3, gravity_mps2, viscosity).state_space(speed_mps)
        r = w * (symlog(calibration_features(A, B), s) - s_target)
        lr = np.log(frequency_responses(A, B) / g13).ravel()
        return np.concatenate([r, w_io * lr.real, w_io * lr.imag])

    base_d = AUVDesign() if base is None else base
    start = dict(values_from_design(base_d)) if x0 is None else dict(x0)
    start = {p.name: min(max(start[p.name], p.lower + 0.01 * (p.upper - p.lower)),
                         p.upper - 0.01 * (p.upper - p.lower)) for p in params}
    n_res = target.size + 2 * g13.size
    fit = fit_least_squares(residual, params, np.zeros(n_res), np.ones(n_res), x0=start,
                            n_starts=n_starts, seed=seed)
    design = design_from_values({**fit.values, **fixed}, base)
    A, B = design.geometry(density_kgm3, gravity_mps2, viscosity).state_space(speed_mps)
    feats = calibration_features(A, B)
    fit = dataclasses.replace(fit, entries_fit=feats, entries_target=target,
                              residuals=symlog(feats, s) - s_target, scales=s)
    return Calibration(design=design, fit=fit, target_A=np.asarray(target_A, dtype=float),
                       target_B=np.asarray(target_B, dtype=float).reshape(4, 1), A=A, B=B,
                       speed_mps=float(speed_mps), symlog_floor=float(symlog_floor),
                       pole_weight=float(pole_weight), weights=w, io_weight=float(io_weight),
                       io_log_ratio=np.log(frequency_responses(A, B) / g13))
