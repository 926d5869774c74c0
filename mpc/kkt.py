"""KKT residual of a QP answer: what "solved" means for every backend.

For   min 1/2 z' H z + g' z   s.t.   l <= A z <= u     (H positive definite)

a pair (z, y) is optimal iff (y in OSQP's sign convention: y_i > 0 pushes row i down from
its upper bound u_i, y_i < 0 up from its lower bound l_i)

    stationarity     H z + g + A' y = 0
    primal           l <= A z <= u
    complementarity  y_i+ (u_i - a_i z) = 0,  y_i- (a_i z - l_i) = 0,  and y_i+ = 0 where
                     u_i is none (>= 1e20), y_i- = 0 where l_i is none (dual feasibility)

The residual is the largest of three, with v = (A z - u, l - A z) (both <= 0 when
feasible) and the cost scale c = 1 + ||g||_2:

    r_stat = ||H z + g + A' y||_2 / c                 (relative to the linear term)
    r_prim = max(0, max v)                            (absolute, in each row's own units:
                                                       rad, rad per sample, output units,
                                                       scaled slack)
    r_comp = (y+ . (u - A z) + y- . (A z - l)) / c    (a cost, relative like r_stat)

r_comp sums non-negative terms when z is feasible, so it is 0 exactly when every dual sits
on its own active side, and a dual of the wrong sign (y+ on a row whose u is none) gives a
residual of order 1e30. "None" bounds must be passed as +-1e30 (the solvers' infinity,
mpc.qp.QP_INF), never inf.

:class:`KKTCheck` computes it for the controller's QPs, whose vectors are linear in the
parameter vector w (``g = Kg w``, ``l = Kl w``, ``u = Ku w``, mpc.qp): with s = [y; w; z]
stacked in one buffer, a single map

    [ A'  Kg   H ]   [y]   [H z + g + A' y]
    [ 0  -Ku   A ] @ [w] = [A z - u       ]      (= M s)
    [ 0   Kl  -A ]   [z]   [l - A z       ]

gives the stationarity residual and both primal violations (two mat-vecs in the code: the
lower rows skip the y columns, which are zero there, and leave out the sides whose bound is
none, which cannot be violated); complementarity is summed over the rows with a nonzero
dual only (the active set, a few rows), so the whole check is a handful of numpy calls on
every controller step.
"""

from __future__ import annotations

import math

import numpy as np

from .qp import QP_INF

__all__ = ["KKTCheck"]

_hypot = math.hypot
_NONE = QP_INF * 1e-10        # a bound at or beyond it is "none" (QP_INF, far above any bound, less rounding)


class KKTCheck:
    """The KKT residual (module docstring) for QPs whose (g, l, u) are K-maps of w.

    Args:
        H: (n, n) Hessian. A: (nc, n) constraint matrix.
        Kg, Kl, Ku: (n, nw), (nc, nw), (nc, nw) maps from w to g, l and u.
        gap, tail: entries of the caller's buffer between y and w, and after z, that the
            check ignores (zero columns; the controller keeps its innovation and applied
            input there), default 0.

    The caller keeps s = [y (nc); (gap); w (nw); z (n); (tail)] in one buffer (``layout``
    gives the y, w and z slices).
    """

    def __init__(self, H: np.ndarray, A: np.ndarray, Kg: np.ndarray, Kl: np.ndarray,
                 Ku: np.ndarray, gap: int = 0, tail: int = 0) -> None:
        n, nc, nw = H.shape[0], A.shape[0], Kg.shape[1]
        Ms = np.zeros((n, nc + gap + nw + n + tail))
        Ms[:, :nc] = A.T
        Ms[:, nc + gap:nc + gap + nw] = Kg
        Ms[:, nc + gap + nw:nc + gap + nw + n] = H
        Mp = np.zeros((2 * nc, gap + nw + n + tail))
        Mp[:, gap:gap + nw + n] = np.block([[-Ku, A], [Kl, -A]])
        self._Ms = np.ascontiguousarray(Ms)                 # s      -> H z + g + A' y
        self._Mp = np.ascontiguousarray(Mp)                 # s[nc:] -> [A z - u; l - A z]
        # The sides with a bound: a "none" side (+-QP_INF in its K row) can never be violated
        # (a - 1e30 < 0), so the step's primal map leaves it out; a dual on it is looked up
        # in the full map (a wrong-sign dual: a residual of order 1e30).
        bounded = np.abs(np.vstack([Ku, Kl])).max(axis=1, initial=0.0) < _NONE
        keep = np.flatnonzero(bounded)
        self._Mpb = np.ascontiguousarray(Mp[keep])          # s[nc:] -> the bounded sides of Mp
        pos = np.full(2 * nc, -1)
        pos[keep] = np.arange(keep.size)
        self._pos: list[int] = pos.tolist()                 # side -> its row of _Mpb, or -1
        self._stat, self._prim = self._Ms.dot, self._Mpb.dot  # bound ndarray.dot(x, out): cheaper calls
        self._r = np.empty(n)
        self._v = np.empty(keep.size)
        self._v_argmax, self._v_item = self._v.argmax, self._v.item   # max as v[argmax]: cheaper than reduce
        self._n, self._nc = n, nc
        w0 = nc + gap
        self.layout = (slice(0, nc), slice(w0, w0 + nw), slice(w0 + nw, w0 + nw + n))

    @property
    def maps(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int]]:
        """(Ms, Mp, Mpb, pos): s -> H z + g + A' y; s[nc:] -> [A z - u; l - A z] (all sides)
        and its bounded sides alone; side i -> its row of Mpb or -1 (the compiled twin of
        :meth:`residual`, mpc/_stepcore.c, reads these)."""
        return self._Ms, self._Mp, self._Mpb, list(self._pos)

    def residual(self, s: np.ndarray, g: np.ndarray) -> tuple[float, np.ndarray]:
        """(max(r_stat, r_prim, r_comp), indices of the rows with a nonzero dual) for the
        stacked s (see the class docstring); ``g`` (n,) is the QP's linear term (for the
        cost scale). Two mat-vecs into preallocated buffers, the rest on the active rows."""
        nc = self._nc
        r, v = self._r, self._v
        self._stat(s, r)                          # H z + g + A' y
        self._prim(s[nc:], v)                     # [A z - u; l - A z] on the bounded sides, <= 0
        c = 1.0 + _hypot(*g.tolist())            # 2-norms of the few entries: no numpy call
        stat = _hypot(*r.tolist()) / c
        prim = self._v_item(self._v_argmax()) if v.size else 0.0   # max(v) (a NaN is the max)
        y = s[:nc]
        active = y.nonzero()[0]
        comp = 0.0
        pos = self._pos
        for i in active.tolist():                 # y+ (u - A z) + y- (A z - l), active rows only
            yi = float(y[i])
            side = i if yi > 0.0 else nc + i      # the side the dual pushes from
            j = pos[side]
            vi = float(v[j]) if j >= 0 else float(self._Mp[side] @ s[nc:])
            comp += -yi * vi if yi > 0.0 else yi * vi
        res_max = max(stat, prim, abs(comp) / c)
        return (res_max if res_max == res_max else math.nan), active
