"""DAQP backend: a dual active-set QP solver made for MPC (Arnström, Bemporad & Axehill,
IEEE TAC 67(8), 2022), the controller's default.

Set up once with (H, A); per step only the linear term and the bounds change
(``Model.update(f=, bupper=, blower=)``), and DAQP starts from the previous step's active
set (its warm start). On termination with exitflag 1 the answer solves the equality-
constrained QP of the final active set exactly (an LDL' factorisation), every inactive row
is satisfied to ``primal_tol`` and every active dual has the right sign to ``dual_tol``.
The tolerances below are tight enough that the controller's KKT check (mpc.kkt, 1e-9)
passes at rounding level on this problem class.
"""

from __future__ import annotations

from typing import Any

import daqp
import numpy as np

from ..types import KKT_TOL
from .base import Outcome, QPSolution

__all__ = ["DAQPBackend"]

# DAQP exit flags (daqp/include/constants.h): 1 optimal, 2 soft optimal, -1 infeasible,
# -2 cycling, -3 unbounded, -4 iteration limit, -5 non-convex, -6 overdetermined initial
# active set, -7 time limit.
_OPTIMAL = 1
_INFEASIBLE = -1
# Primal feasibility tolerance on each row (the rows are in the QP's own units: rad, rad
# per sample, output units, scaled slack); DAQP's default is 1e-6.
_PRIMAL_TOL = 1e-10
_DUAL_TOL = 1e-12
_SOLVED, _INFEASIBLE_OUT, _FAILED = Outcome.SOLVED, Outcome.INFEASIBLE, Outcome.FAILED


class DAQPBackend:
    """See the module docstring. Args: H (n, n), A (nc, n), config (for iteration limits)."""

    name = "daqp"
    kkt_tol = KKT_TOL

    def __init__(self, H: np.ndarray, A: np.ndarray, config=None) -> None:
        self._H = np.array(H, dtype=float, order="C")
        self._A = np.array(A, dtype=float, order="C")
        self._nc = self._A.shape[0]
        self._sense = np.zeros(self._nc, dtype=np.int32)
        self._model: daqp.Model | None = None

    def _setup(self, g: np.ndarray, l: np.ndarray, u: np.ndarray) -> Any:
        m = daqp.Model()
        flag, _ = m.setup(self._H.copy(), np.array(g, float), self._A.copy(),
                          np.array(u, float), np.array(l, float), self._sense.copy())
        if flag < 0:
            raise ValueError(f"backend 'daqp': setup failed (exitflag {flag}); the QP Hessian "
                             f"must be positive definite")
        m.settings = {"primal_tol": _PRIMAL_TOL, "dual_tol": _DUAL_TOL}
        self._model = m
        return m

    def reset(self) -> None:
        """Forget the warm start: the next solve starts from an empty active set."""
        self._model = None

    def solve(self, g: np.ndarray, l: np.ndarray, u: np.ndarray) -> QPSolution:
        m = self._model
        if m is None:
            m = self._setup(g, l, u)
        else:
            # The vectors only (update mask v | d): H's factor is kept, nothing is allocated;
            # positional (H, f, A, bupper, blower), the keyword parse costs more than the update.
            m.update(None, g, None, u, l)
        x, _, flag, info = m.solve()
        if flag == _OPTIMAL:
            return QPSolution(x, info["lam"], _SOLVED, 1, info["iterations"], info["solve_time"])
        self._model = None                  # never warm-start from a failed solve's active set
        return QPSolution(x, info["lam"], _INFEASIBLE_OUT if flag == _INFEASIBLE else _FAILED,
                          int(flag), int(info["iterations"]), float(info["solve_time"]))
