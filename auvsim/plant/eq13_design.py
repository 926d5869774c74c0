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

``experiments/derive_default_vehicle.py`` runs it on the compiled default vehicle and prints
the numbers that models/auv/ holds; tests/test_default_vehicle.py checks the result against
eq. 13 entry by entry through MuJoCo's linearisation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Eq13Design", "design_for_eq13", "lamb_spheroid_added_mass"]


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
    Bwq = B[1:3]
    if Aq[0] == 0.0:
        raise ValueError("A[q, theta] must be non-zero")
    m35 = -m33 * Aw[0] / Aq[0]   # = -Z_qdot (added) - m x_G (rigid, 0 here)
    m35_added = m35 - float(M[1, 2])
    mzg = float(M[0, 2])
    M2 = np.array([[m33, m35], [m35, m55 - mzg * mzg / m11]])
    F = M2 @ np.vstack([Aw, Aq])
    G = M2 @ Bwq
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
