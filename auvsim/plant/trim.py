"""Trim: thrust, stern-plane angle and pitch for steady, level, straight flight.

The steady-state residual is MuJoCo's own acceleration: for a candidate
(thrust T, pitch theta, plane angle delta, servo setpoint delta_cmd) the vehicle is placed at
the requested depth moving horizontally at the requested speed through still water
(body velocity relative to water v_b = R_nb^T [U, 0, 0]), ``mj_forward`` is run (the project
hydrodynamics included through the passive callback) and the accelerations

    r = [a_north, a_down, q_dot, delta_ddot]

(world surge and heave of the CB, pitch and hinge accelerations) must vanish.  ``scipy.optimize.root``
solves r(x) = 0; the servo setpoint differs from the plane angle by the hinge moment / kp
(servo droop).  A steady state of the ODE is also a fixed point of MuJoCo's implicitfast
step, so a trimmed vehicle stays trimmed in discrete time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.optimize import root

from auvsim.plant import frames

__all__ = ["Trim", "TrimError", "TrimProblem", "solve_trim"]


class TrimError(RuntimeError):
    """No steady level flight found at the requested speed and depth."""


@dataclass(frozen=True)
class Trim:
    """Steady level flight.

    thrust_N: thruster force along body x (N); delta_rad: actual stern-plane angle (rad, the
    paper's sign, + nose-up moment); pitch_rad: pitch (rad, + nose-up); delta_cmd_rad: servo
    setpoint that holds ``delta_rad`` against the hinge moment (rad); speed_mps: speed through
    the water (m/s); depth_m: CB depth (m, + down); w_mps: body heave velocity relative to water
    at trim (m/s, FRD, = U sin(theta)); residual: max |acceleration| left (m/s^2 or rad/s^2).
    """

    thrust_N: float
    delta_rad: float
    pitch_rad: float
    delta_cmd_rad: float
    speed_mps: float
    depth_m: float
    w_mps: float
    residual: float


@dataclass(frozen=True)
class TrimProblem:
    """Indices the trim residual needs (from the Vehicle); all ints are MuJoCo ids/addresses."""

    body_qpos_adr: int
    body_dof_adr: int
    hinge_qpos_adr: int
    hinge_dof_adr: int
    servo_actuator: int
    servo_act_adr: int
    thruster_actuator: int
    thrust_max_N: float


def write_state(m: mujoco.MjModel, d: mujoco.MjData, pb: TrimProblem, depth_m: float, pitch_rad: float,
                delta_rad: float, delta_cmd_rad: float, thrust_N: float, v_mj: np.ndarray,
                omega_mj: np.ndarray) -> None:
    """The one state setter of the vehicle (trim residual and ``Vehicle`` resets): ``d`` reset,
    then the CB at ``depth_m`` (m, + down), wings level heading north at ``pitch_rad``, the
    plane at ``delta_rad`` with command and servo setpoint ``delta_cmd_rad``, thruster force
    ``thrust_N``; ``v_mj`` (3,) world velocity of the CB and ``omega_mj`` (3,) body rates, both
    in MuJoCo axes (m/s, rad/s). Derived quantities are not recomputed (call mj_forward)."""
    mujoco.mj_resetData(m, d)
    a = pb.body_qpos_adr
    d.qpos[a:a + 3] = frames.pos_ned_to_mj([0.0, 0.0, depth_m])
    d.qpos[a + 3:a + 7] = frames.quat_ned_to_mj(frames.euler_zyx_to_quat_ned(0.0, pitch_rad, 0.0))
    d.qpos[pb.hinge_qpos_adr] = delta_rad
    v = pb.body_dof_adr
    d.qvel[v:v + 3] = v_mj
    d.qvel[v + 3:v + 6] = omega_mj
    d.ctrl[pb.thruster_actuator] = thrust_N
    d.ctrl[pb.servo_actuator] = delta_cmd_rad
    d.act[pb.servo_act_adr] = delta_cmd_rad


def _set_state(m: mujoco.MjModel, d: mujoco.MjData, pb: TrimProblem, speed: float, depth: float,
               x: np.ndarray) -> None:
    thrust, theta, delta, delta_cmd = (float(v) for v in x)
    # V_o = U north relative to the water: plus the uniform current m.opt.wind (world frame)
    write_state(m, d, pb, depth, theta, delta, delta_cmd, thrust,
                frames.vec_ned_to_mj([speed, 0.0, 0.0]) + m.opt.wind, np.zeros(3))


def _residual(m: mujoco.MjModel, d: mujoco.MjData, pb: TrimProblem, speed: float, depth: float,
              x: np.ndarray) -> np.ndarray:
    _set_state(m, d, pb, speed, depth, x)
    mujoco.mj_forward(m, d)
    v = pb.body_dof_adr
    # qacc: [a_o (MuJoCo world), omega_dot (MuJoCo body)] -> NED acceleration, FRD rates
    a_ned = frames.vec_mj_to_ned(d.qacc[v:v + 3])
    pqr_dot = frames.body_rates_mj_to_frd(d.qacc[v + 3:v + 6])
    return np.array([a_ned[0], a_ned[2], pqr_dot[1], d.qacc[pb.hinge_dof_adr]])


def _check_request(speed_mps: float, depth_m: float) -> None:
    if not (math.isfinite(speed_mps) and speed_mps >= 0.0):
        raise ValueError(f"speed_mps must be finite and >= 0, got {speed_mps}")
    if not (math.isfinite(depth_m) and depth_m >= 0.0):
        raise ValueError(f"depth_m must be finite and >= 0, got {depth_m}")


def _level_guess(m: mujoco.MjModel, d: mujoco.MjData, pb: TrimProblem, speed_mps: float,
                 depth_m: float) -> np.ndarray:
    """The first guess x0 = [thrust, 0, 0, 0]: the surge deceleration at zero thrust times
    the surge inertia (TrimError if that is beyond the thruster)."""
    x0 = np.zeros(4)
    r0 = _residual(m, d, pb, speed_mps, depth_m, x0)
    mujoco.mj_fullM(m, d, (Mfull := np.zeros((m.nv, m.nv))))
    x0[0] = max(0.0, -r0[0] * Mfull[pb.body_dof_adr, pb.body_dof_adr])
    if x0[0] > pb.thrust_max_N:
        raise TrimError(f"trim at U={speed_mps} m/s needs about {x0[0]:.0f} N of thrust, more "
                        f"than the thruster's {pb.thrust_max_N} N (actuator ctrlrange)")
    return x0


def _search(m: mujoco.MjModel, d: mujoco.MjData, pb: TrimProblem, speed_mps: float, depth_m: float,
            x0: np.ndarray, tol: float):
    """(scipy root solution, max |residual| at it): Powell's hybrid method from ``x0``, then,
    while it has neither converged nor reached ``tol``, from pitched guesses (nose up and
    down), keeping the best."""
    def solve(guess: np.ndarray):
        s = root(lambda x: _residual(m, d, pb, speed_mps, depth_m, x), guess, method="hybr",
                 options={"xtol": 1e-13, "maxfev": 400})
        return s, float(np.max(np.abs(_residual(m, d, pb, speed_mps, depth_m, s.x))))

    sol, resid = solve(x0)
    # Off-nominal (heavy or light at low speed) the level guess can stall the search; retry
    # from pitched guesses (nose up and down) before giving up.
    for pitch in (0.05, -0.05, 0.15, -0.15, 0.3, -0.3):
        if sol.success or resid <= tol:
            break
        guess = x0.copy()
        guess[1] = pitch
        cand, cand_resid = solve(guess)
        if cand_resid < resid:
            sol, resid = cand, cand_resid
    return sol, resid


def _accepted(m: mujoco.MjModel, pb: TrimProblem, sol, resid: float, speed_mps: float, depth_m: float,
              tol: float) -> Trim:
    """The :class:`Trim` of the search's end ``sol``, or TrimError saying why it is none: not
    converged, residual above ``tol``, thrust or plane setpoint outside their ranges."""
    thrust, theta, delta, delta_cmd = (float(v) for v in sol.x)
    lo, hi = m.actuator_ctrlrange[pb.servo_actuator]
    if not sol.success and resid > tol:
        # Say where the search ended: a plane or pitch beyond what the vehicle can hold
        # means steady level flight does not exist here (e.g. too heavy for the speed).
        beyond = " (plane setpoint outside its range: level flight is likely infeasible here)" \
            if not (lo <= delta_cmd <= hi) else ""
        raise TrimError(f"trim at U={speed_mps} m/s, depth={depth_m} m failed: {sol.message.strip()} "
                        f"(residual {resid:.3g}; search ended at thrust {thrust:.3g} N, pitch {theta:.3f} rad, "
                        f"plane {delta:.3f} rad, setpoint {delta_cmd:.3f} rad in [{lo:.3f}, {hi:.3f}]){beyond}")
    if resid > tol:
        raise TrimError(f"trim at U={speed_mps} m/s, depth={depth_m} m: residual {resid:.3g} > {tol}")
    if -1e-3 <= thrust < 0.0:  # numerically zero (at zero speed)
        thrust = 0.0
    if not (0.0 <= thrust <= pb.thrust_max_N):
        raise TrimError(f"trim at U={speed_mps} m/s needs thrust {thrust:.3g} N outside "
                        f"[0, {pb.thrust_max_N}] N")
    if not (lo <= delta_cmd <= hi):
        raise TrimError(f"trim at U={speed_mps} m/s needs plane setpoint {delta_cmd:.3f} rad "
                        f"outside [{lo}, {hi}] rad")
    return Trim(thrust_N=thrust, delta_rad=delta, pitch_rad=theta, delta_cmd_rad=delta_cmd,
                speed_mps=float(speed_mps), depth_m=float(depth_m),
                w_mps=float(speed_mps * math.sin(theta)), residual=resid)


def solve_trim(m: mujoco.MjModel, pb: TrimProblem, speed_mps: float, depth_m: float,
               *, tol: float = 1e-9) -> Trim:
    """Trim for level flight at ``speed_mps`` (m/s through still water) and ``depth_m`` (m).

    ``m`` must be the vehicle's model with its HydroTerms registered.  Uses a scratch MjData,
    so the caller's simulation state is untouched.  Raises ``TrimError`` if no solution
    within the thruster and plane limits is found.
    """
    _check_request(speed_mps, depth_m)
    d = mujoco.MjData(m)
    x0 = _level_guess(m, d, pb, speed_mps, depth_m)
    sol, resid = _search(m, d, pb, speed_mps, depth_m, x0, tol)
    return _accepted(m, pb, sol, resid, speed_mps, depth_m, tol)
