"""Linear state-space models for the controller, and the paper's eq. 13.

Notation (continuous time, SI units, NED world / FRD body):

    dx/dt = A x + B u + Bv v        x = [theta, w, q, z]   (rad, m/s, rad/s, m)
    y     = C x                     u = [delta]            (rad, stern-plane angle)
                                    v = measured disturbance (default: vertical water
                                        velocity, m/s positive down, entering dz/dt)

The discrete model is the zero-order-hold equivalent at sample time ``Ts`` computed by
``scipy.signal.cont2discrete`` (ZOH on both ``u`` and ``v``):

    x[k+1] = Ad x[k] + Bd u[k] + Bvd v[k],   y[k] = C x[k]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy.signal import cont2discrete

__all__ = ["LinearModel", "paper_model", "PAPER_STATE_NAMES", "PAPER_A", "PAPER_B"]

#: State order of eq. 13 (see ARCHITECTURE.md, "The marine state").
PAPER_STATE_NAMES: tuple[str, ...] = ("theta", "w", "q", "z")

#: eq. 13, exactly as printed: A (1/s; row z is dz/dt = -U theta + w with U = 5 m/s).
PAPER_A: tuple[tuple[float, ...], ...] = (
    (0.0, 0.0, 1.0, 0.0),
    (0.0175, -1.273, -3.559, 0.0),
    (-0.052, 1.273, -2.661, 0.0),
    (-5.0, 1.0, 0.0, 0.0),
)
#: eq. 13, exactly as printed: B (per rad of delta). B[2] > 0: positive delta pitches nose up.
PAPER_B: tuple[float, ...] = (0.0, 0.085, 21.79, 0.0)


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)  # always a private copy
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class LinearModel:
    """A continuous LTI model, optionally with its ZOH discretisation.

    Attributes:
        A: (nx, nx) continuous state matrix, 1/s.
        B: (nx, nu) continuous input matrix.
        C: (ny, nx) output matrix (usually rows of the identity selecting states).
        Bv: (nx, nv) measured-disturbance input matrix; (nx, 0) when there is none.
        state_names, input_names, output_names, disturbance_names: labels, in order.
        Ts: sample time in s of the discrete matrices, or None for a continuous-only model.
        Ad, Bd, Bvd: ZOH discrete matrices (None unless Ts is set).

    Build a discrete model with :meth:`discretize`; the arrays are read-only.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Bv: np.ndarray | None = None
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    disturbance_names: tuple[str, ...] = ()
    Ts: float | None = None
    Ad: np.ndarray | None = field(default=None, repr=False)
    Bd: np.ndarray | None = field(default=None, repr=False)
    Bvd: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        A, B, C, Bv = _checked_matrices(self.A, self.B, self.C, self.Bv)
        for name, arr in (("A", A), ("B", B), ("C", C), ("Bv", Bv)):
            object.__setattr__(self, name, arr)
        for attr, n, prefix in (("state_names", A.shape[0], "x"), ("input_names", B.shape[1], "u"),
                                ("output_names", C.shape[0], "y"), ("disturbance_names", Bv.shape[1], "v")):
            object.__setattr__(self, attr, _names(attr, getattr(self, attr), n, prefix))
        self._set_discretisation(A, B, Bv)

    def _set_discretisation(self, A: np.ndarray, B: np.ndarray, Bv: np.ndarray) -> None:
        """Ts checked; Ad, Bd, Bvd: the given ones (shaped as B, Bv) or the ZOH of (A, B, Bv)."""
        if self.Ts is None:
            if self.Ad is not None or self.Bd is not None or self.Bvd is not None:
                raise ValueError("Ad/Bd/Bvd: given without Ts")
            return
        Ts = float(self.Ts)
        if not np.isfinite(Ts) or Ts <= 0.0:
            raise ValueError(f"Ts: must be a finite positive sample time in s, got {self.Ts}")
        object.__setattr__(self, "Ts", Ts)
        if self.Ad is None or self.Bd is None or self.Bvd is None:
            Ad, Bd, Bvd = _zoh(A, B, Bv, Ts)
        else:
            Ad, Bd, Bvd = self.Ad, self.Bd, self.Bvd
        object.__setattr__(self, "Ad", _ro(Ad))
        object.__setattr__(self, "Bd", _ro(np.reshape(Bd, B.shape)))
        object.__setattr__(self, "Bvd", _ro(np.reshape(Bvd, Bv.shape)))

    # ---- sizes -------------------------------------------------------------------
    @property
    def nx(self) -> int:
        return self.A.shape[0]

    @property
    def nu(self) -> int:
        return self.B.shape[1]

    @property
    def ny(self) -> int:
        return self.C.shape[0]

    @property
    def nv(self) -> int:
        assert self.Bv is not None  # (nx, 0) from __post_init__ when there is none
        return self.Bv.shape[1]

    @property
    def is_discrete(self) -> bool:
        return self.Ts is not None

    @property
    def discrete(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Ad, Bd, Bvd) of a discrete model; ValueError for a continuous-only one."""
        if self.Ad is None or self.Bd is None or self.Bvd is None:
            raise ValueError("model: continuous-only (no Ts); call discretize(Ts) first")
        return self.Ad, self.Bd, self.Bvd

    def discretize(self, Ts: float) -> "LinearModel":
        """Return a copy carrying the ZOH discretisation at sample time ``Ts`` (s)."""
        return LinearModel(
            A=self.A, B=self.B, C=self.C, Bv=self.Bv,
            state_names=self.state_names, input_names=self.input_names,
            output_names=self.output_names, disturbance_names=self.disturbance_names,
            Ts=Ts,
        )

    def output_index(self, name: str) -> int:
        """Index of output ``name`` in y."""
        try:
            return self.output_names.index(name)
        except ValueError:
            raise KeyError(f"output {name!r} not in {self.output_names}") from None

    def __repr__(self) -> str:
        return (f"LinearModel(nx={self.nx}, nu={self.nu}, ny={self.ny}, nv={self.nv}, "
                f"outputs={self.output_names}, Ts={self.Ts})")


def _checked_matrices(A_in, B_in, C_in, Bv_in) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Read-only copies of (A, B, C, Bv) with their shapes and finiteness checked; a 1-D B
    or Bv is one column, a missing Bv is (nx, 0)."""
    A = _ro(A_in)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A: expected a square (nx, nx) matrix, got shape {A.shape}")
    nx = A.shape[0]
    B = _input_matrix("B", B_in, nx, "nu")
    C = _ro(np.atleast_2d(C_in))
    if C.shape[1] != nx:
        raise ValueError(f"C: expected shape (ny, {nx}), got {C.shape}")
    Bv = _ro(np.zeros((nx, 0))) if Bv_in is None else _input_matrix("Bv", Bv_in, nx, "nv")
    for name, arr in (("A", A), ("B", B), ("C", C), ("Bv", Bv)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: contains NaN or inf")
    return A, B, C, Bv


def _input_matrix(name: str, M, nx: int, columns: str) -> np.ndarray:
    """An (nx, n) input matrix (a 1-D one is a column), read-only."""
    out = _ro(np.reshape(M, (nx, -1)) if np.ndim(M) == 1 else M)
    if out.ndim != 2 or out.shape[0] != nx:
        raise ValueError(f"{name}: expected shape ({nx}, {columns}), got {out.shape}")
    return out


def _names(attr: str, given, n: int, prefix: str) -> tuple[str, ...]:
    """The n labels of ``attr``: the given ones, or prefix0..prefix(n-1) when none are given."""
    names = tuple(given) or tuple(f"{prefix}{i}" for i in range(n))
    if len(names) != n:
        raise ValueError(f"{attr}: expected {n} names, got {len(names)}")
    return names


def _zoh(A: np.ndarray, B: np.ndarray, Bv: np.ndarray, Ts: float):
    """ZOH of [B Bv] together via scipy (one matrix exponential)."""
    nx, nu = B.shape
    Ball = np.hstack([B, Bv])
    Ad, Bd_all, _, _, _ = cont2discrete((A, Ball, np.eye(nx), np.zeros((nx, Ball.shape[1]))),
                                        Ts, method="zoh")
    return Ad, Bd_all[:, :nu], Bd_all[:, nu:]


def paper_model(outputs: Sequence[str] = ("z", "theta"),
                measured_disturbance: bool = False,
                Bv: Sequence[float] | np.ndarray | None = None) -> LinearModel:
    """The paper's eq. 13, exactly as printed (U = 5 m/s), continuous time.

    Args:
        outputs: which states are measured outputs, in order, from
            ``("theta", "w", "q", "z")``. Default ``("z", "theta")``: depth (m, positive
            down) and pitch (rad, positive nose-up).
        measured_disturbance: add one measured disturbance input ``v``.
        Bv: (4,) column for v; default e_z, i.e. v is the vertical water velocity
            (m/s, positive down) entering ``dz/dt = -U theta + w + v``.

    Returns:
        A continuous :class:`LinearModel`; call ``.discretize(Ts)`` for the ZOH model.
    """
    outputs = tuple(outputs)
    if not outputs:
        raise ValueError("outputs: at least one output is needed")
    C = np.zeros((len(outputs), 4))
    for i, name in enumerate(outputs):
        if name not in PAPER_STATE_NAMES:
            raise ValueError(f"outputs: unknown state {name!r}, choose from {PAPER_STATE_NAMES}")
        C[i, PAPER_STATE_NAMES.index(name)] = 1.0
    if len(set(outputs)) != len(outputs):
        raise ValueError(f"outputs: duplicate names in {outputs}")
    if measured_disturbance:
        bv = np.array([0.0, 0.0, 0.0, 1.0]) if Bv is None else np.asarray(Bv, dtype=float)
        if bv.shape != (4,):
            raise ValueError(f"Bv: expected shape (4,), got {bv.shape}")
        Bv_m = bv.reshape(4, 1)
        dnames: tuple[str, ...] = ("v_water_down",)
    else:
        if Bv is not None:
            raise ValueError("Bv: given but measured_disturbance is False")
        Bv_m = None
        dnames = ()
    return LinearModel(
        A=np.array(PAPER_A), B=np.array(PAPER_B).reshape(4, 1), C=C, Bv=Bv_m,
        state_names=PAPER_STATE_NAMES, input_names=("delta",), output_names=outputs,
        disturbance_names=dnames,
    )
