"""Linearisation of the MuJoCo vehicle at trim, mapped to the paper's (A, B) of eq. 13.

Procedure (``linearize_vehicle``), all MuJoCo calls inside ``Vehicle.physics()`` so that
the project's added-mass term and buoyancy (a passive callback) are part of the dynamics:

1. ``Vehicle.reset(depth_m, speed_mps)`` puts the vehicle at its trim (thrust, plane angle,
   servo setpoint, pitch for level flight at U); the hinge is in equilibrium there.
2. The Jacobian of the full MuJoCo state ``s = [dqpos (nv, tangent space), qvel (nv),
   act (na)]``, continuous time:

   * ``method="continuous"`` (default): central differences of ``[qvel, qacc, act_dot]``
     from ``mj_forward`` (:func:`continuous_jacobians`) - exact continuous derivatives of
     what the simulator integrates, no integrator involved;
   * ``method="transition"``: ``mujoco.mjd_transitionFD`` (centred) of one physics step,
     ``s+ = Ad s + Bd ctrl``, mapped to continuous time by the matrix logarithm of
     ``[[Ad, Bd], [0, I]] = expm([[A, B], [0, 0]] dt)`` (:func:`continuous_from_discrete`).
     The one-step map of a semi-implicit integrator is not a matrix exponential, so this
     route carries an O(dt) error (tested to converge to the continuous one at first
     order; 2.7 % at 5 ms for the calibrated vehicle, tens of percent or no real logarithm
     for the stiff REMUS-size vehicle at 5 m/s). It is kept as the cross-check.
3. **Input = the plane angle itself.** The paper's input is the stern-plane angle, the
   MuJoCo vehicle's is the servo command. We treat the hinge angle as the input: the hinge
   is held at ``delta`` (hinge rate and acceleration zero) and the servo's drive (its
   actuator state, or its control when it has none) is eliminated as the constraint torque
   that holds it there (:func:`prescribe_joint`). This equals a vehicle with its plane
   rigidly fixed at ``delta``: ``M_bb a_b = f_b(s, delta)`` (tested against a welded plane);
   no servo gain, lag or rate limit enters (A, B). The servo's own lag, and the plane's
   rotation rate (which adds an incidence ``delta_dot (x_plane - x_hinge) / U``), stay in
   the plant, as in the paper.
4. The remaining tangent state is changed to the coordinates
   ``[theta, w, q, z | u, v, p, r, phi, psi, north, east, other joints]`` with the
   Jacobian of ``Vehicle.marine_state()`` (which owns the NED/FRD conversions of
   ``auvsim.plant.frames``). The marine 4x4 block is (A, B); the coupling of the
   dropped states into the marine rows is measured and reported
   (:attr:`VehicleLinearization.coupling`), since dropping them is only right when it is
   small (surge: ~1e-3, lateral: 0 by symmetry).

Units: SI, radians. State ``x = [theta (rad), w (m/s), q (rad/s), z (m)]``, input delta (rad).
"""

from __future__ import annotations

import contextlib
import warnings
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import mujoco
import numpy as np
from scipy import linalg

from scipy import signal

from auvsim.plant.state import STATE_NAMES
from mpc.model import LinearModel

__all__ = [
    "continuous_from_discrete",
    "continuous_jacobians",
    "prescribe_joint",
    "change_coordinates",
    "VehicleLinearization",
    "linearize_vehicle",
    "linearize_at_state",
    "MARINE_STATE_NAMES",
    "ModelSummary",
    "summarize",
    "scale_eq13_to_speed",
    "entry_table",
]

MARINE_STATE_NAMES: tuple[str, ...] = STATE_NAMES  # auvsim.plant.state: the one order


def continuous_from_discrete(Ad: np.ndarray, Bd: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (A, B) whose ZOH discretisation at ``dt`` is (Ad, Bd).

    Uses the principal matrix logarithm of ``[[Ad, Bd], [0, I]]``, which is
    ``[[A, B], [0, 0]] * dt`` when no eigenvalue of ``A dt`` has an imaginary part beyond
    +-pi (true for physics steps far below the fastest period).

    Args:
        Ad: (n, n) discrete transition.
        Bd: (n, m) discrete input matrix.
        dt: sample time, s (> 0).

    Returns:
        (A (n, n) in 1/s, B (n, m)).

    Raises:
        ValueError: non-square Ad, mismatched Bd, non-positive dt, or a logarithm that is
            not real (an eigenvalue of Ad on the negative real axis).
    """
    Ad = np.asarray(Ad, dtype=float)
    Bd = np.asarray(Bd, dtype=float)
    if Ad.ndim != 2 or Ad.shape[0] != Ad.shape[1]:
        raise ValueError(f"Ad: expected a square matrix, got shape {Ad.shape}")
    n = Ad.shape[0]
    if Bd.ndim == 1:
        Bd = Bd.reshape(n, 1)
    if Bd.shape[0] != n:
        raise ValueError(f"Bd: expected {n} rows, got shape {Bd.shape}")
    if not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt: must be a finite positive time step in s, got {dt}")
    m = Bd.shape[1]
    aug = np.eye(n + m)
    aug[:n, :n] = Ad
    aug[:n, n:] = Bd
    L = linalg.logm(aug)
    if np.iscomplexobj(L):
        if np.max(np.abs(L.imag)) > 1e-8 * max(1.0, np.max(np.abs(L.real))):
            raise ValueError("Ad: the matrix logarithm is not real (an eigenvalue of Ad is on or "
                             "near the negative real axis; reduce dt)")
        L = L.real
    return L[:n, :n] / dt, L[:n, n:] / dt


def continuous_jacobians(m: mujoco.MjModel, d: mujoco.MjData, eps: float = 1e-7
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of the continuous dynamics at the current state.

    The state is ``s = [dqpos (nv, tangent space), qvel (nv), act (na)]`` as in
    ``mjd_transitionFD``; its rate is ``[qvel, qacc, act_dot]`` from ``mj_forward`` (which
    runs the passive-force callback and every other part of the model but no integrator).

    Args:
        m, d: the model and data at the linearisation point (``d`` is restored).
        eps: perturbation of each state / control, in its own unit.

    Returns:
        (A (2nv+na, 2nv+na) in 1/s, B (2nv+na, nu)).
    """
    nv, na, nu = m.nv, m.na, m.nu
    n = 2 * nv + na
    nstate = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    saved = np.empty(nstate)
    mujoco.mj_getState(m, d, saved, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    qpos0, qvel0, act0, ctrl0 = d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.ctrl.copy()

    def rate(ds: np.ndarray, du: np.ndarray) -> np.ndarray:
        qpos = qpos0.copy()
        mujoco.mj_integratePos(m, qpos, ds[:nv], 1.0)
        d.qpos[:] = qpos
        d.qvel[:] = qvel0 + ds[nv:2 * nv]
        d.act[:] = act0 + ds[2 * nv:]
        d.ctrl[:] = ctrl0 + du
        mujoco.mj_forward(m, d)
        return np.concatenate([d.qvel, d.qacc, d.act_dot])

    A = np.zeros((n, n))
    B = np.zeros((n, nu))
    try:
        for k in range(n):
            e = np.zeros(n)
            e[k] = eps
            A[:, k] = (rate(e, np.zeros(nu)) - rate(-e, np.zeros(nu))) / (2 * eps)
        for k in range(nu):
            e = np.zeros(nu)
            e[k] = eps
            B[:, k] = (rate(np.zeros(n), e) - rate(np.zeros(n), -e)) / (2 * eps)
    finally:
        mujoco.mj_setState(m, d, saved, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(m, d)
    return A, B


def prescribe_joint(A: np.ndarray, drive: np.ndarray, pos_index: int, vel_index: int,
                    drop: Sequence[int] = ()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hold one joint at a prescribed angle and eliminate the drive that holds it.

    For the continuous system ``ds/dt = A s + drive * a`` where ``a`` (the servo's drive:
    an actuator state or a control) acts only through the joint's generalised force, the
    joint is held at angle ``h`` with zero rate and acceleration:
    ``0 = A[vel] s + drive[vel] a`` fixes ``a``, and the other states obey
    ``ds_r/dt = A_r s_r + b_r h``.

    Args:
        A: (n, n) continuous state matrix.
        drive: (n,) column of the drive ``a`` (a column of A for an actuator state, or of B
            for a control).
        pos_index, vel_index: indices of the joint's position and velocity in s.
        drop: further indices to remove (e.g. the actuator state itself, whose own
            dynamics no longer matter).

    Returns:
        (A_r (k, k), b_r (k,), keep (k,) indices of s kept).

    Raises:
        ValueError: if the drive does not act on the joint's acceleration.
    """
    A = np.asarray(A, dtype=float)
    drive = np.asarray(drive, dtype=float).reshape(-1)
    n = A.shape[0]
    if A.shape != (n, n) or drive.shape != (n,):
        raise ValueError(f"drive: expected shape ({n},), got {drive.shape}")
    g = drive[vel_index]
    if abs(g) < 1e-12 * max(1.0, np.max(np.abs(drive))):
        raise ValueError("drive: it does not act on the joint acceleration (vel_index row is zero)")
    removed = {pos_index, vel_index, *drop}
    keep = np.array([i for i in range(n) if i not in removed], dtype=int)
    # a = -(A[vel, keep] s_keep + A[vel, pos] h) / g
    A_r = A[np.ix_(keep, keep)] - np.outer(drive[keep], A[vel_index, keep]) / g
    b_r = A[keep, pos_index] - drive[keep] * A[vel_index, pos_index] / g
    return A_r, b_r, keep


def change_coordinates(A: np.ndarray, b: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Express ``ds/dt = A s + b u`` in coordinates ``e = T s``: ``(T A T^-1, T b)``."""
    T = np.asarray(T, dtype=float)
    if T.shape != A.shape:
        raise ValueError(f"T: expected shape {A.shape}, got {T.shape}")
    cond = np.linalg.cond(T)
    if not np.isfinite(cond) or cond > 1e10:
        raise ValueError(f"T: the coordinate change is singular (condition number {cond:.3g})")
    return T @ A @ np.linalg.inv(T), T @ np.asarray(b, dtype=float)


@dataclass(frozen=True, eq=False)
class VehicleLinearization:
    """The vehicle's continuous linear model at trim in the paper's coordinates.

    Attributes:
        A: (4, 4) continuous state matrix for x = [theta, w, q, z], 1/s.
        B: (4, 1) input matrix for delta (rad, the plane angle itself, API sign).
        speed_mps: surge speed u at the trim point (relative to water), m/s.
        depth_m: trim depth, m (positive down).
        trim: the vehicle's Trim record (thrust_N, delta_rad, pitch_rad).
        dt: physics time step of the linearised transition, s.
        eps: finite-difference step of the Jacobians (state units).
        input_mode: how delta enters (see module docstring, step 4).
        coupling: largest effect of each dropped state on the marine rows, as
            ``max_i |A_e[i, j]| * scale_j / max_i |A_e[i, marine]| * scale_marine``:
            a dimensionless measure, ~0 when the dropped state decouples.
        trim_residual: (4,) marine-state derivative at the trim point from the full
            nonlinear model (should be ~0; large values mean a poor trim).
        extended_names: names of the coordinates of ``A_extended``.
        A_extended, B_extended: the full continuous model in the extended coordinates.
        variant: repr of the vehicle variant linearised.
    """

    A: np.ndarray
    B: np.ndarray
    speed_mps: float
    depth_m: float
    trim: Any
    dt: float
    eps: float
    input_mode: str
    coupling: Mapping[str, float]
    trim_residual: np.ndarray
    extended_names: tuple[str, ...]
    A_extended: np.ndarray = field(repr=False)
    B_extended: np.ndarray = field(repr=False)
    variant: str = ""
    method: str = "transition"

    def linear_model(self, outputs: Sequence[str] = ("z", "theta")):
        """The model as an :class:`mpc.model.LinearModel` (continuous)."""

        outputs = tuple(outputs)
        C = np.zeros((len(outputs), 4))
        for i, name in enumerate(outputs):
            if name not in MARINE_STATE_NAMES:
                raise ValueError(f"outputs: unknown state {name!r}, choose from {MARINE_STATE_NAMES}")
            C[i, MARINE_STATE_NAMES.index(name)] = 1.0
        return LinearModel(A=self.A, B=self.B, C=C, state_names=MARINE_STATE_NAMES,
                           input_names=("delta",), output_names=outputs)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly summary."""
        trim = self.trim
        trim_d = {k: float(getattr(trim, k)) for k in ("thrust_N", "delta_rad", "pitch_rad")
                  if hasattr(trim, k)}
        return {
            "A": self.A.tolist(), "B": self.B.reshape(-1).tolist(),
            "speed_mps": self.speed_mps, "depth_m": self.depth_m, "trim": trim_d,
            "dt": self.dt, "eps": self.eps, "method": self.method, "input_mode": self.input_mode,
            "coupling": dict(self.coupling), "trim_residual": self.trim_residual.tolist(),
            "variant": self.variant,
        }


# ---------------------------------------------------------------------------------------
# Vehicle-facing part
# ---------------------------------------------------------------------------------------


def _named_or_only(m: mujoco.MjModel, obj: mujoco.mjtObj, name: str | None, candidates: list[int],
                   option: str, kind: str, several: str) -> int:
    """The id of object ``name`` of ``m`` or, without a name, of the only candidate (``option``:
    the argument named in errors; ``several``: the message when there is not exactly one)."""
    if name is None:
        if len(candidates) != 1:
            raise ValueError(f"{option}: {several}")
        return candidates[0]
    oid = mujoco.mj_name2id(m, obj, name)
    if oid < 0:
        raise ValueError(f"{option}: no {kind} {name!r} in the model")
    return oid


def _plane_indices(m: mujoco.MjModel, joint_name: str | None, actuator_name: str | None):
    hinges = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    jid = _named_or_only(m, mujoco.mjtObj.mjOBJ_JOINT, joint_name, hinges, "joint_name", "joint",
                         f"the model has {len(hinges)} hinge joints; name the plane's")
    acts = [a for a in range(m.nu) if m.actuator_trnid[a, 0] == jid
            and m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT]
    aid = _named_or_only(m, mujoco.mjtObj.mjOBJ_ACTUATOR, actuator_name, acts, "actuator_name", "actuator",
                         f"{len(acts)} actuators drive joint {jid}; name the servo")
    return jid, aid


def _marine_vector(vehicle) -> np.ndarray:
    ms = vehicle.marine_state()
    return np.array([ms.theta, ms.w, ms.q, ms.z, ms.delta], dtype=float)


_EXTENDED_MARINE = ("theta", "w", "q", "z", "u", "v", "p", "r", "phi", "psi", "north", "east")


def _extended_vector(vehicle) -> np.ndarray:
    ms = vehicle.marine_state()
    return np.array([ms.theta, ms.w, ms.q, ms.z, ms.u, ms.v, ms.p, ms.r, ms.phi, ms.psi,
                     ms.position_ned_m[0], ms.position_ned_m[1]], dtype=float)


def _extended_coordinates(vehicle, eps: float = 1e-6) -> tuple[np.ndarray, list[str]]:
    """Jacobian T (2nv x 2nv) of the extended coordinates wrt the tangent state [dqpos, qvel].

    Rows 0..11: theta, w, q, z, u, v, p, r, phi, psi, north, east of
    ``vehicle.marine_state()`` (FRD / NED, converted by :mod:`auvsim.plant.frames` inside the
    vehicle), by central differences through ``mj_integratePos``; then every other joint's
    position and velocity as itself (the stern-plane hinge among them; it is removed later).
    """
    m, d = vehicle.model, vehicle.data
    nv = m.nv
    free = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    if len(free) != 1:
        raise ValueError(f"vehicle: expected exactly one free joint, found {len(free)}")
    fj = free[0]
    nstate = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    saved = np.empty(nstate)
    mujoco.mj_getState(m, d, saved, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    qpos0 = d.qpos.copy()
    qvel0 = d.qvel.copy()

    def coords(dx: np.ndarray) -> np.ndarray:
        qpos = qpos0.copy()
        mujoco.mj_integratePos(m, qpos, dx[:nv], 1.0)
        d.qpos[:] = qpos
        d.qvel[:] = qvel0 + dx[nv:]
        return _extended_vector(vehicle)

    n_ext = len(_EXTENDED_MARINE)
    rows = np.zeros((2 * nv, 2 * nv))
    names: list[str] = list(_EXTENDED_MARINE)
    try:
        for k in range(2 * nv):
            e = np.zeros(2 * nv)
            e[k] = eps
            rows[:n_ext, k] = (coords(e) - coords(-e)) / (2 * eps)
    finally:
        mujoco.mj_setState(m, d, saved, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(m, d)
    r = n_ext
    for j in range(m.njnt):
        if j == fj:
            continue
        adr = int(m.jnt_dofadr[j])
        nd = 3 if int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_BALL) else 1
        jn = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        for k in range(nd):
            rows[r, adr + k] = 1.0
            names.append(f"{jn}_pos{k}" if nd > 1 else f"{jn}_pos")
            r += 1
            rows[r, nv + adr + k] = 1.0
            names.append(f"{jn}_vel{k}" if nd > 1 else f"{jn}_vel")
            r += 1
    if r != 2 * nv:
        raise ValueError(f"vehicle: could not build {2 * nv} extended coordinates (built {r})")
    return rows, names


def linearize_vehicle(vehicle, speed_mps: float, depth_m: float, *, eps: float = 1e-7,
                      method: str = "continuous", plane_joint: str | None = None,
                      plane_actuator: str | None = None) -> VehicleLinearization:
    """Linearise the vehicle at its trim for level flight at ``speed_mps`` and ``depth_m``.

    Args:
        vehicle: an ``auvsim.plant.vehicle.Vehicle`` (its ``model``/``data`` are used; the
            vehicle is left reset at the trim point).
        speed_mps: surge speed U relative to the water, m/s (> 0).
        depth_m: depth of the reference point (the CB), m, positive down.
        eps: finite-difference step (state units) of the Jacobians.
        method: ``"continuous"`` (default): central differences of the continuous dynamics
            (``mj_forward``'s qacc and act_dot with the project's passive callback, see
            :func:`continuous_jacobians`) - exact continuous-time derivatives;
            ``"transition"``: ``mjd_transitionFD`` of one physics step mapped to continuous
            time by :func:`continuous_from_discrete`. The transition route converges to the
            continuous one at first order in dt (tested); at the default 5 ms step the
            implicitfast one-step map of the stiff hinge/servo loop is far from a matrix
            exponential, so its logarithm is off by tens of percent.
        plane_joint, plane_actuator: names of the stern-plane hinge and its servo; by
            default the model's only hinge and the only actuator driving it.

    Returns:
        A :class:`VehicleLinearization`.
    """
    if not np.isfinite(speed_mps) or speed_mps <= 0:
        raise ValueError(f"speed_mps: must be finite and positive, got {speed_mps}")
    if not np.isfinite(depth_m):
        raise ValueError(f"depth_m: must be finite, got {depth_m}")
    trim = vehicle.trim(speed_mps=speed_mps, depth_m=depth_m)
    vehicle.reset(depth_m=depth_m, speed_mps=speed_mps)
    lin = linearize_at_state(vehicle, eps=eps, method=method, plane_joint=plane_joint,
                             plane_actuator=plane_actuator, trim=trim)
    vehicle.reset(depth_m=depth_m, speed_mps=speed_mps)
    return lin


def linearize_at_state(vehicle, *, eps: float = 1e-7, method: str = "continuous",
                       plane_joint: str | None = None, plane_actuator: str | None = None,
                       trim=None) -> VehicleLinearization:
    """Linearise the vehicle about its current MuJoCo state (a "frozen" linearisation).

    Same procedure as :func:`linearize_vehicle`, without the reset to trim: use it for
    off-nominal operating points (e.g. a pitch offset set with ``Vehicle.set_state_frd``).
    At a point that is not an equilibrium the result is the Jacobian of the vector field
    there and ``trim_residual`` is the (non-zero) marine-state rate.

    Args:
        vehicle: the vehicle, with its state set.
        eps, method, plane_joint, plane_actuator: see :func:`linearize_vehicle`.
        trim: the Trim record to store (None when the point is not a trim).
    """
    if not (0 < eps < 1e-2):
        raise ValueError(f"eps: must be in (0, 1e-2), got {eps}")
    if method not in ("transition", "continuous"):
        raise ValueError(f"method: must be 'transition' or 'continuous', got {method!r}")
    # the project's added mass and buoyancy enter MuJoCo calls only inside vehicle.physics()
    physics = getattr(vehicle, "physics", None)
    with (physics() if physics is not None else contextlib.nullcontext()):
        return _linearize_here(vehicle, eps, method, plane_joint, plane_actuator, trim)


def _linearize_here(vehicle, eps: float, method: str, plane_joint: str | None,
                    plane_actuator: str | None, trim) -> VehicleLinearization:
    m, d = vehicle.model, vehicle.data
    mujoco.mj_forward(m, d)
    depth_m = float(vehicle.marine_state().z)
    jid, aid = _plane_indices(m, plane_joint, plane_actuator)
    nv, na, nu = m.nv, m.na, m.nu
    dt = float(m.opt.timestep)
    if method == "transition":
        n = 2 * nv + na
        Ad = np.zeros((n, n))
        Bd = np.zeros((n, nu))
        mujoco.mjd_transitionFD(m, d, eps, True, Ad, Bd, None, None)
        Ac, Bc = continuous_from_discrete(Ad, Bd, dt)
    else:
        Ac, Bc = continuous_jacobians(m, d, eps)

    hinge_dof = int(m.jnt_dofadr[jid])
    pos_i, vel_i = hinge_dof, nv + hinge_dof
    act_adr = int(m.actuator_actadr[aid])
    if act_adr >= 0 and m.actuator_actnum[aid] > 0:
        drive = Ac[:, 2 * nv + act_adr]
        drop = [2 * nv + int(m.actuator_actadr[a]) + k for a in range(nu)
                for k in range(int(m.actuator_actnum[a])) if m.actuator_actadr[a] >= 0]
        input_mode = "hinge angle prescribed; servo actuator state eliminated as constraint torque"
    else:
        drive = Bc[:, aid]
        drop = [2 * nv + k for k in range(na)]
        input_mode = "hinge angle prescribed; servo control eliminated as constraint torque"
    A_r, b_r, keep = prescribe_joint(Ac, drive, pos_i, vel_i, drop=drop)

    # extended coordinates on the kept tangent states (hinge removed)
    T_full, names_full = _extended_coordinates(vehicle, eps=eps)
    hinge_name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, jid) or f"joint{jid}"
    drop_names = {f"{hinge_name}_pos", f"{hinge_name}_vel"}
    rows_keep = [i for i, nm in enumerate(names_full) if nm not in drop_names]
    keep_tangent = [k for k in keep if k < 2 * nv]
    if len(keep_tangent) != len(keep):
        raise ValueError("vehicle: actuator states other than the servo's are not supported")
    T = T_full[np.ix_(rows_keep, keep_tangent)]
    ext_names = tuple(names_full[i] for i in rows_keep)
    # the hinge's own contribution to the marine coordinates (e.g. delta is not one) is zero
    A_e, b_e = change_coordinates(A_r, b_r, T)

    # the API's delta may differ in sign from the hinge angle: d(delta)/d(hinge)
    sgn = _delta_per_hinge(vehicle, jid, eps)
    b_e = b_e / sgn

    A4 = A_e[:4, :4].copy()
    B4 = b_e[:4].reshape(4, 1).copy()
    coupling = _coupling(A_e, ext_names)
    residual = _trim_residual(vehicle)
    ms = vehicle.marine_state()
    variant = repr(getattr(vehicle, "variant", ""))
    for arr in (A4, B4, A_e, b_e, residual):
        arr.setflags(write=False)
    return VehicleLinearization(
        A=A4, B=B4, speed_mps=float(ms.u), depth_m=float(depth_m), trim=trim, dt=dt, eps=eps,
        input_mode=input_mode, coupling=coupling, trim_residual=residual,
        extended_names=ext_names, A_extended=A_e, B_extended=b_e.reshape(-1, 1), variant=variant,
        method=method,
    )


def _delta_per_hinge(vehicle, jid: int, eps: float) -> float:
    """d(marine_state().delta) / d(hinge qpos) at the current state (+1 or -1 expected)."""
    m, d = vehicle.model, vehicle.data
    nstate = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    saved = np.empty(nstate)
    mujoco.mj_getState(m, d, saved, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    adr = int(m.jnt_qposadr[jid])
    q0 = d.qpos[adr]
    try:
        vals = []
        for s in (+1.0, -1.0):
            d.qpos[adr] = q0 + s * eps
            mujoco.mj_forward(m, d)
            vals.append(vehicle.marine_state().delta)
    finally:
        mujoco.mj_setState(m, d, saved, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(m, d)
    g = (vals[0] - vals[1]) / (2 * eps)
    if abs(abs(g) - 1.0) > 1e-4:
        raise ValueError(f"vehicle: marine_state().delta changes by {g} per rad of the hinge; "
                         "expected +-1 (delta must be the hinge angle)")
    return float(np.sign(g))


def _coupling(A_e: np.ndarray, names: Sequence[str]) -> dict[str, float]:
    """How strongly each dropped coordinate drives the marine rows, relative to the marine block.

    For dropped coordinate j: ``max_i |A_e[i, j]| / max_{i, k<4} |A_e[i, k]|`` over the
    dynamic marine rows i in {w, q} (rows theta, z are kinematic), per unit of state
    (velocities in m/s or rad/s, angles in rad, positions in m).
    """
    ref = float(np.max(np.abs(A_e[1:3, :4])))
    out = {}
    for j in range(4, A_e.shape[0]):
        out[names[j]] = float(np.max(np.abs(A_e[:4, j])) / ref)
    return out


def _trim_residual(vehicle) -> np.ndarray:
    """(4,) marine-state rate at the linearisation point, from one physics step."""
    m, d = vehicle.model, vehicle.data
    nstate = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    saved = np.empty(nstate)
    mujoco.mj_getState(m, d, saved, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    x0 = _marine_vector(vehicle)[:4]
    try:
        vehicle.step(1)
        mujoco.mj_forward(m, d)
        x1 = _marine_vector(vehicle)[:4]
    finally:
        mujoco.mj_setState(m, d, saved, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(m, d)
    return (x1 - x0) / m.opt.timestep


# ---------------------------------------------------------------------------------------
# Analysis of any (A, B) in the paper's coordinates (used by the comparison reports)
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ModelSummary:
    """Poles, zeros and steady-state gains of a marine (A, B).

    Attributes:
        poles: (4,) eigenvalues of A, 1/s (one is the depth integrator at 0).
        zeros_z: zeros of z/delta, 1/s.
        zeros_theta: zeros of theta/delta (of the (theta, w, q) block), 1/s.
        gain_z: high-frequency-free "gain" of z/delta: z/delta = gain_z * prod(s - zeros) /
            prod(s - poles).
        gain_theta: same for theta/delta.
        dc_theta_per_delta: steady pitch per plane angle (rad/rad) of the (theta, w, q) block.
        dc_w_per_delta: steady heave velocity per plane angle, (m/s)/rad.
        dc_climb_per_delta: steady depth rate dz/dt per plane angle, (m/s)/rad (the z
            integrator's input: -U theta + w).
        stable: all poles but the integrator in the open left half plane.
    """

    poles: np.ndarray
    zeros_z: np.ndarray
    zeros_theta: np.ndarray
    gain_z: float
    gain_theta: float
    dc_theta_per_delta: float
    dc_w_per_delta: float
    dc_climb_per_delta: float
    stable: bool

    def as_dict(self) -> dict[str, Any]:
        def cplx(a):
            return [[float(np.real(v)), float(np.imag(v))] for v in np.atleast_1d(a)]

        return {"poles": cplx(self.poles), "zeros_z": cplx(self.zeros_z),
                "zeros_theta": cplx(self.zeros_theta), "gain_z": self.gain_z,
                "gain_theta": self.gain_theta, "dc_theta_per_delta": self.dc_theta_per_delta,
                "dc_w_per_delta": self.dc_w_per_delta, "dc_climb_per_delta": self.dc_climb_per_delta,
                "stable": self.stable}


def summarize(A: np.ndarray, B: np.ndarray) -> ModelSummary:
    """Poles, zeros (scipy.signal.ss2zpk) and steady-state gains of a marine model.

    Args:
        A: (4, 4) state matrix for [theta, w, q, z], 1/s; B: (4,) or (4, 1) for delta.
    """

    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(4, 1)
    if A.shape != (4, 4):
        raise ValueError(f"A: expected shape (4, 4), got {A.shape}")
    poles = np.linalg.eigvals(A)
    out = {}
    for name, idx in (("z", 3), ("theta", 0)):
        # theta does not see z: use the (theta, w, q) block, so the depth integrator's pole
        # does not show up as a cancelling zero at the origin
        n = 4 if name == "z" else 3
        C = np.zeros((1, n))
        C[0, idx] = 1.0
        with warnings.catch_warnings():  # leading zeros of the numerator are stripped below
            warnings.simplefilter("ignore", signal.BadCoefficients)
            num, _den = signal.ss2tf(A[:n, :n], B[:n], C, np.zeros((1, 1)))
        num = np.real(num[0])
        tol = 1e-9 * max(np.max(np.abs(num)), 1e-300)
        first = int(np.argmax(np.abs(num) > tol))  # strip the structurally zero leading terms
        num = num[first:]
        out[name] = (np.sort_complex(np.roots(num)), float(num[0]))
    A3, B3 = A[:3, :3], B[:3, 0]
    try:
        x_ss = -np.linalg.solve(A3, B3)
        dc = (float(x_ss[0]), float(x_ss[1]), float(A[3, :3] @ x_ss + B[3, 0]))
    except np.linalg.LinAlgError:
        dc = (float("nan"),) * 3
    nonint = np.delete(poles, np.argmin(np.abs(poles)))
    return ModelSummary(poles=np.sort_complex(poles), zeros_z=out["z"][0], zeros_theta=out["theta"][0],
                        gain_z=out["z"][1], gain_theta=out["theta"][1], dc_theta_per_delta=dc[0],
                        dc_w_per_delta=dc[1], dc_climb_per_delta=dc[2],
                        stable=bool(np.all(np.real(nonint) < 0)))


def scale_eq13_to_speed(A: np.ndarray, B: np.ndarray, speed_mps: float,
                        ref_speed_mps: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 13 at another speed through the paper's eq. 5 structure.

    Eq. 5: rows w, q are ``[a_21 z_GB, a_22 U, a_23 U, 0]`` / ``[a_31 z_GB, a_32 U, a_33 U, 0]``,
    ``B = [0, b_1 U^2, b_2 U^2, 0]``, ``dz/dt = -U theta + w``; the a's and b's are speed
    independent. Returns (A (4, 4), B (4, 1)) at ``speed_mps``.
    """
    A = np.array(A, dtype=float)
    B = np.array(B, dtype=float).reshape(4, 1)
    r = float(speed_mps) / float(ref_speed_mps)
    if not np.isfinite(r) or r <= 0:
        raise ValueError(f"speed_mps: must be positive, got {speed_mps}")
    A[1:3, 1:3] *= r
    B[1:3] *= r * r
    A[3, 0] = -float(speed_mps)
    return A, B


def entry_table(models: Mapping[str, tuple[np.ndarray, np.ndarray]], reference: str
                ) -> list[dict[str, Any]]:
    """Entry-by-entry table of several marine models against ``reference``.

    Returns one row per entry of A (16) and B (4): ``{"entry", <model>: value, ...,
    "rel_<model>": (value - ref) / |ref|}`` (rel is None where the reference entry is 0).
    """
    if reference not in models:
        raise ValueError(f"reference: {reference!r} is not one of {list(models)}")
    names = MARINE_STATE_NAMES
    rows = []
    Aref, Bref = (np.asarray(x, dtype=float) for x in models[reference])
    Bref = Bref.reshape(4, 1)
    for mat in ("A", "B"):
        for i in range(4):
            for j in range(4 if mat == "A" else 1):
                row: dict[str, Any] = {"entry": f"{mat}[{names[i]},{names[j] if mat == 'A' else 'delta'}]"}
                ref = (Aref if mat == "A" else Bref)[i, j]
                for name, (A, B) in models.items():
                    val = float((np.asarray(A) if mat == "A" else np.asarray(B).reshape(4, 1))[i, j])
                    row[name] = val
                    if name != reference:
                        row[f"rel_{name}"] = None if ref == 0 else (val - ref) / abs(ref)
                rows.append(row)
    return rows
