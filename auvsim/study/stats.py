"""Statistics with their uncertainty: bootstrap intervals, paired comparisons, Sobol indices.

* :func:`bootstrap_ci` - percentile bootstrap interval of any statistic of a sample.
* :func:`quantile` - empirical quantile that keeps +inf (a diverged run is worse than any).
* :func:`paired` - difference of two controllers on common draws: mean and interval,
  median, how often the first is worse, the Wilcoxon signed-rank p-value.
* :func:`sobol_indices` - first-order and total Sobol indices from Saltelli's sampling
  (A, B and the AB_i blocks of :func:`auvsim.study.plan.unit_points`), estimators of
  Saltelli et al. (2010, first order) and Jansen (1999, total), with bootstrap intervals
  over the N base rows. Checked against the Ishigami function's closed-form indices.

Every interval is a 95 % percentile bootstrap by default, seeded (reproducible tables).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import wilcoxon

LEVEL = 0.95
N_BOOT = 2000
_HUGE = 1e300  # stands in for +inf inside quantile interpolation


def _clean(values: Sequence[float] | np.ndarray) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    return v[~np.isnan(v)]


def quantile(values: Sequence[float] | np.ndarray, q: float, axis: int | None = None) -> np.ndarray | float:
    """Linear-interpolation quantile (``q`` in [0, 1]) where +inf values count as larger
    than every finite one: a quantile reaching into them is +inf."""
    v = np.where(np.isposinf(values), _HUGE, values)
    out = np.quantile(v, q, axis=axis)
    out = np.where(np.asarray(out) >= _HUGE / 10, np.inf, out)
    return float(out) if np.ndim(out) == 0 else out


def bootstrap_ci(values: Sequence[float] | np.ndarray, stat: Callable[..., np.ndarray | float] = np.mean,
                 level: float = LEVEL,
                 n_boot: int = N_BOOT, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of ``stat`` (called as ``stat(samples, axis=1)``).

    NaNs are left out (they are counted by the caller); fewer than 2 values give (nan, nan).
    """
    v = np.asarray(values, dtype=float)
    v = v[~np.isnan(v)]
    if v.size < 2:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, v.size, size=(n_boot, v.size))
    s = np.asarray(stat(v[idx], axis=1), dtype=float)
    a = (1 - level) / 2
    return float(quantile(s, a)), float(quantile(s, 1 - a))


def quantile_stat(q: float) -> Callable[..., np.ndarray | float]:
    """``stat`` for :func:`bootstrap_ci`: the ``q`` quantile along an axis."""
    return lambda x, axis=None: quantile(x, q, axis=axis)


@dataclass(frozen=True)
class Paired:
    """A - B on common draws (same plant, overrides and noise seed).

    n: pairs where both runs completed; n_excluded: pairs where one or both did not (their
    statuses are counted by the tables); mean/ci: mean difference and its bootstrap
    interval; median; n_a_worse: pairs with A > B (a larger metric is worse); p_wilcoxon:
    two-sided Wilcoxon signed-rank p (nan for fewer than 2 non-zero differences).
    """

    n: int
    n_excluded: int
    mean: float
    ci: tuple[float, float]
    median: float
    n_a_worse: int
    p_wilcoxon: float


def paired(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> Paired:
    """Compare ``a`` and ``b`` elementwise (NaN in either: the pair is excluded)."""
    a_, b_ = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ok = ~(np.isnan(a_) | np.isnan(b_)) & np.isfinite(a_) & np.isfinite(b_)
    d = a_[ok] - b_[ok]
    n = int(d.size)
    p = math.nan
    if np.count_nonzero(d) >= 2:

        p = float(wilcoxon(d, zero_method="wilcox").pvalue)
    return Paired(n=n, n_excluded=int(a_.size - n), mean=float(d.mean()) if n else math.nan,
                  ci=bootstrap_ci(d), median=float(np.median(d)) if n else math.nan,
                  n_a_worse=int((d > 0).sum()), p_wilcoxon=p)


@dataclass(frozen=True)
class SobolIndices:
    """First-order ``S1`` and total ``ST`` index per parameter, with intervals.

    Arrays of shape (d,); ``n_used``: base rows whose every evaluation completed;
    ``n_dropped``: rows left out because one of their runs failed or diverged.
    """

    S1: np.ndarray
    S1_ci: np.ndarray  # (d, 2)
    ST: np.ndarray
    ST_ci: np.ndarray  # (d, 2)
    n_used: int
    n_dropped: int


def _sobol_point(fA: np.ndarray, fB: np.ndarray, fAB: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(S1, ST) for arrays along the last axis: fA, fB (..., N), fAB (..., d, N).

    The values are centred on the mean of A and B first: the estimators are unbiased either
    way, but f_B (f_ABi - f_A) has a variance that grows with the mean of f (a metric
    around 10 m with a spread of centimetres would give indices of +-50 at N = 32)."""
    f0 = np.mean(np.concatenate([fA, fB], axis=-1), axis=-1, keepdims=True)
    fA, fB, fAB = fA - f0, fB - f0, fAB - f0[..., None, :]
    var = np.var(np.concatenate([fA, fB], axis=-1), axis=-1)[..., None]
    s1 = np.mean(fB[..., None, :] * (fAB - fA[..., None, :]), axis=-1) / var
    st = 0.5 * np.mean((fA[..., None, :] - fAB) ** 2, axis=-1) / var
    return s1, st


def sobol_indices(fA: Sequence[float] | np.ndarray, fB: Sequence[float] | np.ndarray, fAB: np.ndarray,
                  level: float = LEVEL,
                  n_boot: int = N_BOOT, seed: int = 0) -> SobolIndices:
    """Sobol indices from model values on Saltelli's blocks.

    Args:
        fA, fB: (N,) values on the rows of A and B.
        fAB: (d, N) values on the rows of AB_i (A with column i taken from B).
    """
    fa, fb, fab = np.asarray(fA, float), np.asarray(fB, float), np.asarray(fAB, float)
    ok = np.isfinite(fa) & np.isfinite(fb) & np.all(np.isfinite(fab), axis=0)
    fa, fb, fab = fa[ok], fb[ok], fab[:, ok]
    d, n = fab.shape
    if n < 2 or np.var(np.concatenate([fa, fb])) == 0:
        nan = np.full(d, np.nan)
        return SobolIndices(nan, np.full((d, 2), np.nan), nan, np.full((d, 2), np.nan), n, int((~ok).sum()))
    s1, st = _sobol_point(fa, fb, fab)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(n_boot, n))
    b1, bt = _sobol_point(fa[idx], fb[idx], np.moveaxis(fab[:, idx], 0, 1))  # (n_boot, d)
    a = (1 - level) / 2
    ci1 = np.column_stack([np.quantile(b1, a, axis=0), np.quantile(b1, 1 - a, axis=0)])
    cit = np.column_stack([np.quantile(bt, a, axis=0), np.quantile(bt, 1 - a, axis=0)])
    return SobolIndices(s1, ci1, st, cit, n, int((~ok).sum()))
