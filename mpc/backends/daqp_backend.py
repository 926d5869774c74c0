"""DAQP backend: a dual active-set QP solver made for MPC (Arnström, Bemporad & Axehill,
IEEE TAC 67(8), 2022), the controller's default.

Set up once with (H, A) when the backend is made or reset, outside any step (a step that set
up took 235-294 us in benchmarks/bench_mpc.py on a slow machine, against about 20 us for a
warm update and solve there); per step only the linear term and the bounds change
(``Model.update(f=, bupper=, blower=)``), and DAQP starts from the previous step's active
set (its warm start). A model set up with zero linear term and no bounds, then updated,
solves bit for bit as one set up with the step's own vectors.
This class is the daqp backend of the Python step (``step_core="python"``, the reference) and
sets the model up; the compiled step (mpc/_stepcore.c) runs the same release's C code on a
workspace set up the same way (the same H, A, vectors and the settings below), without this
wrapper: on the benchmark's solver steps the package's update and solve calls had cost
45-60 us against DAQP's own 2-10 us.
On termination with exitflag 1 the answer solves the equality-constrained QP of the final
active set exactly (an LDL' factorisation), every inactive row is satisfied to
``primal_tol`` and every active dual has the right sign to ``dual_tol``. The tolerances
below are tight enough that the controller's KKT check (mpc.kkt, 1e-9) passes at rounding
level on this problem class.
"""

from __future__ import annotations

from typing import Any

import daqp
import numpy as np

from ..qp import QP_INF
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
PRIMAL_TOL = 1e-10
DUAL_TOL = 1e-12
# DAQP's iteration limit (its default, DAQP_DEFAULT_ITER_LIMIT in constants.h); a class
# attribute of DAQPBackend, so that a test can make DAQP stop short (exit flag -4).
ITER_LIMIT = 10000
_SOLVED, _INFEASIBLE_OUT, _FAILED = Outcome.SOLVED, Outcome.INFEASIBLE, Outcome.FAILED


class DAQPBackend:
    """See the module docstring. Args: H (n, n), A (nc, n), config (for iteration limits)."""

    name = "daqp"
    kkt_tol = KKT_TOL
    # DAQP's settings, also those mpc/_stepcore.c's DAQP is set up with
    primal_tol, dual_tol, iter_limit = PRIMAL_TOL, DUAL_TOL, ITER_LIMIT

    def __init__(self, H: np.ndarray, A: np.ndarray, config=None) -> None:
        self._H = np.array(H, dtype=float, order="C")
        self._A = np.array(A, dtype=float, order="C")
        self._nc = self._A.shape[0]
        self._sense = np.zeros(self._nc, dtype=np.int32)
        self._model: Any = self._new_model()

    def _new_model(self) -> Any:
        """A DAQP model of (H, A) with an empty active set (zero linear term, no bounds: the
        step's vectors come by update)."""
        m = daqp.Model()
        n = self._H.shape[0]
        flag, _ = m.setup(self._H.copy(), np.zeros(n), self._A.copy(), np.full(self._nc, QP_INF),
                          np.full(self._nc, -QP_INF), self._sense.copy())
        if flag < 0:
            raise ValueError(f"backend 'daqp': setup failed (exitflag {flag}); the QP Hessian "
                             f"must be positive definite")
        m.settings = {"primal_tol": self.primal_tol, "dual_tol": self.dual_tol, "iter_limit": self.iter_limit}
        return m

    def reset(self) -> None:
        """Forget the warm start: a new model, so the next solve starts from an empty active set."""
        self._model = self._new_model()

    def solve(self, g: np.ndarray, l: np.ndarray, u: np.ndarray) -> QPSolution:
        m = self._model
        # The vectors only (update mask v | d): H's factor is kept, nothing is allocated;
        # positional (H, f, A, bupper, blower), the keyword parse costs more than the update.
        m.update(None, g, None, u, l)
        x, _, flag, info = m.solve()
        if flag == _OPTIMAL:
            return QPSolution(x, info["lam"], _SOLVED, 1, info["iterations"], info["solve_time"])
        self._model = self._new_model()     # never warm-start from a failed solve's active set
        return QPSolution(x, info["lam"], _INFEASIBLE_OUT if flag == _INFEASIBLE else _FAILED,
                          int(flag), int(info["iterations"]), float(info["solve_time"]))
