"""Statistics and tables on synthetic records (no runs flown), against closed forms and
separately written references."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps
from scipy.stats import qmc

from auvsim.study.plan import OutputSpec, Study
from auvsim.study.stats import bootstrap_ci, paired, quantile, sobol_indices
from auvsim.study.store import RunRecord, RunStatus
from auvsim.study.tables import monte_carlo_rows, paired_rows, summary_rows
from auvsim.study.figures import heatmap_grids


def ishigami(u: np.ndarray, a: float = 7.0, b: float = 0.1) -> np.ndarray:
    x = -np.pi + 2 * np.pi * u
    return np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])


def test_sobol_indices_of_the_ishigami_function_match_the_closed_form() -> None:
    a, b = 7.0, 0.1
    # closed form (Ishigami & Homma 1990; Sobol' & Levitan 1999)
    v1 = 0.5 * (1 + b * np.pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * np.pi**8 * (1 / 18 - 1 / 50)
    var = v1 + v2 + v13
    s1 = np.array([v1, v2, 0.0]) / var
    st = np.array([v1 + v13, v2, v13]) / var
    d, n = 3, 2**12
    base = qmc.Sobol(2 * d, seed=7).random(n)
    A, B = base[:, :d], base[:, d:]
    fAB = []
    for i in range(d):
        ab = A.copy()
        ab[:, i] = B[:, i]
        fAB.append(ishigami(ab))
    r = sobol_indices(ishigami(A), ishigami(B), np.array(fAB))
    assert np.allclose(r.S1, s1, atol=0.04) and np.allclose(r.ST, st, atol=0.04)
    for i in range(d):  # the intervals cover the truth and are not absurdly wide
        assert r.S1_ci[i, 0] - 0.01 <= s1[i] <= r.S1_ci[i, 1] + 0.01 and r.S1_ci[i, 1] - r.S1_ci[i, 0] < 0.15
        assert r.ST_ci[i, 0] - 0.01 <= st[i] <= r.ST_ci[i, 1] + 0.01
    # a failed evaluation drops its base row and is counted
    fa = ishigami(A)
    fa[5] = np.nan
    assert sobol_indices(fa, ishigami(B), np.array(fAB)).n_dropped == 1


def test_bootstrap_interval_of_a_mean_agrees_with_the_t_interval() -> None:
    x = np.random.default_rng(1).normal(3.0, 2.0, 200)
    lo, hi = bootstrap_ci(x)
    t_lo, t_hi = sps.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=sps.sem(x))
    assert lo == pytest.approx(t_lo, abs=0.1) and hi == pytest.approx(t_hi, abs=0.1)
    assert math.isnan(bootstrap_ci([1.0])[0])


def test_quantile_counts_infinite_values_as_worst() -> None:
    assert quantile([1.0, 2.0, 3.0, math.inf], 0.5) == 2.5
    assert quantile([1.0, 2.0, 3.0, math.inf], 0.9) == math.inf
    assert quantile([1.0, 2.0, 3.0, 4.0], 0.9) == pytest.approx(3.7)


def test_paired_comparison_exact_wilcoxon_and_exclusions() -> None:
    a = [2.0, 3.0, 4.5, 5.0, 7.0, math.nan]
    b = [1.0, 1.5, 2.0, 2.2, 3.0, 1.0]
    p = paired(a, b)
    assert p.n == 5 and p.n_excluded == 1 and p.n_a_worse == 5
    assert p.p_wilcoxon == pytest.approx(2 / 2**5)  # exact: all 5 signs positive, two-sided
    assert p.mean == pytest.approx(np.mean([1.0, 1.5, 2.5, 2.8, 4.0]))
    assert p.ci[0] <= p.mean <= p.ci[1]


def _rec(i: int, ctrl: str, status: str, iae: float | None, tags=("monte_carlo/0",), seed=None, overrides=None,
         settled=True) -> RunRecord:
    m = None if iae is None else {"iae_depth": iae, "max_abs_depth_error_m": iae / 10, "steady_state_offset_m": 0.01,
                                  "settling_time_s": [5.0 if settled else None]}
    return RunRecord(id=f"{i:016x}", plant="mujoco", controller=ctrl, overrides=overrides or {"x": float(i % 7)},
                     seed=i if seed is None else seed, tags=tuple(tags), status=RunStatus(status), metrics=m)


def test_tables_count_failed_and_diverged_runs_and_never_drop_them_silently() -> None:
    recs = [_rec(i, "mpc", "ok", 10.0 + i, overrides={"x": 1.0}) for i in range(8)]
    recs += [_rec(100, "mpc", "diverged", 1e6, overrides={"x": 1.0}), _rec(101, "mpc", "failed", None,
                                                                           overrides={"x": 1.0})]
    row = summary_rows(recs)[0]
    assert (row["n_runs"], row["n_ok"], row["n_diverged"], row["n_failed"]) == (10, 8, 1, 1)
    assert row["iae_depth_mean"] == pytest.approx(np.mean([10.0 + i for i in range(8)]))  # over the n_ok runs
    assert row["iae_depth_worst"] == math.inf  # a diverged run is worse than any completed one
    mc = monte_carlo_rows(recs)[0]
    assert mc["n_runs"] == 10 and mc["n_diverged"] == 1 and mc["n_failed"] == 1
    v = [10.0 + i for i in range(8)] + [math.inf]
    assert mc["iae_depth_p50"] == pytest.approx(quantile(v, 0.5)) and mc["iae_depth_p90"] == math.inf
    assert mc["iae_depth_p50_lo"] <= mc["iae_depth_p50"] <= mc["iae_depth_p50_hi"]


def test_paired_table_on_common_draws() -> None:
    rng = np.random.default_rng(0)
    base = rng.uniform(50, 100, 40)
    recs = []
    for j, v in enumerate(base):
        o = {"x": float(j)}
        recs.append(_rec(2 * j, "mpc", "ok", v + 20.0 + rng.normal(0, 1), tags=(f"monte_carlo/{j}",), seed=j,
                         overrides=o))
        recs.append(_rec(2 * j + 1, "pid", "ok", v, tags=(f"monte_carlo/{j}",), seed=j, overrides=o))
    recs[0] = _rec(0, "mpc", "diverged", None, tags=("monte_carlo/0",), seed=0, overrides={"x": 0.0})
    row = next(r for r in paired_rows(recs) if r["metric"] == "iae_depth")
    assert (row["a"], row["b"], row["n_draws"], row["n_pairs"], row["n_not_ok_a"]) == ("mpc", "pid", 40, 39, 1)
    assert abs(row["mean_diff"] - 20.0) < 0.7 and row["mean_diff_lo"] < row["mean_diff"] < row["mean_diff_hi"]
    assert 0.4 < row["mean_diff_hi"] - row["mean_diff_lo"] < 0.9  # ~ 2 x 1.96 x 1 / sqrt(39)
    assert row["n_a_worse"] == 39 and row["p_wilcoxon"] < 1e-6


def test_heatmap_cells_keep_values_beside_failures_and_mark_never_settled(tmp_path) -> None:
    study = Study(name="s", description="", source="s.toml", base_scenario_path=tmp_path, base=None, base_digest="",
                  plants=("mujoco",), controllers=("mpc",), seeds=(0, 1), grid=(("a", (1.0, 2.0)), ("b", (0.0,))),
                  output=OutputSpec(heatmap_axes=("a", "b")))
    recs = [_rec(1, "mpc", "ok", 10.0, tags=("grid",), overrides={"a": 1.0, "b": 0.0}),
            _rec(2, "mpc", "failed", None, tags=("grid",), overrides={"a": 1.0, "b": 0.0}),
            _rec(3, "mpc", "ok", 12.0, tags=("grid",), overrides={"a": 2.0, "b": 0.0}, settled=False)]
    xs, ys, g = heatmap_grids(study, recs, "iae_depth", "mujoco")
    assert g["mpc"]["mean"][0, 0] == 10.0 and g["mpc"]["n_failed"][0, 0] == 1  # a failure hides nothing
    _, _, g2 = heatmap_grids(study, recs, "settling_time_s", "mujoco")
    assert math.isnan(g2["mpc"]["mean"][0, 1]) and g2["mpc"]["n_unsettled"][0, 1] == 1
