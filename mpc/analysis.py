"""Design review of an MPC, like the MPC Toolbox's ``review``.

``review(controller)`` checks, for an ``MPC`` or ``AnalyticMPC``:

* the poles of the *unconstrained* closed loop (plant model + estimator + control law), as
  discrete eigenvalues and as continuous equivalents ``log(z)/Ts``; stable iff all |z| < 1;
* the steady-state gain from a constant reference to the plant outputs (ny x ny), with the
  reference held over the horizon (computed from the closed loop, not assumed);
* the QP Hessian: smallest eigenvalue, condition number, positive definiteness;
* conflicting hard bounds: whether the hard constraints alone admit any move sequence at a
  given state (an LP feasibility problem, scipy.optimize.linprog), plus simpler checks
  (u_target outside hard input bounds, hard output bounds present).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from .config import MPCConfig
from .controller import AnalyticMPC, _Base
from .estimator import FullStateEstimator, KalmanEstimator
from .model import LinearModel
from .qp import build_condensed_qp

__all__ = ["MPCReview", "review", "closed_loop_matrices"]


@dataclass(frozen=True)
class MPCReview:
    """Result of :func:`review`. Arrays are read-only.

    Attributes:
        poles: (n,) discrete closed-loop eigenvalues (plant, estimator, u_prev states).
        poles_continuous: (n,) log(poles)/Ts, 1/s.
        max_pole_magnitude: spectral radius of the closed loop.
        stable: all |poles| < 1.
        slowest_time_constant_s: -1/max(Re(log(poles)/Ts)) (inf if not stable).
        dc_gain: (ny, ny) steady-state output per unit of constant reference (nan if unstable).
        hessian_min_eig, hessian_cond: of the QP Hessian (moves + slack).
        hessian_pd: hessian_min_eig > 0.
        hard_bounds_feasible: the hard constraints admit a plan at the checked state.
        conflicts: descriptions of conflicting hard bounds (empty when none).
        warnings: other findings worth a look.
    """

    poles: np.ndarray
    poles_continuous: np.ndarray
    max_pole_magnitude: float
    stable: bool
    slowest_time_constant_s: float
    dc_gain: np.ndarray
    hessian_min_eig: float
    hessian_cond: float
    hessian_pd: bool
    hard_bounds_feasible: bool
    conflicts: tuple[str, ...]
    warnings: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return self.stable and self.hessian_pd and self.hard_bounds_feasible and not self.conflicts


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


def closed_loop_matrices(ctrl: _Base) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unconstrained closed loop on the controller's own discrete model.

    State X = [x (nx); xa_prior (nxa); u_prev (nu)], input a constant reference r (ny,):
    X+ = Acl X + Bcl r, y = Ccl X. With full-state feedback xa_prior is carried but unused.
    Built from the controller's public parts: its estimator's matrices, its QP's parameter
    layout and :meth:`unconstrained_gain` (du = gain @ w).
    """
    m, est, qp = ctrl.model, ctrl.estimator, ctrl.qp
    nx, nu, ny, nxa = m.nx, m.nu, m.ny, ctrl.nxa
    n = nx + nxa + nu
    gain = ctrl.unconstrained_gain()                  # (nu, nw)
    # xa[k|k] = Xf X: the measured state, or the filter's correction with y = C x.
    Xf = np.zeros((nxa, n))
    if ctrl.config.estimator == "full_state":
        Xf[:, :nx] = np.eye(nx)
    else:
        assert isinstance(est, KalmanEstimator)
        Xf[:, nx:nx + nxa] = np.eye(nxa) - est.M @ est.Ca
        Xf[:, :nx] = est.M @ m.C
    # w = Wx X + Wr r (measured disturbance 0; the constant entry only shifts the slack).
    Wx = np.zeros((qp.nw, n))
    Wx[qp.w_x] = Xf
    Wx[qp.w_u, nx + nxa:] = np.eye(nu)
    Wr = np.zeros((qp.nw, ny))
    nr = qp.w_r.stop - qp.w_r.start
    Wr[qp.w_r] = np.kron(np.ones((nr // ny, 1)), np.eye(ny))
    # u = u_prev + gain w
    Ux = gain @ Wx
    Ux[:, nx + nxa:] += np.eye(nu)
    Ur = gain @ Wr
    Acl = np.zeros((n, n))
    Bcl = np.zeros((n, ny))
    Ad, Bd, _ = m.discrete
    Acl[:nx, :nx] = Ad
    Acl[:nx] += Bd @ Ux
    Bcl[:nx] = Bd @ Ur
    Acl[nx:nx + nxa] = est.Aa @ Xf + est.Ba @ Ux
    Bcl[nx:nx + nxa] = est.Ba @ Ur
    Acl[nx + nxa:] = Ux
    Bcl[nx + nxa:] = Ur
    Ccl = np.hstack([m.C, np.zeros((ny, nxa + nu))])
    return Acl, Bcl, Ccl


def _hard_feasible(ctrl: _Base, x0: np.ndarray | None, u_prev: np.ndarray | None) -> bool:
    qp = ctrl.qp
    hard = np.asarray(qp.hard_rows, bool)
    if not hard.any():
        return True
    w = np.zeros(qp.nw)
    w[qp.w_one] = 1.0
    if x0 is not None:
        w[qp.w_x.start: qp.w_x.start + ctrl.nx] = x0
    if u_prev is not None:
        w[qp.w_u] = u_prev
    _, l, u, _ = qp.bounds(w)
    A = qp.A[hard][:, : qp.n_moves]
    l, u = l[hard], u[hard]
    rows, rhs = [], []
    for i in range(A.shape[0]):
        if np.isfinite(u[i]):
            rows.append(A[i])
            rhs.append(u[i])
        if np.isfinite(l[i]):
            rows.append(-A[i])
            rhs.append(-l[i])
    if not rows:
        return True
    res = linprog(np.zeros(qp.n_moves), A_ub=np.array(rows), b_ub=np.array(rhs),
                  bounds=[(None, None)] * qp.n_moves, method="highs")
    return res.status == 0


def review(ctrl: "_Base | LinearModel", config: MPCConfig | None = None,
           x0: np.ndarray | None = None, u_prev: np.ndarray | None = None) -> MPCReview:
    """Review a controller, or a (model, config) pair that may not even build one.

    Hard-bound feasibility is checked at (x0 (nx,), u_prev (nu,)), default 0. When the
    QP Hessian is not positive definite (a controller cannot be built), the record says
    so, with NaN poles and gains.
    """
    if isinstance(ctrl, LinearModel):
        if config is None:
            raise ValueError("config: needed when reviewing a model")
        model = ctrl
        try:
            ctrl = AnalyticMPC(model, config)
        except ValueError as exc:
            if "Hessian" not in str(exc):
                raise
            return _review_singular(model, config, str(exc))
    loop = _closed_loop_review(ctrl)
    hmin, hcond = _hessian_spectrum(ctrl.qp.H)
    feasible = _hard_feasible(ctrl, x0, u_prev)
    conflicts = _conflicts(ctrl, feasible)
    warns = _warnings(ctrl, loop)
    return MPCReview(
        poles=_ro(loop.poles), poles_continuous=_ro(loop.poles_continuous), max_pole_magnitude=loop.rho,
        stable=loop.stable, slowest_time_constant_s=loop.slowest, dc_gain=_ro(loop.dc_gain), hessian_min_eig=hmin,
        hessian_cond=hcond, hessian_pd=hmin > 0, hard_bounds_feasible=feasible,
        conflicts=tuple(conflicts), warnings=tuple(warns),
    )


@dataclass(frozen=True)
class _LoopReview:
    """The unconstrained closed loop's poles (discrete and log(z)/Ts), spectral radius rho,
    stability, slowest time constant (s) and reference-to-output DC gain."""

    poles: np.ndarray
    poles_continuous: np.ndarray
    rho: float
    stable: bool
    slowest: float
    dc_gain: np.ndarray


def _closed_loop_review(ctrl: _Base) -> _LoopReview:
    """Poles, stability and DC gain of :func:`closed_loop_matrices` (NaN gain if unstable)."""
    Acl, Bcl, Ccl = closed_loop_matrices(ctrl)
    poles = np.linalg.eigvals(Acl)
    mags = np.abs(poles)
    rho = float(mags.max()) if mags.size else 0.0
    stable = rho < 1.0 - 1e-12
    with np.errstate(divide="ignore"):
        pc = np.log(poles.astype(complex)) / ctrl.Ts
    if not stable:
        return _LoopReview(poles, pc, rho, False, np.inf, np.full((ctrl.ny, ctrl.ny), np.nan))
    dc = Ccl @ np.linalg.solve(np.eye(Acl.shape[0]) - Acl, Bcl)
    return _LoopReview(poles, pc, rho, True, float(-1.0 / np.max(pc.real)), dc)


def _hessian_spectrum(H: np.ndarray) -> tuple[float, float]:
    """(smallest eigenvalue, condition number; inf unless positive definite) of H."""
    ev = np.linalg.eigvalsh(0.5 * (H + H.T))
    hmin = float(ev.min())
    return hmin, (float(ev.max() / hmin) if hmin > 0 else np.inf)


def _conflicts(ctrl: _Base, feasible: bool) -> list[str]:
    """Hard bounds that admit no plan, and an input target outside the hard input bounds."""
    cfg, nu = ctrl.config, ctrl.nu
    out = [] if feasible else ["the hard bounds admit no move sequence at the checked state "
                               "(conflicting hard input/rate/output bounds)"]
    ut = cfg.expand("u_target", nu)
    umin, umax = cfg.expand("u_min", nu), cfg.expand("u_max", nu)
    hard_lo = cfg.expand("u_min_ecr", nu) == 0
    hard_hi = cfg.expand("u_max_ecr", nu) == 0
    if np.any(hard_lo & (ut < umin)) or np.any(hard_hi & (ut > umax)):
        out.append("u_target lies outside the hard input bounds")
    return out


def _warnings(ctrl: _Base, loop: _LoopReview) -> list[str]:
    """Hard output bounds, a closed loop slower than 10 horizons, an unstable closed loop."""
    cfg, ny = ctrl.config, ctrl.ny
    out = []
    for b, e in (("y_min", "y_min_ecr"), ("y_max", "y_max_ecr")):
        if np.any(np.isfinite(cfg.expand(b, ny)) & (cfg.expand(e, ny) == 0)):
            out.append(f"{b}: hard output bound (ECR 0) may make the QP infeasible")
    if loop.stable and loop.slowest > 10 * cfg.p * cfg.Ts:
        out.append(f"slowest closed-loop time constant {loop.slowest:.1f} s is over 10x the "
                   f"prediction horizon ({cfg.p * cfg.Ts:.1f} s)")
    if not loop.stable:
        out.append(f"unconstrained closed loop unstable (spectral radius {loop.rho:.4f})")
    return out


def _review_singular(model: LinearModel, cfg: MPCConfig, why: str) -> MPCReview:
    m = model if model.Ts is not None and abs(model.Ts - cfg.Ts) < 1e-12 else model.discretize(cfg.Ts)
    est = FullStateEstimator(m) if cfg.estimator == "full_state" else KalmanEstimator.from_config(m, cfg)
    qp = build_condensed_qp(est.Aa, est.Ba, est.Bva, est.Ca, cfg)
    ev = np.linalg.eigvalsh(qp.H)
    nan = np.full(0, np.nan)
    return MPCReview(
        poles=_ro(nan), poles_continuous=_ro(nan), max_pole_magnitude=float("nan"),
        stable=False, slowest_time_constant_s=float("inf"),
        dc_gain=_ro(np.full((m.ny, m.ny), np.nan)), hessian_min_eig=float(ev[0]),
        hessian_cond=float("inf") if ev[0] <= 0 else float(ev[-1] / ev[0]),
        hessian_pd=False, hard_bounds_feasible=True,
        conflicts=("QP Hessian not positive definite: " + why,), warnings=(),
    )
