"""Reading the closed-form model's inputs from a compiled MuJoCo vehicle.

:func:`geometry_from_model` reads every fluid geom of the vehicle's subtree at the reference
configuration (level, hinges at 0): semi-axes permuted to the body axes, centre, fluid
coefficients and the virtual masses MuJoCo computed at compile time (``geom_fluid``); the
rigid body about O (mass, CG, pitch inertia); all in body FRD through :mod:`auvsim.plant.frames`.
The result, :class:`VehicleGeometry`, feeds :mod:`.derivatives`.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from auvsim.plant import frames
from auvsim.plant.calibration.derivatives import (
    FluidEllipsoid,
    HydroDerivatives,
    RigidBodyLongitudinal,
    longitudinal_derivatives,
    lumped_added_mass_wq,
    state_space_from_derivatives,
)

__all__ = ["VehicleGeometry", "geometry_from_model"]


@dataclass(frozen=True, eq=False)
class VehicleGeometry:
    """What the analytic model needs from a compiled vehicle, in body FRD about O.

    Attributes:
        rigid: rigid-body / hydrostatic data (plane included, locked at delta = 0).
        geoms: the fluid geoms (the stern plane's with ``plane_sign != 0``).
        added_mass_wq: (2, 2) added mass of (w, q) about O from the same per-geom virtual
            masses the engine uses (lumped exactly like ``auvsim.plant.hydrodynamics``).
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
    t = int(geom_type)
    if t == int(mujoco.mjtGeom.mjGEOM_SPHERE):
        return np.array([size[0]] * 3)
    if t == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
        return np.array([size[0], size[0], size[1] + size[0]])
    if t == int(mujoco.mjtGeom.mjGEOM_CYLINDER):
        return np.array([size[0], size[0], size[1]])
    return np.array(size[:3], dtype=float)


def _body_id(m, root_body: str | int) -> int:
    bid = root_body if isinstance(root_body, int) else mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, root_body)
    if bid < 0:
        raise ValueError(f"root_body: no body {root_body!r}")
    return bid


def _reference_data(m, bid: int) -> mujoco.MjData:
    """Data at the reference configuration: ``qpos0`` with the free joint of body ``bid`` at
    identity attitude; kinematics and CoM positions computed."""
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    fj = int(m.body_jntadr[bid])
    qa = int(m.jnt_qposadr[fj])
    d.qpos[qa + 3:qa + 7] = [1.0, 0.0, 0.0, 0.0]
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    return d


def _in_subtree(m, b: int, bid: int) -> bool:
    """Whether body ``b`` is ``bid`` or one of its descendants."""
    while b > 0:
        if b == bid:
            return True
        b = int(m.body_parentid[b])
    return False


def _plane_hinge(m, d: mujoco.MjData, bid: int, plane_joint: str | None, plane_body: str | None,
                 ) -> tuple[int, int, np.ndarray]:
    """(plane body id or -1, plane_sign, hinge position (3,) m FRD about O) of the stern plane
    (see :func:`geometry_from_model`'s ``plane_joint`` and ``plane_body``)."""
    R_WB, p_WB = d.xmat[bid].reshape(3, 3), d.xpos[bid]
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
    return plane_bid, int(np.sign(axis_frd[1])), frames.vec_mj_to_ned(R_WB.T @ (anchor_W - p_WB))


def _fluid_geom(m, d: mujoco.MjData, g: int, bid: int, plane_sign: int, hinge_frd: np.ndarray,
                ) -> FluidEllipsoid:
    """Geom ``g`` as a :class:`FluidEllipsoid` in FRD about O (body ``bid``'s origin): its
    axes permuted to the body axes (ValueError if it is not aligned with them up to
    90-degree turns), virtual masses and inertias times the density (``geom_fluid``)."""
    R_WB, p_WB = d.xmat[bid].reshape(3, 3), d.xpos[bid]
    rho = float(m.opt.density)
    R_Bg = R_WB.T @ d.geom_xmat[g].reshape(3, 3)
    R_bg = frames.S @ R_Bg  # geom axes expressed in FRD
    perm = np.abs(R_bg)
    if not np.allclose(perm, np.round(perm), atol=1e-6):
        raise ValueError(f"geom {g}: not aligned with the body axes (R_bg = {R_bg.round(4)})")
    P = np.round(perm)  # P[i, k] = 1 when geom axis k lies along body axis i
    semi_g = _semi_axes(m.geom_type[g], m.geom_size[g])
    name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
    return FluidEllipsoid(
        name=name,
        semi_axes_m=P @ semi_g,
        position_m=frames.vec_mj_to_ned(R_WB.T @ (d.geom_xpos[g] - p_WB)),
        fluidcoef=m.geom_fluid[g, 1:6].copy(),
        added_mass_kg=P @ (rho * m.geom_fluid[g, 6:9]),
        added_inertia_kgm2=P @ (rho * m.geom_fluid[g, 9:12]),
        plane_sign=plane_sign,
        hinge_position_m=hinge_frd,
    )


def _rigid_body(m, d: mujoco.MjData, bid: int, buoyancy_N: float | None) -> RigidBodyLongitudinal:
    """The rigid body of body ``bid``'s subtree about O, FRD: mass, CG and pitch inertia
    I_yy,O = sum(e_y' I_b e_y + m_b |r_b,perp|^2) (parallel axes about body y through O)."""
    R_WB, p_WB = d.xmat[bid].reshape(3, 3), d.xpos[bid]
    mass = 0.0
    first = np.zeros(3)
    iyy = 0.0
    e_y_W = R_WB @ frames.vec_ned_to_mj(np.array([0.0, 1.0, 0.0]))
    for b in range(1, m.nbody):
        if not _in_subtree(m, b, bid):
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
    return RigidBodyLongitudinal(
        mass_kg=mass, cg_m=tuple(cg_frd), iyy_o_kgm2=iyy,
        buoyancy_N=mass * gmag if buoyancy_N is None else float(buoyancy_N),
        cb_m=(0.0, 0.0, 0.0), gravity_mps2=gmag,
    )


def geometry_from_model(m, root_body: str | int = "auv", plane_joint: str | None = "stern_plane",
                        buoyancy_N: float | None = None, plane_body: str | None = None,
                        ) -> VehicleGeometry:
    """Extract :class:`VehicleGeometry` from a compiled ``mujoco.MjModel``.

    Every geom of the vehicle's subtree with fluid interaction on is read at the reference
    configuration (free joint at identity attitude, all hinges at 0): its centre relative
    to the root body's origin O and the permutation taking its axes to the body axes
    (geoms must be aligned with the body axes up to 90-degree turns). Positions and axes
    are converted to FRD with :mod:`auvsim.plant.frames`. Geoms of the body moved by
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
    bid = _body_id(m, root_body)
    rho = float(m.opt.density)
    if rho <= 0:
        raise ValueError("m.opt.density: must be positive for the fluid model")
    d = _reference_data(m, bid)
    plane_bid, plane_sign, hinge_frd = _plane_hinge(m, d, bid, plane_joint, plane_body)
    geoms = tuple(_fluid_geom(m, d, g, bid, plane_sign if int(m.geom_bodyid[g]) == plane_bid else 0, hinge_frd)
                  for g in range(m.ngeom)
                  if _in_subtree(m, int(m.geom_bodyid[g]), bid) and m.geom_fluid[g, 0] != 0.0)
    # (w, q) added mass about O in FRD from the per-geom sum (same lumping as hydrodynamics)
    return VehicleGeometry(rigid=_rigid_body(m, d, bid, buoyancy_N), geoms=geoms,
                           added_mass_wq=lumped_added_mass_wq(geoms),
                           density_kgm3=rho, viscosity=float(m.opt.viscosity))
