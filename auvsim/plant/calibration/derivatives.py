"""Closed-form longitudinal derivatives of a vehicle made of MuJoCo fluid ellipsoids (eq. 4).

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
``auvsim.plant.hydrodynamics`` lumps M_A). With surge free (constant thrust) a CG below O couples
pitch to surge (``M_uq = m z_G - X_qdot``); the effective pitch inertia is the Schur
complement ``I_y - M_qdot - M_uq^2 / M_uu`` (:meth:`HydroDerivatives.mass_matrix`). With
that, the closed form matches the MuJoCo linearisation to ~1e-6 (tests/test_calibration.py).

This module is the closed form (geom -> derivatives -> eq. 4 -> (A, B)) and its inverse
(:func:`eq13_required_forces`: the forces a given (A, B) needs from a mass matrix); the
package's other modules read its inputs from a compiled model (:mod:`.geometry`), hold the
physical design of the ellipsoid vehicle (:mod:`.design`), write it into the MJCF through
MjSpec (:mod:`.mjcf_edit`) and fit it to eq. 13 (:mod:`.features`, :mod:`.fit`,
:mod:`.eq13_fit`).

References: Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control* (2011),
ch. 6-8 (notation, restoring forces g(eta)); MuJoCo documentation, "Fluid forces /
Ellipsoid model" and ``src/engine/engine_passive.c``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import elliprd

__all__ = [
    "FluidEllipsoid",
    "RigidBodyLongitudinal",
    "HydroDerivatives",
    "ellipsoid_derivatives",
    "ellipsoid_virtual_inertia",
    "eq13_required_forces",
    "geom_terms",
    "longitudinal_derivatives",
    "lumped_added_mass_wq",
    "required_force_matrices",
    "state_space_from_derivatives",
]


def _vec3(value: ArrayLike, name: str) -> np.ndarray:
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


def geom_terms(g: FluidEllipsoid, U: float, rho: float, beta: float) -> dict[str, float]:
    """Closed-form first-order fluid terms of one geom at (U, rho, beta) (module docstring):
    drag factors ``D`` (kg/m), ``D_lin`` (kg/s), Kutta slope ``K`` (kg/m), volume ``V`` (m^3) and
    the local slopes of f_z, f_x and g_y."""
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
    t = geom_terms(g, U, float(density_kgm3), float(viscosity))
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
    F, G = required_force_matrices(A, B, mass_matrix)
    return {
        "Z_theta": F[0, 0], "Z_w": F[0, 1], "Z_q_total": F[0, 2],
        "M_theta": F[1, 0], "M_w": F[1, 1], "M_q_total": F[1, 2],
        "Z_delta": G[0], "M_delta": G[1],
        "lever_m": G[1] / G[0] if G[0] != 0 else float("nan"),
    }





def required_force_matrices(A: np.ndarray, B: np.ndarray, mass_matrix: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 4 read backwards: ``F = M [A rows w, q; columns theta, w, q]`` and ``G = M [B rows w, q]``.

    Args:
        A: (4, 4) state matrix of [theta, w, q, z]; B: (4,) or (4, 1) input matrix of delta.
        mass_matrix: (2, 2) rigid + added mass of (w, q), [[kg, kg m], [kg m, kg m^2]].

    Returns:
        F (2, 3): the force derivatives (Z; M) per theta, w, q (N/rad, N s/m, N s/rad; N m ...),
        G (2,): Z_delta (N/rad), M_delta (N m/rad).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(4)
    Mm = np.asarray(mass_matrix, dtype=float)
    return Mm @ A[1:3, :3], Mm @ B[1:3]


def lumped_added_mass_wq(geoms: Sequence[FluidEllipsoid]) -> np.ndarray:
    """(2, 2) added mass of (w, q) about O, FRD, summed over the geoms (kg, kg m, kg m^2).

    Each geom's virtual masses act at its centre (x_g, z_g):
    ``[[m_Az, -x_g m_Az], [-x_g m_Az, I_Ay + x_g^2 m_Az + z_g^2 m_Ax]]``, the same lumping as
    ``auvsim.plant.hydrodynamics`` applies to the engine.
    """
    MA = np.zeros((2, 2))
    for g in geoms:
        x, _, z = g.position_m
        m_ax, _, m_az = g.added_mass_kg
        MA += np.array([[m_az, -x * m_az], [-x * m_az, g.added_inertia_kgm2[1] + x * x * m_az + z * z * m_ax]])
    return MA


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

