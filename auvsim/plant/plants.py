"""Plants the closed loop can fly: a linear state-space model, or the MuJoCo vehicle.

All plants speak the marine state ``x = [theta, w, q, z]`` (rad, m/s, rad/s, m; FRD body,
NED world, depth positive down) and the stern-plane angle ``delta`` (rad, positive gives a
nose-up pitch moment). They share one interface (ARCHITECTURE.md, ``Plant``)::

    plant.reset(x0, delta0)
    plant.advance(delta_cmd, duration_s, current_ned_mps)   # delta_cmd held (ZOH)
    plant.state() -> MarineState

:class:`LinearPlant` integrates ``dx/dt = A x + B delta + e_z v_down`` exactly over each
interval (zero-order hold on both inputs), where ``v_down`` is the down component of the
water velocity: with ``w`` relative to the water, the depth rate is ``-U theta + w +
v_down``. Horizontal current does not enter a model written relative to the water; it
moves only the drawn track.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from scipy.signal import cont2discrete

from auvsim.plant.state import Q, THETA, W, Z, MarineState, make_state  # noqa: F401  (the indices, for callers)

_NAN = float("nan")  # MarineState's thrust and rpm without propulsion


class Plant(Protocol):
    """What the closed-loop runner needs from a plant."""

    name: str

    def reset(self, x0: np.ndarray, delta0: float, current_ned_mps: np.ndarray | None = None) -> None:
        """Start at ``x0`` = [theta, w, q offsets from trim, absolute depth z] and plane
        angle ``delta0`` offset from trim, moving with the water ``current_ned_mps`` (3,)."""

    def advance(self, delta_cmd: float, duration_s: float, current_ned_mps: np.ndarray,
                water_accel_ned_mps2: np.ndarray | None = None) -> None:
        """Hold ``delta_cmd`` (rad) for ``duration_s``; the water moves at ``current_ned_mps``
        (3,) and accelerates at ``water_accel_ned_mps2`` (3,) m/s^2 over the interval (None:
        0), both NED."""

    def state(self) -> MarineState: ...


def pitch_quaternion_wxyz(theta_rad: float) -> np.ndarray:
    """Attitude (body FRD -> NED) of a wings-level vehicle heading north at pitch theta.

    A rotation by theta about the body y (starboard) axis: nose-up for theta > 0. It is
    :func:`auvsim.plant.frames.euler_zyx_to_quat_ned` ``(0, theta, 0)`` with the roll and yaw
    factors put in (cos 0 = 1, sin 0 = 0): the same products on the pitch terms in the same
    order, so the same bits (signed zeros too), without the four trigonometric calls for the
    zero angles (it runs once a sample).
    """
    if not math.isfinite(theta_rad):
        raise ValueError(f"pitch_rad must be finite, got {theta_rad}")
    cp, sp = math.cos(0.5 * theta_rad), math.sin(0.5 * theta_rad)
    # frames' (w, x, y, z) with cr = cy = 1 and sr = sy = 0; a factor of 1 changes no bit
    return np.array([cp + 0.0 * sp * 0.0, 0.0 * cp - sp * 0.0, sp + 0.0 * cp * 0.0, cp * 0.0 - 0.0 * sp])


class LinearPlant:
    """Continuous LTI plant about an operating point, integrated exactly (ZOH inputs)::

        dx/dt     = A (x - x_op) + B (delta - delta_op) + E v_down
        ddelta/dt = (delta_cmd - delta) / tau          (servo lag; delta = delta_cmd if tau = 0)

    Args:
        A: (4, 4) state matrix in the marine state order, 1/s.
        B: (4,) or (4, 1) input matrix, per rad of delta.
        speed_mps: the surge speed U the model was built at, m/s (moves the drawn track).
        name: label of the plant in results ("paper", "linearized").
        x_op: (4,) trim state [theta, w, q, z] (z is irrelevant: A's z column is zero).
        delta_op: trim plane angle, rad.
        servo_tau_s: first-order lag of the plane angle behind its command, s (0: none,
            the plane angle is the command, as in eq. 13).

    ``reset(x0, delta0)`` takes the initial state as offsets from the trim for theta, w,
    q and delta, and the absolute depth, like every plant; ``state()`` is absolute.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, speed_mps: float, name: str = "linear",
                 x_op: np.ndarray | None = None, delta_op: float = 0.0, servo_tau_s: float = 0.0) -> None:
        A = np.asarray(A, dtype=float)
        B = np.asarray(B, dtype=float).reshape(-1, 1)
        if A.shape != (4, 4) or B.shape != (4, 1):
            raise ValueError(f"LinearPlant {name!r}: A must be (4, 4) and B (4,), got {A.shape}, {B.shape}")
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
            raise ValueError(f"LinearPlant {name!r}: A and B must be finite")
        if not (np.isfinite(servo_tau_s) and servo_tau_s >= 0):
            raise ValueError(f"LinearPlant {name!r}: servo_tau_s must be >= 0, got {servo_tau_s!r}")
        self.name = name
        self.A = A
        self.B = B
        self.E = np.zeros((4, 1))
        self.E[Z, 0] = 1.0  # vertical water velocity advects the depth
        self.speed_mps = float(speed_mps)
        self.servo_tau_s = float(servo_tau_s)
        self.x_op = np.zeros(4) if x_op is None else np.asarray(x_op, dtype=float).copy()
        self.x_op[Z] = 0.0
        self.delta_op = float(delta_op)
        self._op = tuple(self.x_op.tolist())  # x_op as floats for state() (taken again at reset)
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        # the interval last advanced over and its matrices, Gamma's columns apart (the per-sample path)
        self._step_dt = math.nan
        self._step: tuple[np.ndarray, np.ndarray, np.ndarray] = (np.eye(5), np.zeros(5), np.zeros(5))
        self._xi = np.zeros(5)  # [x - x_op, delta - delta_op]; xi[Z] is the absolute depth
        self._cmd = self.delta_op  # the plane command held, rad
        self._t = 0.0
        self._north = 0.0
        self._east = 0.0

    def _discrete(self, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact ZOH discretisation of one interval: (Phi (5, 5), Gamma (5, 2)) for the
        state [x - x_op, delta - delta_op] and inputs [delta_cmd - delta_op, v_down]."""
        hit = self._cache.get(duration_s)
        if hit is not None:
            return hit
        if self.servo_tau_s > 0:
            Ac = np.zeros((5, 5))
            Ac[:4, :4] = self.A
            Ac[:4, 4:] = self.B
            Ac[4, 4] = -1.0 / self.servo_tau_s
            Bc = np.zeros((5, 2))
            Bc[4, 0] = 1.0 / self.servo_tau_s
            Bc[:4, 1:] = self.E
            n = 5
        else:  # the plane angle is the command: delta is an input, not a state
            Ac, Bc, n = self.A, np.hstack([self.B, self.E]), 4
        # scipy's ZOH (Van Loan, one expm): the discretisation mpc.model uses too
        Ad, Bd, _, _, _ = cont2discrete((Ac, Bc, np.eye(n), np.zeros((n, 2))), duration_s, method="zoh")
        Phi, Gamma = np.zeros((5, 5)), np.zeros((5, 2))
        Phi[:n, :n], Gamma[:n] = Ad, Bd
        if n == 4:
            Gamma[4, 0] = 1.0  # delta follows the command at once
        hit = (Phi, Gamma)
        self._cache[duration_s] = hit
        return hit

    def reset(self, x0: np.ndarray, delta0: float, current_ned_mps: np.ndarray | None = None) -> None:
        # A model written relative to the water needs no initial current.
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (4,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"LinearPlant {self.name!r}: x0 must be a finite (4,) array, got {x0!r}")
        self._xi = np.append(x0, float(delta0))
        self._op = tuple(self.x_op.tolist())
        self._cmd = float(delta0) + self.delta_op
        self._t = 0.0
        self._north = 0.0
        self._east = 0.0

    def advance(self, delta_cmd: float, duration_s: float, current_ned_mps: np.ndarray,
                water_accel_ned_mps2: np.ndarray | None = None) -> None:
        # The water's acceleration has no term in a model written relative to the water with
        # constant-speed dynamics (eq. 13); the vertical water velocity moves the depth.
        if duration_s != self._step_dt:  # a new interval: its matrices (the loop keeps one)
            Phi, Gamma = self._discrete(duration_s)
            self._step = (Phi, Gamma[:, 0].copy(), Gamma[:, 1].copy())
            self._step_dt = duration_s
        Phi, g_cmd, g_down = self._step
        c = current_ned_mps
        c_north, c_east, c_down = c.tolist() if type(c) is np.ndarray else (float(c[0]), float(c[1]), float(c[2]))
        self._xi = Phi @ self._xi + g_cmd * (delta_cmd - self.delta_op) + g_down * c_down
        self._cmd = float(delta_cmd)
        self._t += duration_s
        self._north += (self.speed_mps + c_north) * duration_s
        self._east += c_east * duration_s

    def state(self) -> MarineState:
        d_theta, d_w, d_q, z, d_delta = self._xi.tolist()
        op_theta, op_w, op_q, op_z = self._op  # op_z = 0: depth is absolute
        theta, z = d_theta + op_theta, z + op_z
        # make_state: MarineState(t, theta, w, q, z, delta, u, position, quat, delta_cmd,
        # thrust_N, propeller_rpm, v, phi, psi, p, r), the fast way (one record a sample)
        return make_state(self._t, theta, d_w + op_w, d_q + op_q, z, d_delta + self.delta_op, self.speed_mps,
                          np.array([self._north, self._east, z]), pitch_quaternion_wxyz(theta),
                          self._cmd, _NAN, _NAN, 0.0, 0.0, 0.0, 0.0, 0.0)
