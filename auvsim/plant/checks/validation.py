"""Vehicle validation against published references: depth-plane derivatives and step responses.

* :func:`depth_plane_derivatives`: the hydrodynamic derivatives of the simulated vehicle
  (Z_wdot, M_qdot, Z_qdot, M_wdot, Z_w, Z_q, M_w, M_q, Z_delta, M_delta), FRD at the CB, the
  project's delta sign (+ = nose-up moment), taken from MuJoCo itself: the mass matrix of a
  ``mj_forward`` inside ``Vehicle.physics()`` minus the rigid body's, and the continuous
  linearisation (``auvsim.plant.linearize``) multiplied back by that mass matrix, minus the
  rigid-body Coriolis terms (``m U`` in Z_q, ``-m x_G U`` in M_q).  Computed at level flight
  with w = q = delta = 0 at the given speed (not a trim: a positively buoyant vehicle's trim
  has an incidence), so they are the slope of the model's forces there.
* :func:`reference_derivatives`: the same quantities from a vehicle's ``reference.toml``
  (published coefficients, e.g. Prestero's tables for the REMUS 100: Z_w = Z_uw U,
  Z_delta = -Z_uu_delta_s U^2 in the project's sign, ...).
* :func:`derivative_table`: both side by side as :class:`DerivativeEntry` rows.
* :func:`plane_step_response`: a plane step from trim with the speed hold on, summarised.

Units SI, radians; derivatives in N, N m per (m/s), (rad/s), rad, (m/s^2), (rad/s^2).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from auvsim.plant import frames
from auvsim.plant.linearize import linearize_at_state
from scipy.integrate import solve_ivp
from scipy.optimize import root
from auvsim.plant.linearize import scale_eq13_to_speed
from mpc.model import PAPER_A, PAPER_B

__all__ = ["DEPTH_PLANE_DERIVATIVES", "DerivativeEntry", "StepResponse", "StepComparison",
           "reference_linear_model", "step_response_comparison", "depth_plane_derivatives",
           "reference_derivatives", "derivative_table", "plane_step_response"]

#: Names and units of the depth-plane derivatives, in report order.
DEPTH_PLANE_DERIVATIVES: dict[str, str] = {
    "Z_wdot": "kg", "M_qdot": "kg m^2", "Z_qdot": "kg m", "M_wdot": "kg m",
    "Z_w": "kg/s", "Z_q": "kg m/s", "M_w": "kg m/s", "M_q": "kg m^2/s",
    "Z_delta": "N/rad", "M_delta": "N m/rad",
}


@dataclass(frozen=True)
class DerivativeEntry:
    """One derivative: name, simulated value, reference value (None: no reference), unit,
    source of the reference."""

    name: str
    value: float
    reference: float | None
    unit: str
    source: str

    @property
    def relative_error(self) -> float | None:
        if self.reference is None or self.reference == 0.0:
            return None
        return (self.value - self.reference) / abs(self.reference)


def _mass_uwq(vehicle) -> tuple[np.ndarray, np.ndarray]:
    """(total, rigid) mass matrices of (u, w, q), FRD at the CB, at the current state."""
    m, d = vehicle.model, vehicle.data
    with vehicle.physics():
        mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    total = frames.mat6_mj_to_frd(M[:6, :6])
    idx = [0, 2, 4]
    rigid = vehicle.rigid_mass_frd
    return total[np.ix_(idx, idx)], rigid[np.ix_(idx, idx)]


def depth_plane_derivatives(vehicle, speed_mps: float, depth_m: float = 20.0) -> dict[str, float]:
    """The simulated vehicle's depth-plane derivatives at level flight, ``speed_mps`` (m/s
    through still water), w = q = 0, plane at 0, ``depth_m`` (m, + down); see module doc.
    Leaves the vehicle in that state."""
    U = float(speed_mps)
    vehicle.set_current([0.0, 0.0, 0.0])
    vehicle.set_state_frd(depth_m, 0.0, [U, 0.0, 0.0, 0.0, 0.0, 0.0], delta_rad=0.0)
    M3, Mrb = _mass_uwq(vehicle)
    lin = linearize_at_state(vehicle)
    names = list(lin.extended_names)
    rows = [names.index(n) for n in ("u", "w", "q")]
    cw, cq = names.index("w"), names.index("q")
    F = M3 @ lin.A_extended[rows, :]
    G = M3 @ lin.B_extended[rows, 0]
    added = M3 - Mrb
    m = float(Mrb[1, 1])
    m_xg = -float(Mrb[1, 2])  # M_RB[w, q] = -m x_G
    return {
        "Z_wdot": -float(added[1, 1]), "M_qdot": -float(added[2, 2]),
        "Z_qdot": -float(added[1, 2]), "M_wdot": -float(added[2, 1]),
        "Z_w": float(F[1, cw]), "Z_q": float(F[1, cq]) - m * U,
        "M_w": float(F[2, cw]), "M_q": float(F[2, cq]) + m_xg * U,
        "Z_delta": float(G[1]), "M_delta": float(G[2]),
    }


def reference_derivatives(folder: Path | str, speed_mps: float) -> dict[str, tuple[float, str]]:
    """Published derivatives of a vehicle at ``speed_mps`` from ``<folder>/reference.toml``:
    {name: (value, source)}; empty when the vehicle has no reference file.

    The file lists speed-independent coefficients (``Zwdot``, ``Mqdot``, ``Zqdot``,
    ``Mwdot``, ``Zuw``, ``Zuq``, ``Muw``, ``Muq``, ``Zuu_delta``, ``Muu_delta``, each
    ``{value, unit, source}``) in FRD with the reference's own fin-angle sign, and
    ``delta_sign``: +1 when its +delta gives a nose-up moment (the project's), -1 otherwise.
    """
    path = Path(folder) / "reference.toml"
    if not path.is_file():
        return {}
    data = tomllib.loads(path.read_text())
    c = data.get("coefficients", {})
    sign = float(data.get("delta_sign", 1.0))
    U = float(speed_mps)

    def get(k: str) -> tuple[float, str]:
        if k not in c:
            raise ValueError(f"{path}: missing key 'coefficients.{k}'")
        return float(c[k]["value"]), str(c[k]["source"])

    out: dict[str, tuple[float, str]] = {}
    for name, key in (("Z_wdot", "Zwdot"), ("M_qdot", "Mqdot"), ("Z_qdot", "Zqdot"), ("M_wdot", "Mwdot")):
        out[name] = get(key)
    for name, key in (("Z_w", "Zuw"), ("Z_q", "Zuq"), ("M_w", "Muw"), ("M_q", "Muq")):
        v, s = get(key)
        out[name] = (v * U, f"{s} x U")
    for name, key in (("Z_delta", "Zuu_delta"), ("M_delta", "Muu_delta")):
        v, s = get(key)
        out[name] = (sign * v * U * U, f"{s} x U^2" + (", sign turned to the project's delta" if sign < 0 else ""))
    return out


def derivative_table(vehicle, speed_mps: float, depth_m: float = 20.0) -> list[DerivativeEntry]:
    """The simulated derivatives beside the vehicle's published ones (reference None where
    the vehicle has none)."""
    sim = depth_plane_derivatives(vehicle, speed_mps, depth_m)
    ref = reference_derivatives(vehicle.scene_path.parent, speed_mps)
    rows = []
    for name, unit in DEPTH_PLANE_DERIVATIVES.items():
        r = ref.get(name)
        rows.append(DerivativeEntry(name=name, value=sim[name], reference=None if r is None else r[0],
                                    unit=unit, source="" if r is None else r[1]))
    return rows


@dataclass(frozen=True)
class StepResponse:
    """A plane step from trim with the speed hold on.

    t_s (n,), depth_m (n,), pitch_rad (n,), speed_mps (n,), delta_rad (n,): samples every
    control period from the step on; depth_change_m: final minus initial depth (m, + down);
    pitch_max_rad: largest |pitch - trim pitch|; speed_min_mps: lowest surge speed.
    """

    t_s: np.ndarray
    depth_m: np.ndarray
    pitch_rad: np.ndarray
    speed_mps: np.ndarray
    delta_rad: np.ndarray
    depth_change_m: float
    pitch_max_rad: float
    speed_min_mps: float


def plane_step_response(vehicle, speed_mps: float, step_rad: float, duration_s: float = 10.0,
                        depth_m: float = 30.0, period_s: float = 0.1) -> StepResponse:
    """From trim at ``speed_mps`` and ``depth_m``, command trim plane + ``step_rad`` for
    ``duration_s`` with the speed hold on (one update per ``period_s``); samples per period."""
    if not (duration_s > 0.0 and period_s > 0.0):
        raise ValueError("duration_s and period_s must be > 0")
    vehicle.set_current([0.0, 0.0, 0.0])
    vehicle.set_speed_hold(True)  # before reset: the hold's set point is then speed_mps
    vehicle.reset(depth_m=depth_m, speed_mps=speed_mps)
    tr = vehicle.trim(speed_mps, depth_m)
    n = max(1, int(round(period_s / vehicle.dt)))
    s0 = vehicle.marine_state()
    ts, zs, th, us, ds = [0.0], [s0.z], [s0.theta], [s0.u], [s0.delta]
    vehicle.set_plane_command(tr.delta_cmd_rad + step_rad)
    for _ in range(int(round(duration_s / (n * vehicle.dt)))):
        vehicle.step(n)
        s = vehicle.marine_state()
        ts.append(s.t - s0.t)
        zs.append(s.z)
        th.append(s.theta)
        us.append(s.u)
        ds.append(s.delta)
    z, p, u = np.array(zs), np.array(th), np.array(us)
    return StepResponse(t_s=np.array(ts), depth_m=z, pitch_rad=p, speed_mps=u, delta_rad=np.array(ds),
                        depth_change_m=float(z[-1] - z[0]),
                        pitch_max_rad=float(np.max(np.abs(p - tr.pitch_rad))),
                        speed_min_mps=float(np.min(u)))


@dataclass(frozen=True)
class StepComparison:
    """A plane step of the simulated vehicle beside a linear reference model's.

    simulated: the MuJoCo vehicle's response (:func:`plane_step_response`);
    reference_depth_change_m, reference_pitch_max_rad: the same step on the reference linear
    model (with the servo's first-order lag); reference_source: which model.
    """

    simulated: StepResponse
    reference_depth_change_m: float
    reference_pitch_max_rad: float
    reference_source: str

    def as_dict(self) -> dict[str, float | str]:
        """The ``step_response`` record of validation.json."""
        return {"depth_change_m": self.simulated.depth_change_m,
                "pitch_max_rad": self.simulated.pitch_max_rad,
                "speed_min_mps": self.simulated.speed_min_mps,
                "reference_depth_change_m": self.reference_depth_change_m,
                "reference_pitch_max_rad": self.reference_pitch_max_rad,
                "reference_source": self.reference_source}


def reference_linear_model(vehicle, speed_mps: float) -> tuple[np.ndarray, np.ndarray, str]:
    """(A (4, 4), B (4,), source) of the vehicle's reference depth-plane model at ``speed_mps``,
    state [theta, w, q, z]: from the published derivatives of ``reference.toml`` (with the
    vehicle's rigid body and restoring moment -z_G W) when the vehicle has one, else eq. 13
    (carried to the speed through eq. 5's structure)."""
    U = float(speed_mps)
    ref = reference_derivatives(vehicle.scene_path.parent, U)
    if not ref:

        A, B = scale_eq13_to_speed(np.array(PAPER_A), np.array(PAPER_B), U)
        return A, B.ravel(), "eq. 13" + ("" if abs(U - 5.0) < 1e-12 else " carried to U by eq. 5")
    r = {k: v[0] for k, v in ref.items()}
    idx = [0, 2, 4]
    Mrb = vehicle.rigid_mass_frd[np.ix_(idx, idx)]
    m, mzg, mxg = float(Mrb[1, 1]), float(Mrb[0, 2]), -float(Mrb[1, 2])
    M2 = np.array([[m - r["Z_wdot"], -mxg - r["Z_qdot"]], [-mxg - r["M_wdot"], float(Mrb[2, 2]) - r["M_qdot"]]])
    F = np.array([[0.0, r["Z_w"], r["Z_q"] + m * U],
                  [-mzg * float(np.linalg.norm(vehicle.model.opt.gravity)), r["M_w"], r["M_q"] - mxg * U]])
    G = np.array([r["Z_delta"], r["M_delta"]])
    Ainv = np.linalg.solve(M2, F)
    A = np.zeros((4, 4))
    A[0, 2] = 1.0
    A[1:3, 0:3] = Ainv
    A[3, 0], A[3, 1] = -U, 1.0
    B = np.zeros(4)
    B[1:3] = np.linalg.solve(M2, G)
    return A, B, "linear model of " + ref["Z_w"][1].split(" x ")[0].split(" (")[0]


def _published_depth_plane(vehicle, speed_mps: float):
    """Prestero-style depth-plane equations from ``reference.toml`` (his eq. 4.49, remus.m):
    ``rhs(s, thrust, delta)`` for s = [u, w, q, theta, z] (delta in the project's sign), or
    None when the vehicle's reference has no [nonlinear] table."""
    path = vehicle.scene_path.parent / "reference.toml"
    if not path.is_file():
        return None
    data = tomllib.loads(path.read_text())
    nl = data.get("nonlinear")
    if not nl:
        return None
    c = {k: float(v["value"]) for k, v in {**data["coefficients"], **nl}.items()}
    sign = float(data.get("delta_sign", 1.0))
    idx = [0, 2, 4]
    Mrb = vehicle.rigid_mass_frd[np.ix_(idx, idx)]
    m, zg, xg = float(Mrb[1, 1]), float(Mrb[0, 2]) / float(Mrb[1, 1]), -float(Mrb[1, 2]) / float(Mrb[1, 1])
    Iyy = float(Mrb[2, 2])
    W, B = vehicle.weight_N, vehicle.buoyancy_N
    M = np.array([[m - c["Xudot"], 0.0, m * zg], [0.0, m - c["Zwdot"], -m * xg - c["Zqdot"]],
                  [m * zg, -m * xg - c["Mwdot"], Iyy - c["Mqdot"]]])
    Minv = np.linalg.inv(M)

    def rhs(s: np.ndarray, thrust: float, delta: float) -> np.ndarray:
        u, w, q, th = s[0], s[1], s[2], s[3]
        ds = sign * delta
        X = (-(W - B) * math.sin(th) + c["Xuu"] * u * abs(u) + (c["Xwq"] - m) * w * q
             + (c["Xqq"] + m * xg) * q * q + thrust)
        Z = ((W - B) * math.cos(th) + c["Zww"] * w * abs(w) + c["Zqq"] * q * abs(q) + c["Zuw"] * u * w
             + (c["Zuq"] + m) * u * q + m * zg * q * q + c["Zuu_delta"] * u * u * ds)
        Mm = (-zg * W * math.sin(th) - xg * W * math.cos(th) + c["Mww"] * w * abs(w) + c["Mqq"] * q * abs(q)
              - m * zg * w * q + (c["Muq"] - m * xg) * u * q + c["Muw"] * u * w + c["Muu_delta"] * u * u * ds)
        acc = Minv @ np.array([X, Z, Mm])
        return np.array([acc[0], acc[1], acc[2], q, -u * math.sin(th) + w * math.cos(th)])

    return rhs


def step_response_comparison(vehicle, speed_mps: float, step_rad: float, duration_s: float = 10.0,
                             depth_m: float = 30.0) -> StepComparison:
    """The vehicle's plane step (speed hold on) beside the reference's, both with the
    vehicle's first-order servo lag from their own trims: Prestero's depth-plane equations
    with his published coefficients (constant thrust trimming his model) when the vehicle's
    ``reference.toml`` has them, else the linear reference model (:func:`reference_linear_model`)."""

    sim = plane_step_response(vehicle, speed_mps, step_rad, duration_s, depth_m)
    T = vehicle.servo_timeconst_s
    t_end = float(sim.t_s[-1])
    t_eval = np.clip(sim.t_s, 0.0, t_end)
    rhs = _published_depth_plane(vehicle, speed_mps)
    if rhs is not None:
        U = float(speed_mps)

        def resid(x: np.ndarray) -> np.ndarray:  # x = thrust, pitch, plane; level at U
            th = x[1]
            return rhs(np.array([U * math.cos(th), U * math.sin(th), 0.0, th, 0.0]), x[0], x[2])[[0, 1, 2, 4]][:3]

        tr = root(resid, np.array([0.0, 0.0, 0.0]), method="hybr", options={"xtol": 1e-13})
        thrust, th0, d0 = (float(v) for v in tr.x)

        def f(_t: float, s: np.ndarray) -> np.ndarray:
            return np.concatenate([rhs(s[:5], thrust, s[5]), [(d0 + step_rad - s[5]) / T]])

        s0 = np.array([U * math.cos(th0), U * math.sin(th0), 0.0, th0, 0.0, d0])
        sol = solve_ivp(f, (0.0, t_end), s0, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=t_eval)
        return StepComparison(simulated=sim, reference_depth_change_m=float(sol.y[4, -1]),
                              reference_pitch_max_rad=float(np.max(np.abs(sol.y[3] - th0))),
                              reference_source="Prestero's depth-plane equations, App. B coefficients")
    A, B, src = reference_linear_model(vehicle, speed_mps)

    def g(_t: float, s: np.ndarray) -> np.ndarray:
        x, d = s[:4], s[4]
        return np.concatenate([A @ x + B * d, [(step_rad - d) / T]])

    sol = solve_ivp(g, (0.0, t_end), np.zeros(5), method="DOP853", rtol=1e-10, atol=1e-12, t_eval=t_eval)
    return StepComparison(simulated=sim, reference_depth_change_m=float(sol.y[3, -1]),
                          reference_pitch_max_rad=float(np.max(np.abs(sol.y[0]))), reference_source=src)
