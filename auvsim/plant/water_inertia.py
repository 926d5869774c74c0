"""Water-motion inertia: the Froude-Krylov and added-mass forces of an accelerating flow.

A body in water that accelerates (a wave's orbital motion, a changing current) feels, besides
the forces of its velocity relative to the water, the pressure gradient that accelerates
the water itself (Froude-Krylov) and the reaction of the added mass to the water's
acceleration.  For a body small against the flow's length scale (a 1.6-3.6 m AUV in waves of
~100 m length) the flow is locally uniform and the force on the body (Fossen 2021, *Handbook
of Marine Craft Hydrodynamics and Motion Control*, 2nd ed., sec. 10.3 and eq. 6.4's
relative-velocity form; Newman 1977, *Marine Hydrodynamics*, sec. 4.17) is::

    tau = -M_A nu_r_dot + [rho V a_w^B; 0]  =  -M_A nu_dot + (M_A + M_FK) [a_w^B; 0]
    nu_r_dot = nu_dot - [a_w^B; 0],   M_FK = blkdiag(rho V I_3, 0_3)

``a_w^B = R^T a_w`` the water's acceleration in body axes (a_w in the world), ``V`` the
displaced volume, about the centre of buoyancy o (the Froude-Krylov force of a uniform
pressure gradient acts at the centroid of the displaced volume, so it has no moment about
o).  The ``-M_A nu_dot`` part is in the mass matrix already (auvsim.plant.hydrodynamics); this
module supplies the second part, the **water-inertia wrench**::

    F_B   = (rho V I_3 + M_A,11) a_w^B          (N, body axes)
    tau_B = M_A,21 a_w^B                        (N m, body axes, about o)

It is consistent with the relative-velocity terms: a neutrally buoyant body (m = rho V)
with zero relative velocity stays at zero relative velocity, ``(m I + M_A,11) a = F_B``,
i.e. it follows the water particle exactly (tests/test_water_inertia.py).  Partly
emerged, the kernels scale the wrench by the submerged fraction f (auvsim.plant.hydrostatics).

The water acceleration is the material derivative Du/Dt of the water at the vehicle's
position (local plus convective part: the pressure gradient that accelerates a water
particle, which is what the vehicle follows; ``WaterMotion.acceleration``), held over each
control interval like the water velocity, which the vehicle ramps at that rate.

Frames: any right-handed body frame (the kernels use MuJoCo B, x fwd, y port, z up, with
``M_A`` in the same axes); SI units.
"""

from __future__ import annotations

import numpy as np

__all__ = ["water_inertia_matrix", "water_inertia_wrench"]


def water_inertia_matrix(M_A: np.ndarray, rho_kg_m3: float, volume_m3: float) -> np.ndarray:
    """The (6, 3) map a_w^B -> [F_B; tau_B] of the water-inertia wrench: ``[rho V I + M_11;
    M_21]``.  M_A: (6, 6) added-mass matrix about o (kg, kg m, kg m^2); rho_kg_m3: water
    density; volume_m3: displaced volume."""
    M = np.asarray(M_A, dtype=float)
    if M.shape != (6, 6):
        raise ValueError(f"M_A must be (6, 6), got {M.shape}")
    if not (rho_kg_m3 > 0.0 and volume_m3 >= 0.0):
        raise ValueError(f"need rho > 0 and V >= 0, got {rho_kg_m3}, {volume_m3}")
    K = M[:, :3].copy()
    K[:3, :3] += rho_kg_m3 * volume_m3 * np.eye(3)
    return K


def water_inertia_wrench(M_A: np.ndarray, rho_kg_m3: float, volume_m3: float,
                         R_wb: np.ndarray, a_water_world: np.ndarray,
                         submerged_fraction: float = 1.0) -> np.ndarray:
    """Water-inertia wrench (6,) [F_B (N); tau_B (N m)] in body axes about o.

    R_wb: (3, 3) body-to-world rotation; a_water_world: (3,) water acceleration in the same
    world frame, m/s^2; submerged_fraction: 0..1 scale (0 in air).  Frames must match M_A's
    (FRD with NED, or MuJoCo B with W).
    """
    a_b = np.asarray(R_wb, dtype=float).T @ np.asarray(a_water_world, dtype=float)
    return float(submerged_fraction) * (water_inertia_matrix(M_A, rho_kg_m3, volume_m3) @ a_b)
