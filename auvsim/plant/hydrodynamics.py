"""Hydrodynamic terms the MuJoCo ellipsoid fluid model leaves out: added-mass
acceleration term and buoyancy (with current seen through relative velocity).

What MuJoCo already does, per geom with ``fluidshape="ellipsoid"`` (engine_passive.c):
drag, Kutta lift, viscous terms, and the *velocity-dependent* added-mass terms of
Kirchhoff's equations, all with the geom velocity relative to ``m.opt.wind`` (the current).
What it omits is the *acceleration* term ``-M_A nu_r_dot``.  This module supplies it inside
the mass matrix (never as a force from last step's acceleration, which is unstable for
M_A ~ M_RB) together with buoyancy.  One kernel per MjData does both; it runs between
``mj_step1`` and ``mj_step2`` in ``Vehicle.step`` (compiled, see ``NativeStepper``, or in
Python) and as MuJoCo's passive callback inside ``active()`` (``mj_forward``,
``mjd_transitionFD``): the same physics, bit for bit, on every path.

Notation (Fossen 2021, Handbook of Marine Craft Hydrodynamics and Motion Control, ch. 6).  All matrices here are
in MuJoCo body axes B (x fwd, y port, z up) about the body origin o = centre of buoyancy; ``auvsim.plant.frames``
converts to FRD.

    ========  =====================================================================
    nu        body twist [v; omega] (6,), v velocity of o in B (m/s), omega in B (rad/s)
    nu_c      current twist [R^T V_c; 0]; V_c = m.opt.wind, world frame (m/s)
    nu_r      nu - nu_c, velocity relative to the water
    R         R_WB, body-to-world rotation (d.xmat of the vehicle body)
    M_A       lumped added-mass matrix (6, 6) about o, B axes (kg, kg m, kg m^2)
    M_g       diag(rho*geom_fluid[6:9], rho*geom_fluid[9:12]) of geom g, geom frame
    T_g       constant (6, 6) map nu -> geom twist in the geom frame (rigid offset r_g, R_Bg)
    qvel      MuJoCo free-joint velocity [V_o (world); omega (B)]
    G         blkdiag(R, I3), so that nu = G^T qvel for the free joint
    B_f       buoyancy force rho*g*V*f_sub (N), world +z, applied at o
    ========  =====================================================================

Added-mass acceleration term (Kirchhoff's equations in relative velocity, Fossen 2021 ch. 6):
    tau_A = -M_A nu_r_dot,    nu_r_dot = [R^T a_o - omega x v + omega x v_c^B ; omega_dot]
(body-frame derivatives; a uniform constant current has d/dt v_c^B = -omega x v_c^B).  With
qacc = [a_o (world); omega_dot (B)] this is

    tau_A = -M_A G^T qacc  +  M_A [omega x v_r ; 0]

so the generalised mass matrix gains ``G M_A G^T`` (linear block world frame ``R M11 R^T``,
angular block body frame ``M22``, coupling ``R M12``) and the generalised force gains
``G M_A [omega x v_r; 0]``.  ``M_A = sum_g T_g^T M_g T_g`` over every fluid geom of the
vehicle (hull, fins and the stern plane at delta = 0), exactly the inertia whose
velocity-dependent (Coriolis/Munk) terms MuJoCo applies geom by geom, so the assembled
equations are Kirchhoff's equations of the lumped body (tested: energy conservation).

Approximation: the stern plane's share of M_A is lumped at delta = 0 and its coupling to
the hinge rate is dropped.  Its normal added mass is ~3.1 % of the heave added mass; at
20 deg its projection changes by sin^2(20 deg) = 12 % of that share (measured: ideal-fluid
energy drift with the plane held at 0.35 rad is no larger than at 0).

Hydrodynamics models (chosen in the vehicle's ``hydro.toml``, ``auvsim.plant.vehicles``):

* ``ellipsoid``: the above; MuJoCo's fluid model supplies drag, lift and the velocity terms.
* ``maneuvering``: no MuJoCo fluid forces (geoms without fluidshape, ``m.opt.density = 0``);
  the same in-mass-matrix acceleration term with the vehicle's own M_A, plus ONE wrench
  assembly (``_maneuvering_wrench_fn`` / C ``man_wrench``, FRD at o, relative velocity):
  added-mass Coriolis-centripetal ``-C_A(nu_r) nu_r`` (Munk moment included), damping and
  lift derivatives, hull cross-flow drag strip by strip, lifting surfaces on their effective
  incidence (rotation-induced velocity at the fin, stall, induced drag).

Where the other physics enters the one kernel (``HydroTerms._make_kernel`` and the C
``kernel``, kept operation for operation identical):

* HOOK submerged fraction ``s``: scales every manoeuvring term (M_A included): the
  submerged volume fraction of the hull sections (``auvsim.plant.hydrostatics``, next item);
* HOOK restoring: buoyancy ``rho |g| V s`` upward at the centre of the submerged volume (a
  force at o plus its moment), gravity is MuJoCo's;
* HOOK propulsion: ``HydroTerms.set_propulsion(thrust, torque)`` (``ext[0:2]``), set once
  per control interval by the vehicle's propeller (``auvsim.plant.propulsion``);
* HOOK water inertia: ``HydroTerms.set_water_inertia_wrench(w_frd)`` (``ext[2:8]``), set
  once per control interval (``auvsim.plant.water_inertia``); the native loop also ramps
  ``m.opt.wind`` at the water's acceleration (``NativeStepper.set_wind_ramp``).

Buoyancy (``HydroParams.sections`` given, as every shipped vehicle does): the free surface
z = 0 cuts each hull section in a circle segment; the submerged volume and its centroid
are summed section by section (``auvsim.plant.hydrostatics``: the C twin is spliced into the
kernel source below, the Python twin is the same arithmetic), with a fast path when the
hull is wholly under water (force ``rho |g| V`` at o, no moment) or out of it.  Without
sections (a bare ``HydroTerms``): ``B_f = rho |g| V f_sub(h)`` at o, ``f_sub`` the submerged
fraction of a level circle of the hull radius with its axis at depth h.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import platform
import shutil
import subprocess
import tempfile
import warnings
import weakref
from array import array
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from auvsim.plant.hydrostatics import C_SOURCE as _SURFACE_C_SOURCE
from auvsim.plant.hydrostatics import HullSections, surface_kernel

__all__ = [
    "active",
    "is_active",
    "register",
    "unregister",
    "HydroParams",
    "HydroTerms",
    "lumped_added_mass",
    "native_stepper",
    "NativeStepper",
    "submerged_fraction",
    "SYMMETRIC_PATTERN",
]

#: Index pairs (i <= j) of a 6x6 matrix allowed non-zero for a vehicle symmetric about its
#: x-z plane (port/starboard mirror, Fossen 2021 ch. 6): longitudinal {x, z, pitch} and
#: lateral {y, roll, yaw} do not couple.  B axes order: [x, y, z, wx, wy, wz].
SYMMETRIC_PATTERN: frozenset[tuple[int, int]] = frozenset(
    (i, j) for grp in ((0, 2, 4), (1, 3, 5)) for i in grp for j in grp if i <= j
)


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def _twist_map(r_Bg: np.ndarray, R_Bg: np.ndarray) -> np.ndarray:
    """T_g (6, 6): body twist [v; w] at o (B axes) -> geom twist [v_g; w_g] in geom axes."""
    T = np.zeros((6, 6))
    Rt = R_Bg.T
    T[:3, :3] = Rt
    T[:3, 3:] = -Rt @ _skew(r_Bg)  # v_g = R^T (v + w x r) = R^T (v - [r]x w)
    T[3:, 3:] = Rt
    return T


def lumped_added_mass(m: mujoco.MjModel, root_body: int) -> np.ndarray:
    """Added-mass matrix M_A (6, 6) of all fluid geoms in ``root_body``'s subtree, about the
    root body's origin in its axes (MuJoCo B: x fwd, y port, z up), at the model's reference
    configuration qpos0 (stern plane at delta = 0).  Units kg / kg m / kg m^2.

    Uses MuJoCo's own virtual masses (``m.geom_fluid[:, 6:12] * m.opt.density``), so this is
    the inertia whose velocity terms the engine applies.
    """
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    mujoco.mj_kinematics(m, d)
    R_WB = d.xmat[root_body].reshape(3, 3)
    p_WB = d.xpos[root_body]
    M_A = np.zeros((6, 6))
    rho = float(m.opt.density)
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if b == 0 or int(m.body_rootid[b]) != int(m.body_rootid[root_body]):
            continue
        fl = m.geom_fluid[g]
        if fl[0] == 0.0:  # fluid interaction off for this geom
            continue
        R_Wg = d.geom_xmat[g].reshape(3, 3)
        r_Bg = R_WB.T @ (d.geom_xpos[g] - p_WB)
        R_Bg = R_WB.T @ R_Wg
        Mg = np.diag(np.concatenate([rho * fl[6:9], rho * fl[9:12]]))
        T = _twist_map(r_Bg, R_Bg)
        M_A += T.T @ Mg @ T
    return 0.5 * (M_A + M_A.T)


def submerged_fraction(depth_m: float, radius_m: float) -> float:
    """Submerged fraction (0..1) of a horizontal circle of ``radius_m`` (m) whose centre is at
    ``depth_m`` (m, positive down): area of the segment below the surface / (pi r^2)."""
    if depth_m >= radius_m:
        return 1.0
    if depth_m <= -radius_m:
        return 0.0
    c = depth_m / radius_m
    return (math.acos(-c) + c * math.sqrt(1.0 - c * c)) / math.pi


def _level_circle(radius_m: float):
    """The free surface without hull sections, in :func:`auvsim.plant.hydrostatics.surface_kernel`'s
    form ``f(R9, z_o, buoy) -> (frac, fz, 0, 0, 0)``: the level circle of radius ``radius_m``
    at o (:func:`submerged_fraction`), buoyancy ``buoy * frac`` at o, the attitude unused."""
    sub = submerged_fraction

    def surface(R9: Sequence[float], z_o: float, buoy: float) -> tuple[float, float, float, float, float]:
        depth = -z_o  # frames.depth_from_mj_z, inlined
        frac = 1.0 if depth >= radius_m else sub(depth, radius_m)
        fzb = buoy if depth >= radius_m else buoy * frac
        return frac, fzb, 0.0, 0.0, 0.0

    return surface


# ---------------------------------------------------------------------------------------
# The manoeuvring-coefficient model (Fossen 2021 ch. 6-8; Prestero 2001 ch. 3): one wrench
# function, FRD axes at o (the CB), velocities relative to the water.

#: Index of each velocity factor of a damping term: V = [1, u, v, w, p, q, r, |u|, ..., |r|].
VELOCITY_FACTORS: tuple[str, ...] = ("1", "u", "v", "w", "p", "q", "r",
                                     "|u|", "|v|", "|w|", "|p|", "|q|", "|r|")
#: Force/moment component of a term: X Y Z K M N -> 0..5.
WRENCH_COMPONENTS: tuple[str, ...] = ("X", "Y", "Z", "K", "M", "N")


@dataclass(frozen=True)
class FinParams:
    """One lifting surface (or a lumped pair on the hull axis), FRD at o.

    x_m, y_m, z_m: centre of pressure (m, FRD); vertical: lift along body y (rudder-type fin)
    instead of body z; half_rho_S_kg_per_m: 1/2 rho S (kg/m); lift_slope_per_rad: C_L_alpha;
    stall_rad: incidence beyond which C_L falls as sin(2 alpha) (flat-plate-like post-stall);
    induced_drag_factor: k in C_Di = k C_L^2 (1 / (pi e AR)); drag_coefficient: profile C_D0;
    hinge_qpos_adr: MuJoCo qpos address of the hinge that turns the fin (-1: fixed);
    hinge_gain: incidence change per hinge angle (+1: the project's +delta gives a nose-up
    moment for a fin behind o).
    """

    x_m: float
    y_m: float
    z_m: float
    vertical: bool
    half_rho_S_kg_per_m: float
    lift_slope_per_rad: float
    stall_rad: float
    induced_drag_factor: float
    drag_coefficient: float
    hinge_qpos_adr: int = -1
    hinge_gain: float = 1.0


@dataclass(frozen=True)
class ManeuveringParams:
    """Constants of the manoeuvring wrench (all FRD at o, SI).

    M_A_frd: (6, 6) added-mass matrix (its Coriolis-centripetal terms C_A(nu_r) nu_r, the Munk
    moment included, are applied here; its acceleration term sits in MuJoCo's mass matrix);
    terms: damping/lift derivatives as (component 0..5, factor i, factor j, coefficient):
    tau[component] += coefficient * V[i] * V[j] (VELOCITY_FACTORS); stations_x_m,
    stations_c_kg_per_m2: hull cross-flow strips, each 1/2 rho C_Dc 2 R(x) dx (kg/m^2), force
    -c |v_c| v_c with v_c the cross-flow velocity at x; fins: lifting surfaces.
    """

    M_A_frd: np.ndarray
    terms: tuple[tuple[int, int, int, float], ...]
    stations_x_m: tuple[float, ...]
    stations_c_kg_per_m2: tuple[float, ...]
    fins: tuple[FinParams, ...]

    def __post_init__(self) -> None:
        M = np.asarray(self.M_A_frd, dtype=float)
        if M.shape != (6, 6) or not np.all(np.isfinite(M)):
            raise ValueError("ManeuveringParams.M_A_frd must be a finite (6, 6) matrix")
        for t in self.terms:
            if not (0 <= t[0] < 6 and 0 <= t[1] < 13 and 0 <= t[2] < 13 and math.isfinite(t[3])):
                raise ValueError(f"ManeuveringParams: bad damping term {t}")
        if len(self.stations_x_m) != len(self.stations_c_kg_per_m2):
            raise ValueError("ManeuveringParams: stations_x_m and stations_c_kg_per_m2 differ in length")


def _no_maneuvering(*_: object) -> tuple[float, float, float, float, float, float]:
    """Stands in for the manoeuvring wrench when there is no manoeuvring model; never called
    (the wrench loop tests ``man`` first)."""
    raise AssertionError("no manoeuvring model")


def _added_mass_coriolis(A: list[float], u: float, v: float, w: float, p: float, q: float, r: float,
                         ) -> list[float]:
    """-C_A(nu_r) nu_r of the added mass, [X..N] (Fossen 2021 ch. 6, [P; H] = M_A nu_r):
    ``-[omega x P; omega x H + v x P]``; ``A`` is M_A (6, 6) row-major."""
    # [P; H] = M_A nu, each row summed left to right from 0.0 (the C kernel's loop, bit for bit)
    P0 = 0.0 + A[0] * u + A[1] * v + A[2] * w + A[3] * p + A[4] * q + A[5] * r
    P1 = 0.0 + A[6] * u + A[7] * v + A[8] * w + A[9] * p + A[10] * q + A[11] * r
    P2 = 0.0 + A[12] * u + A[13] * v + A[14] * w + A[15] * p + A[16] * q + A[17] * r
    H0 = 0.0 + A[18] * u + A[19] * v + A[20] * w + A[21] * p + A[22] * q + A[23] * r
    H1 = 0.0 + A[24] * u + A[25] * v + A[26] * w + A[27] * p + A[28] * q + A[29] * r
    H2 = 0.0 + A[30] * u + A[31] * v + A[32] * w + A[33] * p + A[34] * q + A[35] * r
    return [-(q * P2 - r * P1), -(r * P0 - p * P2), -(p * P1 - q * P0),
            -((q * H2 - r * H1) + (v * P2 - w * P1)),
            -((r * H0 - p * H2) + (w * P0 - u * P2)),
            -((p * H1 - q * H0) + (u * P1 - v * P0))]


def _add_fin_forces(t: list[float], fins: list[tuple], u: float, v: float, w: float, p: float, q: float,
                    r: float, qpos) -> None:
    """Add every lifting surface's force and moment about o to ``t`` [X..N]: the local
    velocity v_r + omega x r_f, the incidence less the hinge angle, C_L linear to stall then
    as sin(2 alpha), C_D = C_D0 + k C_L^2, lift and drag of 1/2 rho S |v| v."""
    sqrt, atan2, sin, fabs = math.sqrt, math.atan2, math.sin, math.fabs
    for (xf, yf, zf, vert, hrs, cla, a_s, k_i, cd0, hq, hg, s2s) in fins:
        ua = u + q * zf - r * yf
        if vert:
            wn = v + r * xf - p * zf
        else:
            wn = w + p * yf - q * xf
        vv = sqrt(ua * ua + wn * wn)
        if vv == 0.0:
            continue
        alpha = atan2(wn, ua)
        if hq >= 0:
            alpha = alpha - hg * qpos[hq]
        if fabs(alpha) <= a_s:
            cl = cla * alpha
        else:
            cl = cla * a_s * sin(2.0 * alpha) / s2s
        cd = cd0 + k_i * cl * cl
        g = hrs * vv
        fxf = g * (-cd * ua + cl * wn)
        fnf = g * (-cd * wn - cl * ua)
        if vert:
            fyf, fzf = fnf, 0.0
        else:
            fyf, fzf = 0.0, fnf
        t[0] += fxf
        t[1] += fyf
        t[2] += fzf
        t[3] += yf * fzf - zf * fyf
        t[4] += zf * fxf - xf * fzf
        t[5] += xf * fyf - yf * fxf


def _maneuvering_wrench_fn(mp: ManeuveringParams):
    """The reference (Python) manoeuvring wrench: ``f(u, v, w, p, q, r, qpos) -> (X..N)``.

    Plain floats, operation for operation the C kernel's ``man_wrench`` (bit-identical)."""
    A = [float(x) for x in np.asarray(mp.M_A_frd, dtype=float).ravel()]
    terms = [(int(c), int(i), int(j), float(k)) for c, i, j, k in mp.terms]
    stations = list(zip((float(x) for x in mp.stations_x_m), (float(c) for c in mp.stations_c_kg_per_m2), strict=False))
    fins = [(f.x_m, f.y_m, f.z_m, bool(f.vertical), f.half_rho_S_kg_per_m, f.lift_slope_per_rad,
             f.stall_rad, f.induced_drag_factor, f.drag_coefficient, int(f.hinge_qpos_adr),
             f.hinge_gain, math.sin(2.0 * f.stall_rad)) for f in mp.fins]
    sqrt, fabs = math.sqrt, math.fabs
    coriolis, add_fins = _added_mass_coriolis, _add_fin_forces

    def wrench(u: float, v: float, w: float, p: float, q: float, r: float, qpos) -> tuple:
        # (a) added-mass Coriolis-centripetal: -[w x P; w x H + v x P], [P; H] = M_A nu
        t = coriolis(A, u, v, w, p, q, r)
        # (b) damping and lift derivatives
        V = (1.0, u, v, w, p, q, r, fabs(u), fabs(v), fabs(w), fabs(p), fabs(q), fabs(r))
        for c, i, j, k in terms:
            t[c] += k * V[i] * V[j]
        # (c) hull cross-flow drag, strip by strip: v_c = (v + r x, w - q x)
        for x, cc in stations:
            cy = v + r * x
            cz = w - q * x
            vc = sqrt(cy * cy + cz * cz)
            fy = -cc * vc * cy
            fz = -cc * vc * cz
            t[1] += fy
            t[2] += fz
            t[4] += -x * fz
            t[5] += x * fy
        # (d) lifting surfaces: local velocity v_r + omega x r_f, incidence minus fin angle
        add_fins(t, fins, u, v, w, p, q, r, qpos)
        return t[0], t[1], t[2], t[3], t[4], t[5]

    return wrench


def maneuvering_wrench(mp: ManeuveringParams, nu_frd: np.ndarray, qpos: np.ndarray) -> np.ndarray:
    """The manoeuvring wrench (6,) [X, Y, Z, K, M, N] (N, N m; FRD at o) for the relative
    twist ``nu_frd`` (6,) = [u, v, w, p, q, r] (m/s, rad/s) and MuJoCo ``qpos`` (fin hinges);
    fully submerged, without buoyancy, propulsion or water-inertia hooks."""
    nu = [float(x) for x in np.asarray(nu_frd, dtype=float)]
    return np.array(_maneuvering_wrench_fn(mp)(*nu, np.asarray(qpos, dtype=float)))


@dataclass(frozen=True)
class HydroParams:
    """Constants of the project-supplied hydrodynamic terms (MuJoCo B axes, about o).

    M_A: (6, 6) added-mass matrix (kg, kg m, kg m^2); volume_m3: displaced volume;
    hull_radius_m: radius used for the surface-crossing reduction; body_id: vehicle body;
    added_mass_on / buoyancy_on: diagnostic switches (the Vehicle always enables both).
    """

    M_A: np.ndarray
    volume_m3: float
    hull_radius_m: float
    body_id: int
    added_mass_on: bool = True
    buoyancy_on: bool = True
    maneuvering: ManeuveringParams | None = None
    #: water density (kg/m^3) for buoyancy; None: ``m.opt.density`` (the ellipsoid model's
    #: medium).  A manoeuvring vehicle runs with ``m.opt.density = 0`` (MuJoCo would otherwise
    #: add its inertia-box fluid drag to every body) and passes the scene's density here.
    density_kg_m3: float | None = None
    #: hull sections for the free surface (auvsim.plant.hydrostatics): buoyancy and its centre
    #: from the submerged part of the hull, and the submerged fraction that scales the
    #: manoeuvring model's forces.  None: the old level-circle approximation of radius
    #: ``hull_radius_m`` at o (kept for HydroTerms used without a hull).
    sections: HullSections | None = None

    def __post_init__(self) -> None:
        M = np.asarray(self.M_A, dtype=float)
        if M.shape != (6, 6) or not np.all(np.isfinite(M)):
            raise ValueError(f"HydroParams.M_A must be a finite (6, 6) matrix, got {M.shape}")
        if not np.allclose(M, M.T, atol=1e-12 * max(1.0, float(np.abs(M).max()))):
            raise ValueError("HydroParams.M_A must be symmetric")
        scale = max(1e-12, float(np.abs(M).max()))
        for i in range(6):
            for j in range(i, 6):
                if (i, j) not in SYMMETRIC_PATTERN and abs(M[i, j]) > 1e-9 * scale:
                    raise ValueError(
                        f"HydroParams.M_A[{i},{j}] = {M[i, j]:.3g}: the vehicle must be symmetric "
                        "about its x-z plane (port/starboard) for the fast added-mass path")
        if not (self.volume_m3 >= 0.0 and math.isfinite(self.volume_m3)):
            raise ValueError(f"HydroParams.volume_m3 must be >= 0, got {self.volume_m3}")
        if not (self.hull_radius_m > 0.0):
            raise ValueError(f"HydroParams.hull_radius_m must be > 0, got {self.hull_radius_m}")


class HydroTerms:
    """Adds the added-mass acceleration term and buoyancy to one MuJoCo model.

    ``kernel(d)`` returns the per-step function for one MjData.  ``Vehicle.step`` calls it
    between ``mj_step1`` and ``mj_step2``; inside ``with active():`` MuJoCo calls it as the
    passive callback (``mujoco.set_mjcb_passive`` is process-global, so a module-level
    dispatcher routes each call to the kernel registered for that model and MjData; other
    models are left untouched).  Either way it runs after the mass matrix is built and the
    passive forces are computed and before the accelerations are solved, so qacc, the
    integrator and finite-difference linearisations all see the complete hydrodynamics.

    Per call the kernel (1) adds ``G M_A G^T`` to the free joint's 6x6 block of ``d.M`` and
    refactors with ``mj_factorM``, (2) adds ``G M_A [omega x v_r; 0]`` and buoyancy to
    ``d.qfrc_passive``.  Written in plain Python floats over cached memoryviews: small-numpy
    overhead would dominate the step cost.
    """

    def __init__(self, m: mujoco.MjModel, params: HydroParams) -> None:
        self.m = m
        self.p = params
        b = params.body_id
        jnt = int(m.body_jntadr[b])
        if jnt < 0 or int(m.jnt_type[jnt]) != int(mujoco.mjtJoint.mjJNT_FREE):
            raise ValueError("HydroParams.body_id must be a body with a free joint")
        self.dof = int(m.jnt_dofadr[jnt])
        self.qadr = int(m.jnt_qposadr[jnt])
        if self.dof != 0:
            raise ValueError("the vehicle's free joint must own dofs 0..5 (first in the tree)")
        # d.M rows 0..5 must be dense lower-triangular (cols 0..i): offsets of (i, j).
        adr = []
        for i in range(6):
            start, nnz = int(m.M_rowadr[i]), int(m.M_rownnz[i])
            cols = list(m.M_colind[start:start + nnz])
            if cols[: i + 1] != list(range(i + 1)):
                raise ValueError(f"unexpected sparsity of d.M row {i}: {cols}")
            adr.append([start + j for j in range(i + 1)])
        self._Madr = adr
        self._block_contiguous = all(adr[i][0] == adr[0][0] + i * (i + 1) // 2 for i in range(6))
        M = np.asarray(params.M_A, dtype=float)
        # Entries of the x-z symmetric pattern (B axes [x, y, z, wx, wy, wz]).
        self.a00, self.a02, self.a22 = float(M[0, 0]), float(M[0, 2]), float(M[2, 2])
        self.a11 = float(M[1, 1])
        self.a04, self.a24 = float(M[0, 4]), float(M[2, 4])
        self.a13, self.a15 = float(M[1, 3]), float(M[1, 5])
        self.a33, self.a35, self.a55 = float(M[3, 3]), float(M[3, 5]), float(M[5, 5])
        self.a44 = float(M[4, 4])
        w = m.opt.wind
        self._wind: list[tuple[float, float, float]] = [(float(w[0]), float(w[1]), float(w[2]))]
        gmag = math.sqrt(sum(float(x) ** 2 for x in m.opt.gravity))
        self._rho = float(m.opt.density) if params.density_kg_m3 is None else float(params.density_kg_m3)
        self._buoy = [self._rho * gmag * params.volume_m3]
        self._kernels: dict[int, tuple[weakref.ref, Callable[[mujoco.MjModel, mujoco.MjData], None]]] = {}
        #: Hook inputs read by every kernel call (Python and native): [thrust (N, body x),
        #: shaft torque (N m, about body x), water-inertia wrench (6,) FRD at o (N, N m)].
        self.ext = np.zeros(8)

    # -- hook inputs (read by every kernel call, Python and native, without a rebuild) --------
    def set_propulsion(self, thrust_N: float, torque_Nm: float = 0.0) -> None:
        """HOOK propulsion: propeller thrust along body x (N) and shaft torque about body x
        (N m, FRD: + rolls starboard down), applied at o (the propeller is on the hull axis).
        Added to whatever the MJCF's thruster actuator applies."""
        self.ext[0] = float(thrust_N)
        self.ext[1] = float(torque_Nm)

    def set_water_inertia_wrench(self, wrench_frd: np.ndarray) -> None:
        """HOOK water inertia: the Froude-Krylov + added-mass wrench (6,) of the water's
        acceleration, [X, Y, Z, K, M, N] FRD at o (N, N m), held until the next call."""
        w = np.asarray(wrench_frd, dtype=float)
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise ValueError(f"wrench_frd must be a finite (6,) array, got {wrench_frd!r}")
        self.ext[2:8] = w

    def refresh(self) -> None:
        """Re-read ``m.opt.wind``, ``m.opt.gravity`` and the density (cached for speed);
        call after editing them.  ``Vehicle.set_current`` does."""
        m = self.m
        w = m.opt.wind
        self._wind[0] = (float(w[0]), float(w[1]), float(w[2]))
        gmag = math.sqrt(sum(float(x) ** 2 for x in m.opt.gravity))
        if self.p.density_kg_m3 is None:
            self._rho = float(m.opt.density)
        self._buoy[0] = self._rho * gmag * self.p.volume_m3

    # -- the callback ----------------------------------------------------------------------
    def kernel(self, d: mujoco.MjData) -> Callable[[mujoco.MjModel, mujoco.MjData], None]:
        """The per-step function for data ``d`` (built once per MjData, cached)."""
        entry = self._kernels.get(id(d))
        if entry is not None and entry[0]() is d:
            return entry[1]
        k = self._make_kernel(d)
        if len(self._kernels) >= 8:  # bounded: kernels keep their MjData's buffers alive
            self._kernels.pop(next(iter(self._kernels)))
        self._kernels[id(d)] = (weakref.ref(d), k)
        return k

    def __call__(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        self.kernel(d)(m, d)

    def _mass_block(self, d: mujoco.MjData) -> memoryview:
        """The free joint's 6 x 6 lower triangle of ``d.M``: a (21,) view, row by row."""
        if not self._block_contiguous:  # pragma: no cover - layout guard
            raise ValueError("d.M rows 0..5 are not contiguous")
        s0 = self._Madr[0][0]
        return memoryview(d.M[s0:s0 + 21])

    def _make_kernel(self, d: mujoco.MjData) -> Callable[[mujoco.MjModel, mujoco.MjData], None]:
        p = self.p
        b = p.body_id
        xmat = memoryview(d.xmat[b])
        qvel6 = memoryview(d.qvel[0:6])
        qpos = memoryview(d.qpos)
        iz = self.qadr + 2
        blk = self._mass_block(d)
        qf: memoryview[float] = memoryview(d.qfrc_passive[0:6])
        last: list = [None]
        wind, buoy = self._wind, self._buoy
        ext: memoryview[float] = memoryview(self.ext.data)  # .data: numpy types ndarray as a Buffer on 3.12+ only
        AM = (self.a00, self.a02, self.a22, self.a11, self.a04, self.a24,
              self.a13, self.a15, self.a33, self.a35, self.a55, self.a44)
        am_on, b_on = p.added_mass_on, p.buoyancy_on
        mp = p.maneuvering
        man = mp is not None
        wrench = _maneuvering_wrench_fn(mp) if mp is not None else _no_maneuvering
        factorM = mujoco.mj_factorM
        surf = surface_kernel(p.sections) if p.sections is not None else _level_circle(p.hull_radius_m)

        def kernel(m: mujoco.MjModel, d: mujoco.MjData) -> None:
            fx = fy = fz = tx = ty = tz = 0.0
            # -- HOOK submerged fraction: s scales every hydrodynamic term of the manoeuvring
            # model (added mass, damping, lift); 1 when fully submerged.  The ellipsoid model
            # keeps MuJoCo's fluid forces on at any depth (documented artefact), s = 1.
            # With hull sections (auvsim.plant.hydrostatics) frac is the submerged volume fraction
            # and the buoyancy (fzb, tbx..tbz) acts at the centre of the submerged volume.
            # Without sections, the level circle of radius hull_radius_m at o (_level_circle).
            frac, fzb, tbx, tby, tbz = surf(xmat.tolist(), qpos[iz], buoy[0])
            s = frac if man else 1.0
            if am_on or man:
                R00, R01, R02, R10, R11, R12, R20, R21, R22 = xmat.tolist()
                vx, vy, vz, wx, wy, wz = qvel6.tolist()
                cx, cy, cz = wind[0]
                # relative velocity of o in body axes: v_r = R^T (V_o - V_c)
                ux = vx - cx
                uy = vy - cy
                uz = vz - cz
                bx = R00 * ux + R10 * uy + R20 * uz
                by = R01 * ux + R11 * uy + R21 * uz
                bz = R02 * ux + R12 * uy + R22 * uz
            if am_on:
                # the submerged fraction scales M_A (same products as the C kernel's)
                a00, a02, a22, a11, a04, a24, a13, a15, a33, a35, a55, a44 = (
                    AM if s == 1.0 else [x * s for x in AM])
                # k = omega x v_r ; f_B = M11 k ; tau = M21 k
                kx = wy * bz - wz * by
                ky = wz * bx - wx * bz
                kz = wx * by - wy * bx
                gx = a00 * kx + a02 * kz
                gy = a11 * ky
                gz = a02 * kx + a22 * kz
                tx = a13 * ky
                ty = a04 * kx + a24 * kz
                tz = a15 * ky
                fx = R00 * gx + R01 * gy + R02 * gz
                fy = R10 * gx + R11 * gy + R12 * gz
                fz = R20 * gx + R21 * gy + R22 * gz
                cur = blk.tolist()
                # Idempotence: mj_forwardSkip (mjd_transitionFD, RK4 stages) may skip the
                # position stage and keep the d.M this kernel already augmented (positions
                # unchanged, so it is still right): augment and refactor only a fresh d.M.
                if cur != last[0]:
                    # P = R M11 ; K_ll = P R^T (lower triangle) ; K_la = R M12
                    P00 = R00 * a00 + R02 * a02
                    P02 = R00 * a02 + R02 * a22
                    P10 = R10 * a00 + R12 * a02
                    P12 = R10 * a02 + R12 * a22
                    P20 = R20 * a00 + R22 * a02
                    P22 = R20 * a02 + R22 * a22
                    P01 = R01 * a11
                    P11 = R11 * a11
                    P21 = R21 * a11
                    new = [
                        cur[0] + P00 * R00 + P01 * R01 + P02 * R02,
                        cur[1] + P10 * R00 + P11 * R01 + P12 * R02,
                        cur[2] + P10 * R10 + P11 * R11 + P12 * R12,
                        cur[3] + P20 * R00 + P21 * R01 + P22 * R02,
                        cur[4] + P20 * R10 + P21 * R11 + P22 * R12,
                        cur[5] + P20 * R20 + P21 * R21 + P22 * R22,
                        cur[6] + R01 * a13,
                        cur[7] + R11 * a13,
                        cur[8] + R21 * a13,
                        cur[9] + a33,
                        cur[10] + R00 * a04 + R02 * a24,
                        cur[11] + R10 * a04 + R12 * a24,
                        cur[12] + R20 * a04 + R22 * a24,
                        cur[13],
                        cur[14] + a44,
                        cur[15] + R01 * a15,
                        cur[16] + R11 * a15,
                        cur[17] + R21 * a15,
                        cur[18] + a35,
                        cur[19],
                        cur[20] + a55,
                    ]
                    blk[:] = array("d", new)
                    last[0] = new  # the doubles just written, bit for bit
                    factorM(m, d)
            # -- the project's wrench, FRD at o: [X, Y, Z, K, M, N] (N, N m) ------------------
            # (1) manoeuvring model (added-mass Coriolis, damping, hull cross-flow, fins), x s
            # (2) HOOK propulsion: ext[0] thrust along body x (N), ext[1] shaft torque about x
            # (3) HOOK water inertia: ext[2:8] Froude-Krylov + added-mass wrench of the water's
            #     acceleration, FRD at o, supplied per control step by its owner
            if man:
                # FRD relative twist: S = diag(1, -1, -1) on both halves (auvsim.plant.frames)
                X, Y, Z, K, M, N = wrench(bx, -by, -bz, wx, -wy, -wz, qpos)
                X = X * s
                Y = Y * s
                Z = Z * s
                K = K * s
                M = M * s
                N = N * s
            else:
                X = Y = Z = K = M = N = 0.0
            e0, e1, e2, e3, e4, e5, e6, e7 = ext.tolist()
            X = X + e0 + e2
            Y = Y + e3
            Z = Z + e4
            K = K + e1 + e5
            M = M + e6
            N = N + e7
            if man or X != 0.0 or Y != 0.0 or Z != 0.0 or K != 0.0 or M != 0.0 or N != 0.0:
                if not (am_on or man):
                    R00, R01, R02, R10, R11, R12, R20, R21, R22 = xmat.tolist()
                # FRD -> B: F_B = (X, -Y, -Z), T_B = (K, -M, -N); force to world: R F_B
                fx = fx + (R00 * X - R01 * Y - R02 * Z)
                fy = fy + (R10 * X - R11 * Y - R12 * Z)
                fz = fz + (R20 * X - R21 * Y - R22 * Z)
                tx = tx + K
                ty = ty - M
                tz = tz - N
            # -- HOOK restoring: buoyancy rho g V frac at o, world +z (gravity is MuJoCo's) ----
            if b_on:
                fz += fzb
                tx += tbx
                ty += tby
                tz += tbz
            qf[0] += fx
            qf[1] += fy
            qf[2] += fz
            qf[3] += tx
            qf[4] += ty
            qf[5] += tz

        return kernel


# ---------------------------------------------------------------------------------------
# Process-global passive-callback dispatch (MuJoCo allows one passive callback).
# The registry holds weak references: a Vehicle (which owns its HydroTerms) can be dropped.
#
# The callback is installed only inside ``active()``: while a Python passive callback is
# installed, compiling ANY model in the process fails ("engine error: Python exception
# raised", the bindings cannot wrap the model under construction), so it must never stay
# installed between calls.
_REGISTRY: dict[int, weakref.ref] = {}
_DEPTH = 0


# id(d) -> weak refs to (d, m, kernel): the kernels are owned by their HydroTerms.
_FAST: dict[int, tuple[weakref.ref, weakref.ref, weakref.ref]] = {}


def _dispatch(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    fast = _FAST.get(id(d))
    if fast is not None and fast[0]() is d and fast[1]() is m:
        k = fast[2]()
        if k is not None:
            k(m, d)
            return
    ref = _REGISTRY.get(id(m))
    if ref is not None:
        h = ref()
        if h is not None and h.m is m:
            k = h.kernel(d)
            if len(_FAST) > 64:  # forget stale entries
                for key in [key for key, e in _FAST.items() if e[0]() is None or e[2]() is None]:
                    del _FAST[key]
            _FAST[id(d)] = (weakref.ref(d), weakref.ref(m), weakref.ref(k))
            k(m, d)


def _drop(key: int, ref: weakref.ref) -> None:
    if _REGISTRY.get(key) is ref:
        del _REGISTRY[key]


def register(terms: HydroTerms) -> None:
    """Apply ``terms`` to ``terms.m`` inside ``active()`` while ``terms`` lives."""
    key = id(terms.m)
    ref = weakref.ref(terms)
    _REGISTRY[key] = ref
    weakref.finalize(terms, _drop, key, ref)


def unregister(m: mujoco.MjModel) -> None:
    """Stop applying project hydrodynamics to model ``m``."""
    _REGISTRY.pop(id(m), None)


def is_active() -> bool:
    """True inside ``active()`` (the passive callback is installed)."""
    return _DEPTH > 0


class active:
    """Context manager: MuJoCo calls made inside it (``mj_step``, ``mj_forward``,
    ``mjd_transitionFD``...) on a registered model include the project hydrodynamics.

    Re-entrant.  Raises ``RuntimeError`` if a foreign passive callback is installed.
    Do not compile models inside it.
    """

    __slots__ = ()

    def __enter__(self) -> "active":
        global _DEPTH
        if _DEPTH == 0:
            current = mujoco.get_mjcb_passive()
            if current is not None and current is not _dispatch:
                raise RuntimeError("another MuJoCo passive callback is installed; "
                                   "auvsim.plant.hydrodynamics needs the passive callback")
            mujoco.set_mjcb_passive(_dispatch)
        _DEPTH += 1
        return self

    def __exit__(self, *exc: object) -> None:
        global _DEPTH
        _DEPTH -= 1
        if _DEPTH == 0:
            mujoco.set_mjcb_passive(None)


# ---------------------------------------------------------------------------------------
# Optional native batch stepper.
#
# The same kernel in C, plus the servo rate limiter and the mj_step1/mj_step2 calls, so that a
# batch of n physics steps is one call from Python.  Compiled on first use with the system C
# compiler (``cc``) into a cache folder and loaded with ctypes; it calls MuJoCo through the
# C API of the very libmujoco the Python bindings loaded, and touches MjData only through
# array pointers taken from the bindings (no struct layouts).  The arithmetic is the Python
# kernel's, operation for operation, compiled without FMA contraction, so both paths give
# bit-identical trajectories (tests/test_physics_vehicle.py).  Without a compiler, or with
# AUVSIM_NATIVE=0, the Python path is used.  MuJoCo warnings (bad qacc ...) behave as on the
# Python path; a *fatal* MuJoCo error inside the native loop (the bindings turn those into
# C++ exceptions) cannot unwind through ctypes and would abort the process.  mj_step raises
# none for this contact-free model short of memory exhaustion.

_C_SOURCE = r"""
#include <math.h>
#include <string.h>
typedef void (*mjfn)(const void*, void*);
typedef struct {
  const void* m; void* d; mjfn step1; mjfn step2; mjfn factorM;
  const double* xmat; const double* qvel; const double* qpos_z; double* Mblk; double* qfrc;
  double* ctrl_servo; const double* act_servo; const double* wind;
  double a[12];   /* a00 a02 a22 a11 a04 a24 a13 a15 a33 a35 a55 a44 */
  double buoy; double r_hull; double band;
  double last[21]; int has_last; int am_on; int b_on;
  /* manoeuvring model (man = 0: ellipsoid model, none of these is read) */
  int man; int nterm; int nst; int nfin;
  const double* qpos; const double* ext;
  const double* mA;      /* 36, FRD, row major */
  const int* tint;       /* nterm x 3: component, factor i, factor j */
  const double* tcoef;   /* nterm */
  const double* st;      /* nst x 2: x, c */
  const double* fin;     /* nfin x 12, see FinParams */
  /* free surface (auvsim.plant.hydrostatics; nsec = 0: level-circle approximation) */
  int nsec; const double* sec_x; const double* sec_r; const double* sec_l;
  double sec_inv_v; double sec_rf[3]; double sec_xmax; double sec_rmax;
  /* the water velocity ramps at the water's acceleration over a batch (Vehicle.step) */
  double* wind_w; double wind_rate[3]; double wind_dt; int wind_ramp;
} auv_ctx;
/*@SURFACE@*/

static void man_wrench(const auv_ctx* c, double u, double v, double w, double p, double q,
                       double r, double* t) {
  double nu[6] = {u, v, w, p, q, r};
  double PH[6];
  for (int i = 0; i < 6; ++i) {
    double acc = 0.0;
    for (int j = 0; j < 6; ++j) acc += c->mA[i * 6 + j] * nu[j];
    PH[i] = acc;
  }
  double P0 = PH[0], P1 = PH[1], P2 = PH[2], H0 = PH[3], H1 = PH[4], H2 = PH[5];
  t[0] = -(q * P2 - r * P1); t[1] = -(r * P0 - p * P2); t[2] = -(p * P1 - q * P0);
  t[3] = -((q * H2 - r * H1) + (v * P2 - w * P1));
  t[4] = -((r * H0 - p * H2) + (w * P0 - u * P2));
  t[5] = -((p * H1 - q * H0) + (u * P1 - v * P0));
  double V[13] = {1.0, u, v, w, p, q, r, fabs(u), fabs(v), fabs(w), fabs(p), fabs(q), fabs(r)};
  for (int k = 0; k < c->nterm; ++k) {
    const int* ti = c->tint + 3 * k;
    t[ti[0]] += c->tcoef[k] * V[ti[1]] * V[ti[2]];
  }
  for (int k = 0; k < c->nst; ++k) {
    double x = c->st[2 * k], cc = c->st[2 * k + 1];
    double cy = v + r * x;
    double cz = w - q * x;
    double vc = sqrt(cy * cy + cz * cz);
    double fy = -cc * vc * cy;
    double fz = -cc * vc * cz;
    t[1] += fy; t[2] += fz; t[4] += -x * fz; t[5] += x * fy;
  }
  for (int k = 0; k < c->nfin; ++k) {
    const double* f = c->fin + 12 * k;
    double xf = f[0], yf = f[1], zf = f[2], hrs = f[4], cla = f[5], a_s = f[6];
    double k_i = f[7], cd0 = f[8], hg = f[10], s2s = f[11];
    int vert = f[3] != 0.0; int hq = (int)f[9];
    double ua = u + q * zf - r * yf;
    double wn = vert ? v + r * xf - p * zf : w + p * yf - q * xf;
    double vv = sqrt(ua * ua + wn * wn);
    if (vv == 0.0) continue;
    double alpha = atan2(wn, ua);
    if (hq >= 0) alpha = alpha - hg * c->qpos[hq];
    double cl = fabs(alpha) <= a_s ? cla * alpha : cla * a_s * sin(2.0 * alpha) / s2s;
    double cd = cd0 + k_i * cl * cl;
    double g = hrs * vv;
    double fxf = g * (-cd * ua + cl * wn);
    double fnf = g * (-cd * wn - cl * ua);
    double fyf = vert ? fnf : 0.0, fzf = vert ? 0.0 : fnf;
    t[0] += fxf; t[1] += fyf; t[2] += fzf;
    t[3] += yf * fzf - zf * fyf;
    t[4] += zf * fxf - xf * fzf;
    t[5] += xf * fyf - yf * fxf;
  }
}

static double sub_frac(double depth, double r) {
  if (depth >= r) return 1.0;
  if (depth <= -r) return 0.0;
  double s = depth / r;
  return (acos(-s) + s * sqrt(1.0 - s * s)) / M_PI;
}

static void kernel(auv_ctx* c) {
  double fx = 0.0, fy = 0.0, fz = 0.0, tx = 0.0, ty = 0.0, tz = 0.0;
  const double* R = c->xmat; const double* qv = c->qvel;
  double R00 = R[0], R01 = R[1], R02 = R[2], R10 = R[3], R11 = R[4], R12 = R[5];
  double R20 = R[6], R21 = R[7], R22 = R[8];
  double fzb = 0.0, tb[3] = {0.0, 0.0, 0.0}, frac;
  if (c->nsec > 0) {
    frac = auv_surface_fast(R, c->qpos_z[0], c->nsec, c->sec_x, c->sec_r, c->sec_l, c->sec_inv_v,
                            c->sec_rf, c->buoy, c->sec_xmax, c->sec_rmax, &fzb, tb);
  } else {
    double depth = -c->qpos_z[0];
    frac = depth >= c->r_hull ? 1.0 : sub_frac(depth, c->r_hull);
    fzb = depth >= c->r_hull ? c->buoy : c->buoy * frac;
  }
  double s = c->man ? frac : 1.0;
  double bx = 0.0, by = 0.0, bz = 0.0;
  double wx = qv[3], wy = qv[4], wz = qv[5];
  if (c->am_on || c->man) {
    double ux = qv[0] - c->wind[0], uy = qv[1] - c->wind[1], uz = qv[2] - c->wind[2];
    bx = R00 * ux + R10 * uy + R20 * uz;
    by = R01 * ux + R11 * uy + R21 * uz;
    bz = R02 * ux + R12 * uy + R22 * uz;
  }
  if (c->am_on) {
    double a00 = c->a[0], a02 = c->a[1], a22 = c->a[2], a11 = c->a[3];
    double a04 = c->a[4], a24 = c->a[5], a13 = c->a[6], a15 = c->a[7];
    double a33 = c->a[8], a35 = c->a[9], a55 = c->a[10], a44 = c->a[11];
    if (s != 1.0) {
      a00 = a00 * s; a02 = a02 * s; a22 = a22 * s; a11 = a11 * s; a04 = a04 * s; a24 = a24 * s;
      a13 = a13 * s; a15 = a15 * s; a33 = a33 * s; a35 = a35 * s; a55 = a55 * s; a44 = a44 * s;
    }
    double kx = wy * bz - wz * by, ky = wz * bx - wx * bz, kz = wx * by - wy * bx;
    double gx = a00 * kx + a02 * kz, gy = a11 * ky, gz = a02 * kx + a22 * kz;
    tx = a13 * ky; ty = a04 * kx + a24 * kz; tz = a15 * ky;
    fx = R00 * gx + R01 * gy + R02 * gz;
    fy = R10 * gx + R11 * gy + R12 * gz;
    fz = R20 * gx + R21 * gy + R22 * gz;
    double* M = c->Mblk;
    if (!c->has_last || memcmp(M, c->last, sizeof(c->last)) != 0) {
      double P00 = R00 * a00 + R02 * a02, P02 = R00 * a02 + R02 * a22;
      double P10 = R10 * a00 + R12 * a02, P12 = R10 * a02 + R12 * a22;
      double P20 = R20 * a00 + R22 * a02, P22 = R20 * a02 + R22 * a22;
      double P01 = R01 * a11, P11 = R11 * a11, P21 = R21 * a11;
      M[0] = M[0] + P00 * R00 + P01 * R01 + P02 * R02;
      M[1] = M[1] + P10 * R00 + P11 * R01 + P12 * R02;
      M[2] = M[2] + P10 * R10 + P11 * R11 + P12 * R12;
      M[3] = M[3] + P20 * R00 + P21 * R01 + P22 * R02;
      M[4] = M[4] + P20 * R10 + P21 * R11 + P22 * R12;
      M[5] = M[5] + P20 * R20 + P21 * R21 + P22 * R22;
      M[6] = M[6] + R01 * a13; M[7] = M[7] + R11 * a13; M[8] = M[8] + R21 * a13;
      M[9] = M[9] + a33;
      M[10] = M[10] + R00 * a04 + R02 * a24;
      M[11] = M[11] + R10 * a04 + R12 * a24;
      M[12] = M[12] + R20 * a04 + R22 * a24;
      M[14] = M[14] + a44;
      M[15] = M[15] + R01 * a15; M[16] = M[16] + R11 * a15; M[17] = M[17] + R21 * a15;
      M[18] = M[18] + a35;
      M[20] = M[20] + a55;
      memcpy(c->last, M, sizeof(c->last)); c->has_last = 1;
      c->factorM(c->m, c->d);
    }
  }
  double t[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  if (c->man) {
    man_wrench(c, bx, -by, -bz, wx, -wy, -wz, t);
    for (int i = 0; i < 6; ++i) t[i] = t[i] * s;
  }
  const double* e = c->ext;
  double X = t[0] + e[0] + e[2], Y = t[1] + e[3], Z = t[2] + e[4];
  double K = t[3] + e[1] + e[5], Mm = t[4] + e[6], N = t[5] + e[7];
  if (c->man || X != 0.0 || Y != 0.0 || Z != 0.0 || K != 0.0 || Mm != 0.0 || N != 0.0) {
    fx = fx + (R00 * X - R01 * Y - R02 * Z);
    fy = fy + (R10 * X - R11 * Y - R12 * Z);
    fz = fz + (R20 * X - R21 * Y - R22 * Z);
    tx = tx + K; ty = ty - Mm; tz = tz - N;
  }
  if (c->b_on) { fz += fzb; tx += tb[0]; ty += tb[1]; tz += tb[2]; }
  double* Q = c->qfrc;
  Q[0] += fx; Q[1] += fy; Q[2] += fz; Q[3] += tx; Q[4] += ty; Q[5] += tz;
}

void auv_kernel(auv_ctx* c) { kernel(c); }

void auv_steps(auv_ctx* c, int n, double cmd) {
  for (int i = 0; i < n; ++i) {
    double a = c->act_servo[0], band = c->band;
    c->ctrl_servo[0] = cmd > a + band ? a + band : (cmd < a - band ? a - band : cmd);
    c->step1(c->m, c->d);
    kernel(c);
    c->step2(c->m, c->d);
    if (c->wind_ramp) {
      double* w = c->wind_w;
      w[0] = w[0] + c->wind_rate[0] * c->wind_dt;
      w[1] = w[1] + c->wind_rate[1] * c->wind_dt;
      w[2] = w[2] + c->wind_rate[2] * c->wind_dt;
    }
  }
}
"""
# The free-surface integral is written once in C, in auvsim/plant/hydrostatics.py beside its Python twin.
_C_SOURCE = _C_SOURCE.replace("/*@SURFACE@*/", _SURFACE_C_SOURCE)



class _Ctx(ctypes.Structure):
    _fields_ = [
        ("m", ctypes.c_void_p), ("d", ctypes.c_void_p),
        ("step1", ctypes.c_void_p), ("step2", ctypes.c_void_p), ("factorM", ctypes.c_void_p),
        ("xmat", ctypes.c_void_p), ("qvel", ctypes.c_void_p), ("qpos_z", ctypes.c_void_p),
        ("Mblk", ctypes.c_void_p), ("qfrc", ctypes.c_void_p),
        ("ctrl_servo", ctypes.c_void_p), ("act_servo", ctypes.c_void_p), ("wind", ctypes.c_void_p),
        ("a", ctypes.c_double * 12),
        ("buoy", ctypes.c_double), ("r_hull", ctypes.c_double), ("band", ctypes.c_double),
        ("last", ctypes.c_double * 21), ("has_last", ctypes.c_int),
        ("am_on", ctypes.c_int), ("b_on", ctypes.c_int),
        ("man", ctypes.c_int), ("nterm", ctypes.c_int), ("nst", ctypes.c_int), ("nfin", ctypes.c_int),
        ("qpos", ctypes.c_void_p), ("ext", ctypes.c_void_p), ("mA", ctypes.c_void_p),
        ("tint", ctypes.c_void_p), ("tcoef", ctypes.c_void_p), ("st", ctypes.c_void_p),
        ("fin", ctypes.c_void_p),
        ("nsec", ctypes.c_int), ("sec_x", ctypes.c_void_p), ("sec_r", ctypes.c_void_p),
        ("sec_l", ctypes.c_void_p), ("sec_inv_v", ctypes.c_double), ("sec_rf", ctypes.c_double * 3),
        ("sec_xmax", ctypes.c_double), ("sec_rmax", ctypes.c_double),
        ("wind_w", ctypes.c_void_p), ("wind_rate", ctypes.c_double * 3), ("wind_dt", ctypes.c_double),
        ("wind_ramp", ctypes.c_int),
    ]


_NATIVE: list = []  # [lib or None] once tried


def _cache_dir() -> Path:
    env = os.environ.get("AUVSIM_CACHE_DIR")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "auvsim"


def _native_lib() -> ctypes.CDLL | None:
    """The compiled native stepper, or None (no compiler, disabled, or failed)."""
    if _NATIVE:
        return _NATIVE[0]
    lib = None
    try:
        if os.environ.get("AUVSIM_NATIVE", "1") != "0":
            lib = _build_native()
    except Exception as exc:  # any failure means: use the Python path
        warnings.warn(f"auvsim: native stepper unavailable ({exc}); using the Python kernel",
                      RuntimeWarning, stacklevel=3)
        lib = None
    _NATIVE.append(lib)
    return lib


def _build_native() -> ctypes.CDLL | None:
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        return None
    src = _C_SOURCE.encode()
    tag = hashlib.sha256(src + mujoco.__version__.encode() + platform.machine().encode()).hexdigest()[:16]
    folders = [_cache_dir(), Path(tempfile.gettempdir()) / f"auvsim-{os.getuid() if hasattr(os, 'getuid') else 0}"]
    for folder in folders:
        so = folder / f"auv_kernel_{tag}.so"
        if not so.is_file():
            try:
                folder.mkdir(parents=True, exist_ok=True)
                with tempfile.TemporaryDirectory(dir=folder) as tmp:
                    c_file = Path(tmp) / "auv_kernel.c"
                    c_file.write_bytes(src)
                    out = Path(tmp) / so.name
                    subprocess.run([cc, "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-std=c99",
                                    "-D_DEFAULT_SOURCE", "-o", str(out), str(c_file), "-lm"],
                                   check=True, capture_output=True, timeout=120)
                    os.replace(out, so)  # atomic: parallel workers may race here
            except (OSError, subprocess.SubprocessError):
                continue
        lib = ctypes.CDLL(str(so))
        lib.auv_steps.argtypes = [ctypes.POINTER(_Ctx), ctypes.c_int, ctypes.c_double]
        lib.auv_steps.restype = None
        lib.auv_kernel.argtypes = [ctypes.POINTER(_Ctx)]
        lib.auv_kernel.restype = None
        return lib
    return None


def _mujoco_c_api() -> ctypes.CDLL:
    pkg = Path(mujoco.__file__).resolve().parent
    cands = sorted(pkg.glob("libmujoco.so*")) + sorted(pkg.glob("libmujoco*.dylib"))
    if not cands:
        raise OSError("libmujoco shared library not found next to the mujoco package")
    return ctypes.CDLL(str(cands[0]))


class NativeStepper:
    """``n`` physics steps of one Vehicle in one native call (see the section comment).

    Args: terms (the model's HydroTerms), d (its MjData), servo actuator id, servo act
    address, rate-limit band (rad).  ``__call__(n, cmd)`` runs n steps with plane command
    ``cmd``.  ``refresh()`` re-reads the buoyancy constant (after HydroTerms.refresh()).
    """

    def __init__(self, lib: ctypes.CDLL, terms: HydroTerms, d: mujoco.MjData, servo: int,
                 servo_act: int, band: float) -> None:
        api = _mujoco_c_api()
        m = terms.m
        self._keep: list[np.ndarray] = []  # numpy views whose memory the context points into

        def ptr(a: np.ndarray) -> int:
            if not (a.flags.c_contiguous and a.dtype == np.float64):
                raise ValueError("native stepper needs contiguous float64 MuJoCo arrays")
            self._keep.append(a)
            return int(a.ctypes.data)

        c = _Ctx()
        c.m, c.d = int(m._address), int(d._address)
        c.step1 = ctypes.cast(api.mj_step1, ctypes.c_void_p).value
        c.step2 = ctypes.cast(api.mj_step2, ctypes.c_void_p).value
        c.factorM = ctypes.cast(api.mj_factorM, ctypes.c_void_p).value
        s0 = terms._Madr[0][0]
        c.xmat = ptr(d.xmat[terms.p.body_id])
        c.qvel = ptr(d.qvel[0:6])
        c.qpos_z = ptr(d.qpos[terms.qadr + 2:terms.qadr + 3])
        c.Mblk = ptr(d.M[s0:s0 + 21])
        c.qfrc = ptr(d.qfrc_passive[0:6])
        c.ctrl_servo = ptr(d.ctrl[servo:servo + 1])
        c.act_servo = ptr(d.act[servo_act:servo_act + 1])
        c.wind = ptr(m.opt.wind)
        c.wind_w = c.wind
        c.wind_dt = float(m.opt.timestep)
        c.wind_ramp = 0
        for i, v in enumerate((terms.a00, terms.a02, terms.a22, terms.a11, terms.a04, terms.a24,
                               terms.a13, terms.a15, terms.a33, terms.a35, terms.a55, terms.a44)):
            c.a[i] = v
        c.r_hull = terms.p.hull_radius_m
        c.band = float(band)
        c.has_last = 0
        c.am_on, c.b_on = int(terms.p.added_mass_on), int(terms.p.buoyancy_on)
        c.qpos = ptr(d.qpos)
        c.ext = ptr(terms.ext)
        mp = terms.p.maneuvering
        c.man = int(mp is not None)
        if mp is not None:
            self._mA = np.ascontiguousarray(np.asarray(mp.M_A_frd, dtype=float).ravel())
            self._tint = np.ascontiguousarray(np.array([t[:3] for t in mp.terms] or [(0, 0, 0)],
                                                       dtype=np.int32).ravel())
            self._tcoef = np.ascontiguousarray(np.array([t[3] for t in mp.terms] or [0.0], dtype=float))
            self._st = np.ascontiguousarray(np.array(list(zip(mp.stations_x_m, mp.stations_c_kg_per_m2, strict=False))
                                                     or [(0.0, 0.0)], dtype=float).ravel())
            self._fin = np.ascontiguousarray(np.array(
                [[f.x_m, f.y_m, f.z_m, 1.0 if f.vertical else 0.0, f.half_rho_S_kg_per_m,
                  f.lift_slope_per_rad, f.stall_rad, f.induced_drag_factor, f.drag_coefficient,
                  float(f.hinge_qpos_adr), f.hinge_gain, math.sin(2.0 * f.stall_rad)] for f in mp.fins]
                or [[0.0] * 12], dtype=float).ravel())
            c.nterm, c.nst, c.nfin = len(mp.terms), len(mp.stations_x_m), len(mp.fins)
            c.mA = ptr(self._mA)
            c.tint = int(self._tint.ctypes.data)
            self._keep.append(self._tint)
            c.tcoef = ptr(self._tcoef)
            c.st = ptr(self._st)
            c.fin = ptr(self._fin)
        sec = terms.p.sections
        c.nsec = 0
        if sec is not None:
            self._sec = sec.as_arrays()
            c.sec_x, c.sec_r, c.sec_l = (ptr(a) for a in self._sec)
            c.sec_inv_v = 1.0 / sec.volume_m3
            for i, v in enumerate((sec.centroid_x_m, 0.0, 0.0)):
                c.sec_rf[i] = v
            c.sec_xmax, c.sec_rmax = sec.x_absmax_m, sec.r_max_m
            c.nsec = sec.n
        self._terms, self._ctx, self._lib, self._api = terms, c, lib, api
        self._m, self._d = m, d
        self.refresh()
        self._ref = ctypes.byref(c)

    def refresh(self) -> None:
        self._ctx.buoy = self._terms._buoy[0]

    def set_wind_ramp(self, rate_W: tuple[float, float, float] | None) -> None:
        """Ramp ``m.opt.wind`` by ``rate_W`` (3,) m/s^2 (MuJoCo world) x dt after every step
        of a batch (the water's acceleration); None stops it."""
        c = self._ctx
        if rate_W is None:
            c.wind_ramp = 0
            return
        for i in range(3):
            c.wind_rate[i] = float(rate_W[i])
        c.wind_ramp = 1

    def __call__(self, n: int, cmd: float) -> None:
        self._lib.auv_steps(self._ref, int(n), float(cmd))


def native_stepper(terms: HydroTerms, d: mujoco.MjData, servo: int, servo_act: int,
                   band: float) -> NativeStepper | None:
    """A NativeStepper for (terms, d), or None when the native path is unavailable."""
    lib = _native_lib()
    if lib is None:
        return None
    try:
        return NativeStepper(lib, terms, d, servo, servo_act, band)
    except (AttributeError, OSError, ValueError) as exc:  # e.g. bindings without _address
        warnings.warn(f"auvsim: native stepper unavailable ({exc}); using the Python kernel",
                      RuntimeWarning, stacklevel=2)
        return None
