"""The default vehicle's design: manoeuvring coefficients whose linearisation is eq. 13.

Eq. 4 in the project's frames (FRD at the CB, level neutral flight at U) reads

    M2 [w'; q'] = F [theta; w; q] + G delta,   M2 = [[m - Z_wdot, -Z_qdot], [-M_wdot, I_y - M_qdot]]

with the surge coupling of a CG below the CB (M_RB[u, q] = m z_G) folded in as the Schur
complement ``M2[q, q] -= (m z_G)^2 / (m - X_udot)``.  Eq. 13 fixes ``F = M2 A`` and ``G = M2 B``
for any M2.  With the rigid body, X_udot, Z_wdot and M_qdot taken as physical (Lamb's
spheroid), the model's terms then follow one by one (:func:`design_for_eq13`):

* ``F[w, theta] = Z_theta = 0`` (neutral, level): ``-Z_qdot = -M2[w, w] A[w, theta] / A[q, theta]``
  (an added-mass coupling; a symmetric hull has none);
* ``F[q, theta] = M_theta = -z_G W``: the CG height;
* ``G = [Z_delta, M_delta]``: the stern plane's lift gain ``K = Z_delta / U^2`` and its lever
  ``x_p = -M_delta / Z_delta``;
* the rest of F: residual derivatives ``Z_uw, Z_uq, M_uw, M_uq`` (kg/m, kg/rad, kg, kg m/rad)
  after the rigid-body ``m U``, the added-mass Coriolis terms (``-X_udot U`` in Z_q, the Munk
  moment ``(X_udot - Z_wdot) U`` in M_w, ``-Z_qdot U`` in M_q) and the plane's own damping
  (its incidence includes ``-q x_p / U``) are taken out.

:func:`derive_default_vehicle` runs it on the compiled default vehicle, iterating the plane
position and CG height (which change the rigid-body mass matrix) until they settle;
``experiments/derive_default_vehicle.py`` prints the numbers that models/auv/ holds
(:func:`derivation_report`); tests/test_maneuvering.py checks the result against eq. 13
entry by entry through MuJoCo's linearisation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from auvsim.plant import frames
from mpc.schema import INTERNAL, rule
from auvsim.plant.calibration.derivatives import required_force_matrices
from auvsim.plant.vehicles import load_hydro_model, vehicle_dir
from mpc.model import PAPER_A, PAPER_B

__all__ = ["DefaultVehicleDerivation", "DerivationConfig", "Eq13Design", "derivation_report", "derive_default_vehicle",
           "design_for_eq13", "lamb_spheroid_added_mass", "rigid_mass_uwq"]


@dataclass(frozen=True)
class Eq13Design:
    """Physical quantities implied by eq. 13 (FRD at the CB, SI; see module docstring).

    Zqdot_kg_m (= Mwdot); z_G_m (CG below the CB, +down); plane_lift_gain_kg_per_m
    (1/2 rho S C_L_alpha); plane_x_m (plane centre of pressure, body x); Zuw, Zuq, Muw, Muq:
    residual derivatives; F (2, 3), G (2,): the force derivatives of eq. 4.
    """

    Zqdot_kg_m: float
    z_G_m: float
    plane_lift_gain_kg_per_m: float
    plane_x_m: float
    Zuw: float
    Zuq: float
    Muw: float
    Muq: float
    F: np.ndarray
    G: np.ndarray


def lamb_spheroid_added_mass(a_m: float, b_m: float, rho: float) -> tuple[float, float, float]:
    """Lamb's added mass of a prolate spheroid (semi-axes a > b): (X_udot, Z_wdot, M_qdot)
    in kg, kg, kg m^2 (negative, Fossen's sign), about its centre (Lamb 1932, Art. 373)."""
    if not a_m > b_m > 0.0:
        raise ValueError(f"need a > b > 0, got a = {a_m}, b = {b_m}")
    m = rho * 4.0 / 3.0 * math.pi * a_m * b_m * b_m
    e = math.sqrt(1.0 - (b_m / a_m) ** 2)
    L = math.log((1.0 + e) / (1.0 - e))
    a0 = 2.0 * (1.0 - e * e) / e ** 3 * (0.5 * L - e)
    b0 = 1.0 / e ** 2 - (1.0 - e * e) / (2.0 * e ** 3) * L
    k1 = a0 / (2.0 - a0)
    k2 = b0 / (2.0 - b0)
    kp = e ** 4 * (b0 - a0) / ((2.0 - e * e) * (2.0 * e * e - (2.0 - e * e) * (b0 - a0)))
    return -k1 * m, -k2 * m, -kp * m * (a_m * a_m + b_m * b_m) / 5.0


def design_for_eq13(M_rb_uwq: np.ndarray, weight_N: float, Xudot: float, Zwdot: float,
                    Mqdot: float, speed_mps: float, A: np.ndarray, B: np.ndarray,
                    plane_drag_gain_kg_per_m: float = 0.0) -> Eq13Design:
    """Coefficients that make eq. 4 equal (A, B) at ``speed_mps``.

    Args:
        M_rb_uwq: (3, 3) rigid-body mass of (u, w, q), FRD at the CB (kg, kg m, kg m^2).
        weight_N: W (N); the vehicle is neutral (B = W).
        Xudot, Zwdot, Mqdot: added-mass derivatives (kg, kg, kg m^2, negative).
        speed_mps: U (m/s).
        A: (4, 4) eq. 13 state matrix [theta, w, q, z]; B: (4,) or (4, 1).
        plane_drag_gain_kg_per_m: 1/2 rho S C_D0 of the plane (adds to its normal-force slope
            in w and q, not in delta).
    """
    M = np.asarray(M_rb_uwq, dtype=float)
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).ravel()
    U = float(speed_mps)
    m = float(M[1, 1])
    m11 = float(M[0, 0]) - Xudot
    m33 = m - Zwdot
    m55 = float(M[2, 2]) - Mqdot
    Aw, Aq = A[1, :3], A[2, :3]
    if Aq[0] == 0.0:
        raise ValueError("A[q, theta] must be non-zero")
    m35 = -m33 * Aw[0] / Aq[0]   # = -Z_qdot (added) - m x_G (rigid, 0 here)
    m35_added = m35 - float(M[1, 2])
    mzg = float(M[0, 2])
    M2 = np.array([[m33, m35], [m35, m55 - mzg * mzg / m11]])
    F, G = required_force_matrices(A, B, M2)
    z_G = -F[1, 0] / weight_N
    K = G[0] / (U * U)
    x_p = -G[1] / G[0]
    Kw = K + plane_drag_gain_kg_per_m
    Zuw = (F[0, 1] + Kw * U) / U
    Zuq = (F[0, 2] - (m - Xudot) * U - Kw * x_p * U) / U
    Muw = (F[1, 1] - (Xudot - Zwdot) * U - Kw * x_p * U) / U
    Muq = (F[1, 2] - m35_added * U + Kw * x_p * x_p * U) / U
    return Eq13Design(Zqdot_kg_m=-m35_added, z_G_m=z_G, plane_lift_gain_kg_per_m=K, plane_x_m=x_p,
                      Zuw=Zuw, Zuq=Zuq, Muw=Muw, Muq=Muq, F=F, G=G)


@dataclass(frozen=True)
class DerivationConfig:
    """Settings of experiments/derive_default_vehicle.py (its TOML keys).

    Attributes:
        speed_mps: U, m/s. vehicle: the folder of models/ derived.
    """

    speed_mps: float = field(metadata=rule(0.0, lo_open=True))
    vehicle: str
    source: str = field(default="", metadata=INTERNAL)


def rigid_mass_uwq(spec: mujoco.MjSpec) -> tuple[np.ndarray, float, float]:
    """Compile ``spec`` and return its rigid-body mass matrix of (u, w, q) in FRD at the free
    joint's origin (3, 3; kg, kg m, kg m^2), the total mass (kg) and the weight (N)."""
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    mujoco.mj_crb(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    Mf = frames.mat6_mj_to_frd(M[:6, :6])
    idx = [0, 2, 4]
    mass = float(Mf[0, 0])
    return Mf[np.ix_(idx, idx)], mass, mass * float(np.linalg.norm(m.opt.gravity))


@dataclass(frozen=True)
class DefaultVehicleDerivation:
    """What :func:`derive_default_vehicle` found (FRD at the CB, SI).

    Attributes:
        added_mass: Lamb's (X_udot, Z_wdot, M_qdot) of the hull spheroid, kg, kg, kg m^2.
        rigid_mass_uwq: (3, 3) rigid-body mass of (u, w, q) with the settled plane and CG.
        hull_mass_kg, plane_mass_kg: the hull body's and the stern plane's masses, kg.
        design: the eq. 13 design at the settled point.
    """

    added_mass: tuple[float, float, float]
    rigid_mass_uwq: np.ndarray
    hull_mass_kg: float
    plane_mass_kg: float
    design: Eq13Design

    @property
    def hull_inertial_pos_m(self) -> tuple[float, float, float]:
        """The hull body's ``<inertial pos>`` (MuJoCo body frame, z up) that puts the whole
        vehicle's CG under the CB at ``design.z_G_m`` below it, m."""
        m_h, m_p, des = self.hull_mass_kg, self.plane_mass_kg, self.design
        return (-m_p * des.plane_x_m / m_h, 0.0, -des.z_G_m * (m_h + m_p) / m_h)


def derive_default_vehicle(speed_mps: float, vehicle: str = "auv", iterations: int = 20) -> DefaultVehicleDerivation:
    """Iterate the plane position and CG height of ``models/<vehicle>`` until eq. 13's design settles.

    The plane's position and the CG height change the rigid-body mass matrix that
    :func:`design_for_eq13` starts from, so the design is repeated on the edited model (MjSpec,
    the files are not changed) until the plane moves by < 1e-10 m and the CG by < 1e-12 m.
    The plane's drag gain follows its lift gain (1/2 rho S = K / C_L_alpha).

    Args:
        speed_mps: U, m/s.
        vehicle: a folder of models/ with the hull geom ``hull`` (a prolate spheroid), bodies
            ``auv`` and ``stern_plane``, and a hinged fin in its hydro.toml.
        iterations: at most this many rounds.
    """

    folder = vehicle_dir(vehicle)
    hm = load_hydro_model(folder / "hydro.toml")
    spec = mujoco.MjSpec.from_file(str(folder / "scene.xml"))
    rho = spec.option.density
    hull_geom = spec.geom("hull")
    a, b = float(hull_geom.size[0]), float(hull_geom.size[1])
    Xud, Zwd, Mqd = lamb_spheroid_added_mass(a, b, rho)
    plane = [f for f in hm.fins if f.hinge][0]
    hull, pb = spec.body("auv"), spec.body("stern_plane")
    m_h = hull.mass
    m_p = pb.mass
    x_p, z_g = float(pb.pos[0]), 0.0
    A13, B13 = np.array(PAPER_A), np.array(PAPER_B)
    for _ in range(iterations):
        pb.pos = [x_p, 0.0, 0.0]
        hull.ipos = [-m_p * x_p / m_h, 0.0, -z_g * (m_h + m_p) / m_h]
        M, _mass, W = rigid_mass_uwq(spec)
        des = design_for_eq13(M, W, Xud, Zwd, Mqd, speed_mps, A13, B13, plane_drag_gain_kg_per_m=0.0)
        drag_gain = des.plane_lift_gain_kg_per_m / plane.lift_slope_per_rad * plane.drag_coefficient
        des = design_for_eq13(M, W, Xud, Zwd, Mqd, speed_mps, A13, B13, plane_drag_gain_kg_per_m=drag_gain)
        if abs(des.plane_x_m - x_p) < 1e-10 and abs(des.z_G_m - z_g) < 1e-12:
            break
        x_p, z_g = des.plane_x_m, des.z_G_m
    return DefaultVehicleDerivation(added_mass=(Xud, Zwd, Mqd), rigid_mass_uwq=M, hull_mass_kg=m_h,
                                    plane_mass_kg=m_p, design=des)


def derivation_report(d: DefaultVehicleDerivation) -> str:
    """The values models/auv/auv.xml and hydro.toml must hold, with the implied quantities (text)."""
    Xud, Zwd, Mqd = d.added_mass
    des = d.design
    x, _, z = d.hull_inertial_pos_m
    return "\n".join([
        f"Lamb added mass: X_udot {Xud:.6g} kg, Z_wdot {Zwd:.6g} kg, M_qdot {Mqd:.6g} kg m^2",
        f"rigid mass (u, w, q) FRD at the CB:\n{np.array2string(d.rigid_mass_uwq, precision=6)}",
        "auv.xml:",
        f"  stern_plane body pos x = {des.plane_x_m:.6f} m",
        f"  hull inertial pos = ({x:.6f}, 0, {z:.7f}) m"
        f"  (whole-vehicle z_G = {des.z_G_m * 1e3:.4f} mm below the CB)",
        "hydro.toml:",
        f"  Zqdot = Mwdot = {des.Zqdot_kg_m:.6g}",
        f"  stern_plane x = {des.plane_x_m:.6f}, lift_gain = {des.plane_lift_gain_kg_per_m:.6g}",
        f"  Zuw = {des.Zuw:.6g}, Zuq = {des.Zuq:.6g}, Muw = {des.Muw:.6g}, Muq = {des.Muq:.6g}",
        f"F = {des.F.tolist()}\nG = {des.G.tolist()}",
    ])
