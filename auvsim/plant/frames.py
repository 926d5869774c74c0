"""Frame conventions: the ONLY place where MuJoCo's z-up frames meet NED/FRD.

MuJoCo side (what ``models/auv.xml`` is written in)
    world ``W``: x north, y west, z up; the free surface is the plane z = 0.
    body  ``B``: x forward, y port (left), z up (dorsal); origin at the centre of buoyancy.
Marine side (public API, controller, eq. 13)
    world ``n`` (NED): x north, y east, z down; depth = z_n, positive down.
    body  ``b`` (FRD): x forward, y starboard (right), z down.

Both pairs differ by the same proper rotation, a half turn about x:
``S = diag(1, -1, -1)``, ``S = S^T = S^-1``.  Hence for any vector and rotation

    v_n = S v_W,       v_b = S v_B,       R_nb = S R_WB S,

and for unit quaternions (wxyz, Hamilton) ``q_nb = q_S * q_WB * q_S^-1`` with
``q_S = (0, 1, 0, 0)``, which flips the sign of the y and z components:
``q_nb = (w, x, -y, -z)``.

Signs that follow (checked by tests/test_frames.py):
    * pitch theta (ZYX Euler about FRD y, starboard) is positive nose-up; a rotation about
      MuJoCo's body y (port) by +a is a nose-DOWN rotation, theta = -a;
    * the free joint's angular velocity (body frame B) maps to FRD rates
      (p, q, r) = (wx, -wy, -wz): q > 0 is nose-up pitch rate;
    * the stern-plane hinge turns about MuJoCo's +y (port); +delta is leading edge down,
      which lifts the tail downwards and gives a nose-up moment (eq. 13's B[2] > 0), so the
      hinge angle is the paper's delta with no sign change.

Quaternion storage: MuJoCo and this module use wxyz; scipy and Rerun use xyzw
(``quat_wxyz_to_xyzw`` / ``quat_xyzw_to_wxyz``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "S",
    "vec_mj_to_ned",
    "vec_ned_to_mj",
    "pos_mj_to_ned",
    "pos_ned_to_mj",
    "quat_mj_to_ned",
    "quat_ned_to_mj",
    "quat_wxyz_to_xyzw",
    "quat_xyzw_to_wxyz",
    "euler_zyx_to_quat_ned",
    "quat_ned_to_euler_zyx",
    "rotmat_from_quat_wxyz",
    "body_rates_mj_to_frd",
    "body_rates_frd_to_mj",
    "depth_from_mj_z",
    "mj_z_from_depth",
    "marine_state_from_mj",
    "mat6_mj_to_frd",
]

#: Half turn about x mapping MuJoCo z-up frames to NED / FRD (and back).
S: np.ndarray = np.diag([1.0, -1.0, -1.0])
S.setflags(write=False)


def _as_vec3(v: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a}")
    return a


def _as_quat(q: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(q, dtype=float)
    if a.shape != (4,):
        raise ValueError(f"{name} must have shape (4,), got {a.shape}")
    n = float(np.linalg.norm(a))
    if not math.isfinite(n) or n < 1e-9:
        raise ValueError(f"{name} must be a finite non-zero quaternion, got {a}")
    return a / n


def vec_mj_to_ned(v_mj: Sequence[float] | np.ndarray) -> np.ndarray:
    """Free vector (3,) from a MuJoCo z-up frame to its marine twin (W->NED or B->FRD)."""
    a = _as_vec3(v_mj, "v_mj")
    return np.array([a[0], -a[1], -a[2]])


def vec_ned_to_mj(v_ned: Sequence[float] | np.ndarray) -> np.ndarray:
    """Free vector (3,) from NED (or FRD) to MuJoCo's world (or body) frame."""
    a = _as_vec3(v_ned, "v_ned")
    return np.array([a[0], -a[1], -a[2]])


def pos_mj_to_ned(p_mj: Sequence[float] | np.ndarray) -> np.ndarray:
    """Position (3,) m in MuJoCo world -> NED; the surface z = 0 maps to depth 0."""
    return vec_mj_to_ned(p_mj)


def pos_ned_to_mj(p_ned: Sequence[float] | np.ndarray) -> np.ndarray:
    """Position (3,) m in NED (z = depth, down +) -> MuJoCo world (z up)."""
    return vec_ned_to_mj(p_ned)


def depth_from_mj_z(z_mj: float) -> float:
    """Depth in m (positive down) of a point at MuJoCo world height ``z_mj`` (m, up +)."""
    return -float(z_mj)


def mj_z_from_depth(depth_m: float) -> float:
    """MuJoCo world height (m, up +) of a point at ``depth_m`` (m, positive down)."""
    return -float(depth_m)


def quat_mj_to_ned(q_wb_wxyz: Sequence[float] | np.ndarray) -> np.ndarray:
    """Attitude quaternion (4,) wxyz of B in W -> attitude of FRD in NED (wxyz)."""
    q = _as_quat(q_wb_wxyz, "q_wb_wxyz")
    return np.array([q[0], q[1], -q[2], -q[3]])


def quat_ned_to_mj(q_nb_wxyz: Sequence[float] | np.ndarray) -> np.ndarray:
    """Attitude quaternion (4,) wxyz of FRD in NED -> attitude of B in W (wxyz)."""
    q = _as_quat(q_nb_wxyz, "q_nb_wxyz")
    return np.array([q[0], q[1], -q[2], -q[3]])


def quat_wxyz_to_xyzw(q_wxyz: Sequence[float] | np.ndarray) -> np.ndarray:
    """Reorder quaternions (..., 4) from MuJoCo's wxyz to scipy/Rerun's xyzw (row-wise)."""
    q = np.asarray(q_wxyz, dtype=float)
    if q.ndim == 0 or q.shape[-1] != 4:
        raise ValueError(f"q_wxyz must have shape (..., 4), got {q.shape}")
    return q[..., [1, 2, 3, 0]]


def quat_xyzw_to_wxyz(q_xyzw: Sequence[float] | np.ndarray) -> np.ndarray:
    """Reorder a quaternion (4,) from scipy/Rerun's xyzw to MuJoCo's wxyz."""
    q = np.asarray(q_xyzw, dtype=float)
    if q.shape != (4,):
        raise ValueError(f"q_xyzw must have shape (4,), got {q.shape}")
    return np.array([q[3], q[0], q[1], q[2]])


def euler_zyx_to_quat_ned(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Quaternion q_nb (4,) wxyz from ZYX Euler angles (Fossen 2021, ch. 2).

    ``R_nb = Rz(yaw) Ry(pitch) Rx(roll)``; pitch positive nose-up, yaw positive to starboard.
    """
    for name, val in (("roll_rad", roll_rad), ("pitch_rad", pitch_rad), ("yaw_rad", yaw_rad)):
        if not math.isfinite(val):
            raise ValueError(f"{name} must be finite, got {val}")
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return np.array([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ])


def quat_ned_to_euler_zyx(q_nb_wxyz: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    """ZYX Euler angles (roll, pitch, yaw) in rad from q_nb (4,) wxyz; pitch in [-pi/2, pi/2]."""
    w, x, y, z = _as_quat(q_nb_wxyz, "q_nb_wxyz")
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    pitch = math.asin(s)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def rotmat_from_quat_wxyz(q_wxyz: Sequence[float] | np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (wxyz); maps child-frame to parent-frame."""
    w, x, y, z = _as_quat(q_wxyz, "q_wxyz")
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def body_rates_mj_to_frd(omega_B: Sequence[float] | np.ndarray) -> np.ndarray:
    """Angular velocity (3,) rad/s in MuJoCo body axes -> FRD rates (p, q, r)."""
    return vec_mj_to_ned(omega_B)


def body_rates_frd_to_mj(pqr: Sequence[float] | np.ndarray) -> np.ndarray:
    """FRD body rates (p, q, r) (3,) rad/s -> angular velocity in MuJoCo body axes."""
    return vec_ned_to_mj(pqr)


def mat6_mj_to_frd(M_B: np.ndarray) -> np.ndarray:
    """A (6, 6) body-frame matrix for twists [v; omega] (mass, added mass) from MuJoCo body
    axes B to FRD: T M T with T = blkdiag(S, S)."""
    M = np.asarray(M_B, dtype=float)
    if M.shape != (6, 6):
        raise ValueError(f"M_B must have shape (6, 6), got {M.shape}")
    T = np.kron(np.eye(2), S)
    return T @ M @ T


def marine_state_from_mj(qpos7: Sequence[float], qvel6: Sequence[float],
                         current_ned: Sequence[float]) -> tuple[tuple[float, float, float],
                                                                tuple[float, float, float, float],
                                                                tuple[float, float, float],
                                                                tuple[float, float, float],
                                                                tuple[float, float, float]]:
    """Free-joint state -> marine quantities, in plain floats (the per-control-step path).

    qpos7: MuJoCo free-joint [x, y, z, qw, qx, qy, qz] (world z up, wxyz);
    qvel6: [V_o (world, m/s); omega (body B, rad/s)]; current_ned: water velocity (3,) m/s NED.
    Returns (position_ned, q_nb wxyz (unit), (roll, pitch, yaw) rad,
    (u, v, w) m/s FRD relative to the water, (p, q, r) rad/s FRD).  Same conventions as the
    functions above (tested against them); written out to avoid small-array overhead.
    """
    x, y, z, qw, qx, qy, qz = (float(a) for a in qpos7)
    vx, vy, vz, wx, wy, wz = (float(a) for a in qvel6)
    cn, ce, cd = (float(a) for a in current_ned)
    nrm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if not (nrm > 1e-9 and math.isfinite(nrm)):
        raise ValueError(f"qpos7 must hold a finite non-zero quaternion, got {qpos7!r}")
    w0, x0, y0, z0 = qw / nrm, qx / nrm, -qy / nrm, -qz / nrm  # q_nb = (w, x, -y, -z)
    roll = math.atan2(2.0 * (w0 * x0 + y0 * z0), 1.0 - 2.0 * (x0 * x0 + y0 * y0))
    sp = 2.0 * (w0 * y0 - z0 * x0)
    pitch = math.asin(1.0 if sp > 1.0 else (-1.0 if sp < -1.0 else sp))
    yaw = math.atan2(2.0 * (w0 * z0 + x0 * y0), 1.0 - 2.0 * (y0 * y0 + z0 * z0))
    r00 = 1 - 2 * (y0 * y0 + z0 * z0)
    r01 = 2 * (x0 * y0 - w0 * z0)
    r02 = 2 * (x0 * z0 + w0 * y0)
    r10 = 2 * (x0 * y0 + w0 * z0)
    r11 = 1 - 2 * (x0 * x0 + z0 * z0)
    r12 = 2 * (y0 * z0 - w0 * x0)
    r20 = 2 * (x0 * z0 - w0 * y0)
    r21 = 2 * (y0 * z0 + w0 * x0)
    r22 = 1 - 2 * (x0 * x0 + y0 * y0)
    vn, ve, vd = vx - cn, -vy - ce, -vz - cd  # NED velocity relative to the water
    u = r00 * vn + r10 * ve + r20 * vd  # R_nb^T v
    v = r01 * vn + r11 * ve + r21 * vd
    w = r02 * vn + r12 * ve + r22 * vd
    return (x, -y, -z), (w0, x0, y0, z0), (roll, pitch, yaw), (u, v, w), (wx, -wy, -wz)
