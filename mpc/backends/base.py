"""The interface every QP backend implements, and the record of one solve."""

from __future__ import annotations

import enum
from typing import NamedTuple, Protocol

import numpy as np

__all__ = ["Outcome", "QPSolution", "QPBackend"]


class Outcome(enum.Enum):
    """What the solver claims about one QP (before the controller verifies it)."""

    SOLVED = "solved"          # an answer the solver calls optimal at its tolerance
    INFEASIBLE = "infeasible"  # the solver certifies that no z satisfies l <= A z <= u
    FAILED = "failed"          # anything else: iteration/time limit, not polished, numerics


class QPSolution(NamedTuple):
    """One solve (an immutable tuple: cheap to build on every controller step).

    Attributes:
        x: (n,) primal answer (meaningless unless outcome is SOLVED).
        y: (nc,) duals, OSQP's sign convention (H x + g + A' y = 0, y > 0 at an upper bound).
        outcome: Outcome.
        code: the solver's raw status (OSQP status_val, DAQP exitflag, 1 / -1 for dense).
        iterations: solver iterations (0 when the solver reports none).
        solve_time_s: the solver's own reported time, s (wall time around it for dense).
        polish: OSQP's status_polish (1 polished, 0 not run, -1 failed); 0 otherwise.
    """

    x: np.ndarray
    y: np.ndarray
    outcome: Outcome
    code: int
    iterations: int
    solve_time_s: float
    polish: int = 0


class QPBackend(Protocol):
    """min 1/2 z'Hz + g'z s.t. l <= Az <= u for fixed (H, A), see mpc.backends."""

    name: str
    #: KKT residual (mpc.kkt) below which this backend's SOLVED answer is accepted.
    kkt_tol: float

    def solve(self, g: np.ndarray, l: np.ndarray, u: np.ndarray) -> QPSolution: ...

    def reset(self) -> None: ...
