"""Small records shared by the controllers: the per-step result and the status enum."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

__all__ = ["QPStatus", "ControlStep", "KKT_TOL"]

#: KKT tolerance of an exact answer: every residual of :func:`mpc.kkt.kkt_residual`
#: (stationarity, primal violation, complementarity, each relative to the data's size) is
#: below it, or the step's status says what happened instead.
KKT_TOL = 1e-9


class QPStatus(enum.Enum):
    """Outcome of one controller step.

    SOLVED: the primary backend's answer, verified: KKT residual <= the backend's stated
        tolerance (``mpc.types.KKT_TOL`` for the exact backends ``daqp`` and ``dense``;
        with ``osqp`` only a polished SOLVED within ``KKT_OSQP`` counts).
    SOLVED_EXACT_FALLBACK: the primary backend fell short (OSQP not polished-SOLVED, an
        answer violating a hard bound by more than its own tolerance, or a KKT residual
        above tolerance; DAQP failing on a feasible QP) and the exact solver solved the same
        QP to KKT_TOL; its answer is used.
    UNCONSTRAINED: the analytic law (no QP).
    INFEASIBLE: the hard bounds admit no plan (certified by the exact solver); the
        controller held its last input. The only status that holds the plane.
    NUMERICAL: no solver, the exact ones included, produced an answer within tolerance
        on a QP not certified infeasible; the last input was held (never seen in tests).
    FALLBACK_HOLD: a controller outside the MPC (the PID) held its last input for a reason
        of its own (a non-finite measurement).
    """

    SOLVED = "solved"
    SOLVED_EXACT_FALLBACK = "solved_exact_fallback"
    UNCONSTRAINED = "unconstrained"
    INFEASIBLE = "infeasible"
    NUMERICAL = "numerical"
    FALLBACK_HOLD = "fallback_hold"

    @property
    def ok(self) -> bool:
        """Whether the applied input came from a solution (not a hold)."""
        return self in (QPStatus.SOLVED, QPStatus.SOLVED_EXACT_FALLBACK, QPStatus.UNCONSTRAINED)


@dataclass(frozen=True, slots=True)
class ControlStep:
    """What a controller did at one sample (see ARCHITECTURE.md). Arrays are private copies.

    The MPC controllers return a subclass with the same fields whose arrays are views of one
    private buffer per step, its plan computed on first read (mpc.controller); it compares,
    prints and pickles as a ControlStep.

    Attributes:
        u: (nu,) input to apply now, rad (stern-plane angle delta).
        du: (nu,) u - u_prev, rad per sample.
        epsilon: ECR slack of eq. 7-8 (0 when no soft bound had to be relaxed).
        status: QPStatus of this step.
        iterations: iterations of the solvers that ran (primary + fallback; 0 for the
            analytic law).
        solve_time_s: the solvers' own reported time, s.
        y_pred: (p, ny) predicted outputs y(k+1..k+p) for the applied plan.
        u_pred: (p, nu) planned inputs u(k..k+p-1).
        x_est: (nx,) plant-state estimate x[k|k] used.
        d_est: (nd,) disturbance-state estimate (input then output disturbances; empty with
            full-state feedback).
        innovation: (ny,) y_meas - C_a xa[k|k-1].
        held: True when the last input was held (status not ok).
        n_active: number of constraint rows at their bound (excluding eps >= 0).
        step_time_s: wall time of the whole step() call, s (Python + solver).
        solver_status: the primary backend's own raw code (OSQP ``status_val``, DAQP
            exitflag; 1 = solved for both; 0 for the analytic law and for a step answered
            by a certificate, mpc.controller steps 4a and 4a', with no solver call).
        polish_status: OSQP's ``status_polish`` (1 polished, 0 not run, -1 failed); 0 for
            the other backends.
        kkt_residual: the KKT residual of the answer used (see mpc.kkt), or NaN for a hold.
    """

    u: np.ndarray
    du: np.ndarray
    epsilon: float
    status: QPStatus
    iterations: int
    solve_time_s: float
    y_pred: np.ndarray
    u_pred: np.ndarray
    x_est: np.ndarray
    d_est: np.ndarray
    innovation: np.ndarray
    held: bool = False
    n_active: int = 0
    step_time_s: float = 0.0
    solver_status: int = 0
    polish_status: int = 0
    kkt_residual: float = 0.0
