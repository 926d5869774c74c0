"""A bounded least-squares fit of physical parameters, scale free in the unit box.

Each parameter is mapped linearly from its plausible range [lower, upper] to [0, 1]; the
residuals (model - target) / scale are minimised with ``scipy.optimize.least_squares`` from
several starts (the first given, the others uniform in the box from a seeded generator);
the best is kept and parameters that end on a bound are reported as such.  Used by
:func:`auvsim.plant.calibration.eq13_fit.calibrate`; nothing here knows about vehicles.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
from scipy import optimize

__all__ = ["FitParameter", "FitResult", "fit_least_squares"]


@dataclass(frozen=True)
class FitParameter:
    """One fitted physical parameter with its plausible range.

    Attributes:
        name: parameter name (a field of the design dataclass being fitted).
        lower, upper: plausible bounds in SI units (the justification lives in ``why``).
        unit: unit string for reports.
        why: one-line justification of the bounds (source or physical argument).
    """

    name: str
    lower: float
    upper: float
    unit: str
    why: str

    def __post_init__(self) -> None:
        if not (np.isfinite(self.lower) and np.isfinite(self.upper) and self.lower < self.upper):
            raise ValueError(f"{self.name}: bounds must be finite with lower < upper, "
                             f"got [{self.lower}, {self.upper}]")


@dataclass(frozen=True, eq=False)
class FitResult:
    """Outcome of :func:`fit_least_squares`.

    Attributes:
        values: fitted value per parameter name, SI units.
        at_bound: per parameter, "lower", "upper" or "" (interior), with a relative
            tolerance of 1e-3 of the range.
        entries_fit: (8,) model entries at the optimum (:data:`ENTRY_NAMES` order).
        entries_target: (8,) target entries.
        residuals: (8,) normalised residuals (model - target) / scale.
        scales: (8,) the normalisation used per entry.
        cost: 0.5 * sum(residuals**2) (before any robust loss).
        success, message, nfev: from scipy.optimize.least_squares.
        starts: number of multi-start runs; the best is kept.
    """

    values: Mapping[str, float]
    at_bound: Mapping[str, str]
    entries_fit: np.ndarray
    entries_target: np.ndarray
    residuals: np.ndarray
    scales: np.ndarray
    cost: float
    success: bool
    message: str
    nfev: int
    starts: int


def _checked_weights(target: np.ndarray, scales: np.ndarray, weights: np.ndarray | None,
                     params: Sequence[FitParameter]) -> np.ndarray:
    """The (n,) residual weights (ones by default), after checking the shapes and signs of
    ``target``, ``scales``, ``weights`` and that ``params`` is not empty."""
    if target.shape != scales.shape:
        raise ValueError(f"scales: shape {scales.shape} does not match target {target.shape}")
    if np.any(scales <= 0):
        raise ValueError("scales: must be positive")
    w = np.ones_like(target) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != target.shape or np.any(w < 0):
        raise ValueError("weights: must be non-negative with the shape of target")
    if not params:
        raise ValueError("params: at least one parameter is needed")
    return w


@dataclass(frozen=True)
class _UnitBox:
    """The parameters' box [lower, upper] mapped linearly to [0, 1]."""

    names: tuple[str, ...]
    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def of(cls, params: Sequence[FitParameter]) -> "_UnitBox":
        return cls(tuple(p.name for p in params), np.array([p.lower for p in params]),
                   np.array([p.upper for p in params]))

    def to_values(self, u: np.ndarray) -> dict[str, float]:
        """Physical values (SI) of the unit-box point ``u`` (clipped to the box)."""
        return {n: float(v) for n, v in zip(self.names, self.lo + np.clip(u, 0.0, 1.0) * (self.hi - self.lo),
                                            strict=False)}

    def to_unit(self, x0: Mapping[str, float]) -> np.ndarray:
        """The unit-box point of the physical values ``x0`` (every parameter named)."""
        missing = [n for n in self.names if n not in x0]
        if missing:
            raise ValueError(f"x0: missing parameters {missing}")
        return np.array([(x0[n] - a) / (b - a) for n, a, b in zip(self.names, self.lo, self.hi, strict=False)])

    def starts(self, x0: Mapping[str, float] | None, n_starts: int, seed: int) -> list[np.ndarray]:
        """The multi-start points: ``x0`` (kept 1e-3 inside the box) or the centre, then
        ``n_starts - 1`` uniform draws in [0.02, 0.98] from ``default_rng(seed)``."""
        rng = np.random.default_rng(seed)
        first = np.full(len(self.names), 0.5) if x0 is None else np.clip(self.to_unit(x0), 1e-3, 1 - 1e-3)
        return [first] + [rng.uniform(0.02, 0.98, len(self.names)) for _ in range(max(0, n_starts - 1))]

    def at_bound(self, u: np.ndarray) -> dict[str, str]:
        """Per parameter, "lower" / "upper" when ``u`` ends within 1e-3 of the range of a
        bound, else ""."""
        return {n: "lower" if x <= 1e-3 else ("upper" if x >= 1 - 1e-3 else "")
                for n, x in zip(self.names, u, strict=False)}


def _residuals(model_entries, box: _UnitBox, target: np.ndarray, scales: np.ndarray,
               w: np.ndarray):
    """The residual function of the unit-box point: ``w (e - target) / scales``, or 1e3 in
    every entry for a parameter set that makes no vehicle (ValueError, LinAlgError) or gives
    entries of the wrong shape or not finite."""
    def resid(u: np.ndarray) -> np.ndarray:
        try:
            e = np.asarray(model_entries(box.to_values(u)), dtype=float)
        except (ValueError, np.linalg.LinAlgError):
            return np.full_like(target, 1e3)
        if e.shape != target.shape or not np.all(np.isfinite(e)):
            return np.full_like(target, 1e3)
        return w * (e - target) / scales
    return resid


def _best_of_starts(resid, starts: Sequence[np.ndarray], loss: str) -> tuple[float, Any]:
    """(cost, solution) of the start whose bounded least-squares solution has the lowest
    0.5 * sum(resid**2) (the first of equal costs)."""
    best: tuple[float, Any] | None = None
    for u0 in starts:
        sol = optimize.least_squares(resid, u0, bounds=(0.0, 1.0), loss=loss, x_scale=1.0,
                                     xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=4000)
        c = 0.5 * float(np.sum(resid(sol.x) ** 2))
        if best is None or c < best[0]:
            best = (c, sol)
    assert best is not None  # starts holds x0 (or the centre) at least
    return best


def fit_least_squares(model_entries, params: Sequence[FitParameter], target: np.ndarray,
                      scales: np.ndarray, x0: Mapping[str, float] | None = None,
                      weights: np.ndarray | None = None, n_starts: int = 8,
                      seed: int = 0, loss: str = "linear") -> FitResult:
    """Bounded least squares of normalised entries over physical parameters.

    The fit works in the unit box: each parameter is mapped linearly from [lower, upper]
    to [0, 1] so that the solver's steps and tolerances are scale free.

    Args:
        model_entries: callable ``dict[name -> value] -> (8,) entries`` (raise ValueError
            for a parameter set that does not make a vehicle; it is scored as a large residual).
        params: the fitted parameters and their bounds.
        target: (n,) target entries.
        scales: (n,) normalisation of each residual (> 0).
        x0: optional starting values (interior of the bounds); otherwise the box centre.
        weights: optional (n,) extra weights of the normalised residuals.
        n_starts: number of starts (the first is x0 / the centre, the others uniformly
            random in the box from ``numpy.random.default_rng(seed)``).
        seed: seed of the multi-start draws.
        loss: scipy least_squares loss ("linear", "soft_l1", ...).

    Returns:
        A :class:`FitResult` for the best start.
    """
    target = np.asarray(target, dtype=float)
    scales = np.asarray(scales, dtype=float)
    w = _checked_weights(target, scales, weights, params)
    box = _UnitBox.of(params)
    resid = _residuals(model_entries, box, target, scales, w)
    starts = box.starts(x0, n_starts, seed)
    cost, sol = _best_of_starts(resid, starts, loss)
    values = box.to_values(sol.x)
    e = np.asarray(model_entries(values), dtype=float)
    return FitResult(
        values=values, at_bound=box.at_bound(sol.x), entries_fit=e, entries_target=target,
        residuals=(e - target) / scales, scales=scales, cost=cost, success=bool(sol.success),
        message=str(sol.message), nfev=int(sol.nfev), starts=len(starts),
    )
