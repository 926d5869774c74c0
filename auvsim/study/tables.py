"""Tables of a study from its run records: pure functions, no runs flown.

Every table counts the runs that failed, diverged or never settled beside its numbers;
means are over the runs that completed (``n_ok``, in the same row), quantiles and worst
values count a diverged run as +inf on the depth-error metrics (it is worse than any
completed run); every mean and quantile carries a 95 % bootstrap interval
(:mod:`auvsim.study.stats`) - ``[lo, hi]`` columns - except extremes (the bootstrap does not
estimate a maximum). A configuration flown once because it is deterministic has an exact
value and no interval (``n_runs`` = 1).

* :func:`run_rows` - runs.csv: one row per run.
* :func:`summary_rows` - summary.csv: per configuration (plant, controller, overrides).
* :func:`comparison_rows` - comparison.csv: controllers side by side per configuration.
* :func:`paired_rows` - paired.csv: controller A - controller B on common draws.
* :func:`monte_carlo_rows` - monte_carlo.csv: the distribution over the draws.
* :func:`sobol_rows` - sobol.csv: variance-based sensitivity of the Saltelli draws.
* :func:`attribution_rows` - attribution.csv: one-at-a-time signed deltas with intervals.
* :func:`ladder_rows` - ladder.csv: the same cases on each rung.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvsim.study.plan import SCALAR_METRICS, AttributionSpec, MonteCarloSpec, Study
from auvsim.study.stats import bootstrap_ci, paired, quantile, quantile_stat, sobol_indices
from auvsim.study.store import RunRecord, RunStatus
from mpc.types import QPStatus

#: Status names of the controller steps (``mpc.types.QPStatus``), by class. "Solved" is every
#: status whose input came from a verified solution (``QPStatus.ok``: SOLVED,
#: SOLVED_EXACT_FALLBACK, UNCONSTRAINED); failures are the MPC's holds (INFEASIBLE,
#: NUMERICAL); fallbacks are holds of a controller outside the MPC (FALLBACK_HOLD). The
#: OSQP-era names (SOLVED_DENSE; MAX_ITER, TIME_LIMIT, UNBOUNDED; SOLVED_INACCURATE, counted on
#: its own) are kept so that records written by that controller read the same.
QP_OK_STATUSES = tuple(s.name for s in QPStatus if s.ok) + ("SOLVED_DENSE",)
QP_FAILURE_STATUSES = (QPStatus.INFEASIBLE.name, QPStatus.NUMERICAL.name, "MAX_ITER", "TIME_LIMIT", "UNBOUNDED")
QP_FALLBACK_STATUSES = (QPStatus.FALLBACK_HOLD.name,)

#: depth-error metrics a diverged run makes unbounded (+inf in quantiles and worst values)
UNBOUNDED_IF_DIVERGED = frozenset({"iae_depth", "ise_depth", "max_abs_depth_error_m", "overshoot_m",
                                   "settling_time_s", "abs_steady_state_offset_m",
                                   "model_replay_rms_depth_10_step_m"})


def scalar_metrics(record: RunRecord) -> dict[str, float]:
    """The scalar metrics of one record (NaN where undefined or the run is not ok).

    settling_time_s: the longest 2 % settling time over the reference steps, NaN when a
    step never settles (``unsettled`` = 1 then); constraint_violations: samples beyond a
    physical bound, summed over bounds; qp_*: sample counts by status class.
    """
    m = record.metrics or {}
    nan = math.nan
    out: dict[str, float] = {k: nan for k in SCALAR_METRICS}
    out.update({"unsettled": nan, "qp_failures": nan, "qp_fallbacks": nan, "qp_inaccurate": nan})
    if record.status is not RunStatus.OK or not m:
        return out

    def num(v: Any) -> float:
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else nan

    for k in ("iae_depth", "ise_depth", "max_abs_depth_error_m", "overshoot_m", "steady_state_offset_m",
              "max_abs_delta_rad", "max_abs_delta_rate_rad_s", "max_abs_theta_rad", "active_constraint_fraction",
              "max_epsilon", "model_replay_rms_depth_10_step_m"):
        out[k] = num(m.get(k))
    out["abs_steady_state_offset_m"] = abs(out["steady_state_offset_m"])
    st = m.get("settling_time_s") or []
    if isinstance(st, list) and st:
        out["unsettled"] = float(any(v is None for v in st))
        out["settling_time_s"] = nan if out["unsettled"] else float(max(st))
    else:
        out["unsettled"] = 0.0
    cv = m.get("constraint_violations") or {}
    out["constraint_violations"] = float(sum(cv.values())) if isinstance(cv, Mapping) else nan
    counts = m.get("qp_status_counts") or {}
    out["qp_not_solved"] = float(sum(v for k, v in counts.items() if k not in QP_OK_STATUSES))
    out["qp_failures"] = float(sum(v for k, v in counts.items() if k in QP_FAILURE_STATUSES))
    out["qp_fallbacks"] = float(sum(v for k, v in counts.items() if k in QP_FALLBACK_STATUSES))
    out["qp_inaccurate"] = float(counts.get("SOLVED_INACCURATE", 0))
    return out


def metric_value(record: RunRecord, metric: str) -> float:
    """The metric of a run for distributions: its value when ok, +inf when the run diverged
    and the metric is a depth error, NaN otherwise (failed; undefined)."""
    if record.status is RunStatus.DIVERGED and metric in UNBOUNDED_IF_DIVERGED:
        return math.inf
    return scalar_metrics(record)[metric]


#: Metrics of summary.csv, each as mean [interval] and worst over the seeds of a configuration.
SUMMARY_METRICS: tuple[str, ...] = (
    "iae_depth", "max_abs_depth_error_m", "overshoot_m", "settling_time_s", "steady_state_offset_m",
    "abs_steady_state_offset_m", "max_abs_delta_rad", "max_abs_theta_rad", "constraint_violations",
    "max_epsilon", "qp_not_solved", "qp_failures", "qp_fallbacks", "qp_inaccurate", "active_constraint_fraction",
    "model_replay_rms_depth_10_step_m",
)
COMPARISON_METRICS: tuple[str, ...] = ("iae_depth", "max_abs_depth_error_m", "overshoot_m", "settling_time_s",
                                       "abs_steady_state_offset_m", "constraint_violations", "max_epsilon",
                                       "qp_not_solved")
MONTE_CARLO_METRICS: tuple[str, ...] = ("iae_depth", "max_abs_depth_error_m", "overshoot_m", "settling_time_s",
                                        "abs_steady_state_offset_m", "max_abs_theta_rad", "constraint_violations")
PAIRED_METRICS: tuple[str, ...] = ("iae_depth", "max_abs_depth_error_m", "overshoot_m", "abs_steady_state_offset_m")


# --------------------------------------------------------------------------- helpers
def write_csv(path: Path, rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None) -> Path:
    cols = list(columns) if columns is not None else (list(rows[0].keys()) if rows else [])
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: _fmt(r.get(k)) for k in cols})
    return path


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return "" if math.isnan(v) else ("inf" if v == math.inf else f"{v:.10g}")
    if isinstance(v, (dict, list)):
        return json.dumps(v, sort_keys=True)
    return v


def _okey(overrides: Mapping[str, Any]) -> str:
    return json.dumps(overrides, sort_keys=True)


def _override_columns(records: Iterable[RunRecord]) -> list[str]:
    keys: list[str] = []
    for r in records:
        for k in r.overrides:
            if k not in keys:
                keys.append(k)
    return keys


def counts(records: Sequence[RunRecord]) -> dict[str, int]:
    """n_runs, n_ok, n_diverged, n_failed, n_unsettled of a group of runs."""
    n_uns = 0
    for r in records:
        u = scalar_metrics(r)["unsettled"]
        n_uns += int(u == 1.0)
    return {"n_runs": len(records), "n_ok": sum(r.status is RunStatus.OK for r in records),
            "n_diverged": sum(r.status is RunStatus.DIVERGED for r in records),
            "n_failed": sum(r.status is RunStatus.FAILED for r in records), "n_unsettled": n_uns}


def _mean_ci(vals: Sequence[float]) -> tuple[float, float, float]:
    v = np.asarray([x for x in vals if not math.isnan(x) and math.isfinite(x)], dtype=float)
    if not v.size:
        return math.nan, math.nan, math.nan
    lo, hi = bootstrap_ci(v)
    return float(v.mean()), lo, hi


def _worst(vals: Sequence[float], metric: str) -> float:
    v = [x for x in vals if not math.isnan(x)]
    if not v:
        return math.nan
    if metric == "steady_state_offset_m":
        return float(max(v, key=abs))
    return float(max(v))


def by_tag_prefix(records: Sequence[RunRecord], prefix: str) -> list[RunRecord]:
    return [r for r in records if any(t.startswith(prefix) for t in r.tags)]


# --------------------------------------------------------------------------- tables
def run_rows(records: Sequence[RunRecord]) -> list[dict[str, Any]]:
    """runs.csv: one row per run with its scalar metrics."""
    okeys = _override_columns(records)
    rows = []
    for r in records:
        row: dict[str, Any] = {"id": r.id, "plant": r.plant, "controller": r.controller, "seed": r.seed,
                               "status": r.status.value}
        row.update({k: r.overrides.get(k, "") for k in okeys})
        row.update(scalar_metrics(r))
        row["wall_time_s"] = r.wall_time_s
        row["attempts"] = r.attempts
        row["tags"] = ";".join(r.tags)
        row["error"] = r.error or ""
        rows.append(row)
    return rows


def summary_rows(records: Sequence[RunRecord]) -> list[dict[str, Any]]:
    """One row per configuration (plant, controller, overrides) over its seeds."""
    groups: dict[tuple[str, str, str], list[RunRecord]] = defaultdict(list)
    for r in records:
        groups[(r.plant, r.controller, _okey(r.overrides))].append(r)
    okeys = _override_columns(records)
    rows = []
    for (plant, ctrl, _), recs in groups.items():
        row: dict[str, Any] = {"plant": plant, "controller": ctrl}
        for k in okeys:
            row[k] = recs[0].overrides.get(k, "")
        row["tags"] = ";".join(sorted({t.split("/")[0] for r in recs for t in r.tags}))
        row.update(counts(recs))
        sms = [scalar_metrics(r) for r in recs]
        for m in SUMMARY_METRICS:
            vals = [s[m] for s in sms]
            row[f"{m}_mean"], row[f"{m}_mean_lo"], row[f"{m}_mean_hi"] = _mean_ci(vals)
            row[f"{m}_worst"] = (math.inf if row["n_diverged"] and m in UNBOUNDED_IF_DIVERGED else _worst(vals, m))
        row["errors"] = " | ".join(sorted({r.error for r in recs if r.error}))[:500]
        rows.append(row)
    return rows


def comparison_rows(summary: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The controllers side by side: one row per (plant, overrides), columns per controller."""
    ctrls = sorted({r["controller"] for r in summary})
    fixed = {"plant", "controller", "tags", "n_runs", "n_ok", "n_diverged", "n_failed", "n_unsettled", "errors"}
    okeys = [k for k in (summary[0].keys() if summary else []) if k not in fixed
             and not k.endswith(("_mean", "_worst", "_mean_lo", "_mean_hi"))]
    groups: dict[tuple, dict[str, Mapping[str, Any]]] = defaultdict(dict)
    for r in summary:
        groups[(r["plant"],) + tuple(json.dumps(r.get(k), sort_keys=True) for k in okeys)][r["controller"]] = r
    rows = []
    for _, by_ctrl in groups.items():
        any_r = next(iter(by_ctrl.values()))
        row: dict[str, Any] = {"plant": any_r["plant"], **{k: any_r.get(k) for k in okeys}}
        for c in ctrls:
            rc = by_ctrl.get(c)
            for n in ("n_runs", "n_ok", "n_diverged", "n_failed"):
                row[f"{n}[{c}]"] = rc[n] if rc else 0
            for m in COMPARISON_METRICS:
                row[f"{m}[{c}]"] = rc[f"{m}_mean"] if rc else math.nan
        rows.append(row)
    return rows


def paired_rows(records: Sequence[RunRecord], metrics: Sequence[str] = PAIRED_METRICS) -> list[dict[str, Any]]:
    """paired.csv: for each section (grid, monte_carlo, attribution, ladder), plant and pair
    of controllers (A, B), the difference A - B of each metric on common draws - the same
    overrides and noise seed - with its interval, median, how often A is worse, and the
    Wilcoxon signed-rank p. Pairs where a run failed or diverged are counted, not compared."""
    rows = []
    sections: dict[tuple[str, str], dict[tuple[str, int], dict[str, RunRecord]]] = \
        defaultdict(lambda: defaultdict(dict))
    for r in records:
        for sec in sorted({t.split("/")[0] for t in r.tags}):
            if sec == "saltelli":
                continue
            sections[(sec, r.plant)][(_okey(r.overrides), r.seed)][r.controller] = r
    for (sec, plant), draws in sections.items():
        ctrls = sorted({c for d in draws.values() for c in d})
        for a, b in itertools.combinations(ctrls, 2):
            common = [d for d in draws.values() if a in d and b in d]
            if not common:
                continue
            for m in metrics:
                va = [scalar_metrics(d[a])[m] for d in common]
                vb = [scalar_metrics(d[b])[m] for d in common]
                p = paired(va, vb)
                if p.n == 0 and all(math.isnan(x) for x in va + vb):
                    continue
                rows.append({"section": sec, "plant": plant, "a": a, "b": b, "metric": m, "n_draws": len(common),
                             "n_pairs": p.n, "n_excluded": p.n_excluded,
                             "n_not_ok_a": sum(d[a].status is not RunStatus.OK for d in common),
                             "n_not_ok_b": sum(d[b].status is not RunStatus.OK for d in common),
                             "mean_diff": p.mean, "mean_diff_lo": p.ci[0], "mean_diff_hi": p.ci[1],
                             "median_diff": p.median, "n_a_worse": p.n_a_worse, "p_wilcoxon": p.p_wilcoxon})
    return rows


def monte_carlo_rows(records: Sequence[RunRecord]) -> list[dict[str, Any]]:
    """monte_carlo.csv: per plant and controller, each metric's distribution over the draws
    (every draw and repeat): mean over completed runs, median and 90th percentile (diverged
    = +inf on depth errors), each with its interval, and the largest value."""
    groups: dict[tuple[str, str], list[RunRecord]] = defaultdict(list)
    for r in by_tag_prefix(records, "monte_carlo/"):
        groups[(r.plant, r.controller)].append(r)
    rows = []
    for (plant, ctrl), recs in groups.items():
        row: dict[str, Any] = {"plant": plant, "controller": ctrl, **counts(recs),
                               "n_noise_seeds": len({r.seed for r in recs})}
        for m in MONTE_CARLO_METRICS:
            v = np.array([metric_value(r, m) for r in recs], dtype=float)
            v = v[~np.isnan(v)]
            row[f"{m}_mean"], row[f"{m}_mean_lo"], row[f"{m}_mean_hi"] = _mean_ci(list(v))
            for q, name in ((0.5, "p50"), (0.9, "p90")):
                row[f"{m}_{name}"] = quantile(v, q) if v.size else math.nan
                row[f"{m}_{name}_lo"], row[f"{m}_{name}_hi"] = bootstrap_ci(v, quantile_stat(q))
            row[f"{m}_max"] = float(v.max()) if v.size else math.nan
        rows.append(row)
    return rows


def sobol_rows(study: Study, records: Sequence[RunRecord],
               metrics: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """sobol.csv: first-order and total Sobol index of each Monte Carlo parameter on each
    metric, per plant and controller, from a ``saltelli`` study (empty otherwise)."""
    mc = study.monte_carlo
    if mc is None or mc.method != "saltelli":
        return []
    metrics = metrics or (study.attribution.metric if study.attribution else "iae_depth", "max_abs_depth_error_m")
    by_role = _saltelli_records(records)
    rows = []
    for plant in study.plants:
        for ctrl in study.controllers:
            for m in metrics:
                rows.extend(_sobol_metric_rows(mc, by_role, plant, ctrl, m))
    return rows


SaltelliKey = tuple[str, str, str, int]  # (plant, controller, block, row)


def _saltelli_records(records: Sequence[RunRecord]) -> dict[SaltelliKey, list[RunRecord]]:
    """The records of each Saltelli role (tag ``saltelli/<block>/<row>``), by plant and controller."""
    by_role: dict[SaltelliKey, list[RunRecord]] = defaultdict(list)
    for r in records:
        for t in r.tags:
            if t.startswith("saltelli/"):
                _, block, row = t.split("/")
                by_role[(r.plant, r.controller, block, int(row))].append(r)
    return by_role


def _block_values(by_role: Mapping[SaltelliKey, list[RunRecord]], plant: str, ctrl: str, block: str, n: int,
                  m: str) -> np.ndarray:
    """(n,) metric ``m`` of each row of Saltelli ``block``: the mean over its repeats, NaN
    where a repeat has no value (diverged, failed, undefined: the row is dropped)."""
    out = np.full(n, np.nan)
    for j in range(n):
        recs = by_role.get((plant, ctrl, block, j), [])
        vals = [scalar_metrics(r)[m] for r in recs]  # diverged/failed: NaN, row dropped
        vals = [x for x in vals if not math.isnan(x)]
        out[j] = np.mean(vals) if len(vals) == len(recs) and vals else np.nan
    return out


def _sobol_metric_rows(mc: MonteCarloSpec, by_role: Mapping[SaltelliKey, list[RunRecord]], plant: str, ctrl: str,
                       m: str) -> list[dict[str, Any]]:
    """One sobol.csv row per parameter for metric ``m`` of ``ctrl`` on ``plant`` (none
    when no A row has a value)."""
    d, n = len(mc.parameters), mc.samples
    fA, fB = _block_values(by_role, plant, ctrl, "A", n, m), _block_values(by_role, plant, ctrl, "B", n, m)
    if np.all(np.isnan(fA)):
        return []
    fAB = np.array([_block_values(by_role, plant, ctrl, f"AB{i}", n, m) for i in range(d)])
    s = sobol_indices(fA, fB, fAB)
    return [{"plant": plant, "controller": ctrl, "metric": m, "parameter": p.key,
             "S1": s.S1[i], "S1_lo": s.S1_ci[i, 0], "S1_hi": s.S1_ci[i, 1],
             "ST": s.ST[i], "ST_lo": s.ST_ci[i, 0], "ST_hi": s.ST_ci[i, 1],
             "n_base_rows": n, "n_used": s.n_used, "n_dropped": s.n_dropped}
            for i, p in enumerate(mc.parameters)]


def _trace_deviation(rec: RunRecord, nominal: RunRecord | None) -> float:
    """RMS of z - z_nominal over the common trace, m (NaN without traces)."""
    if nominal is None or rec.status is not RunStatus.OK or nominal.status is not RunStatus.OK:
        return math.nan
    a, b = (rec.trace or {}).get("depth_m"), (nominal.trace or {}).get("depth_m")
    if not a or not b:
        return math.nan
    k = min(len(a), len(b))
    dd = np.asarray(a[:k], dtype=float) - np.asarray(b[:k], dtype=float)
    return float(np.sqrt(np.mean(dd**2)))


def _by_tag(records: Sequence[RunRecord]) -> dict[str, list[RunRecord]]:
    out: dict[str, list[RunRecord]] = defaultdict(list)
    for r in records:
        for t in r.tags:
            out[t].append(r)
    return out


def _paired_delta(recs: Sequence[RunRecord], nominal: Mapping[int, RunRecord], metric: str) -> dict[str, Any]:
    """Mean over seeds of metric(run) - metric(nominal, same seed), with its interval.

    A deterministic run (flown once) is compared with every nominal seed it stands for."""
    vals, devs = [], []
    for r in recs:
        partners = [nominal[r.seed]] if r.seed in nominal else list(nominal.values())
        for nm in partners:
            vals.append(scalar_metrics(r)[metric] - scalar_metrics(nm)[metric])
            devs.append(_trace_deviation(r, nm))
    v = np.array([x for x in vals if not math.isnan(x)])
    lo, hi = _delta_interval(v)
    dv = [x for x in devs if not math.isnan(x)]
    return {"delta": float(v.mean()) if v.size else math.nan, "delta_lo": lo, "delta_hi": hi, "n_pairs": int(v.size),
            "deviation_rms_m": float(np.mean(dv)) if dv else math.nan}


def _delta_interval(v: np.ndarray) -> tuple[float, float]:
    """Bootstrap interval of the mean of the deltas ``v``; exact (lo = hi) when they are all
    equal, (nan, nan) when there are none."""
    if v.size >= 2 and np.ptp(v) > 0:
        return bootstrap_ci(v)
    return (float(v[0]),) * 2 if v.size else (math.nan,) * 2


ATTRIBUTION_COLUMNS = ("plant", "controller", "kind", "source", "metric", "n_runs", "n_not_ok", "value", "value_lo",
                       "value_hi", "delta", "delta_lo", "delta_hi", "n_pairs", "rank_abs_delta", "deviation_rms_m",
                       "overrides")


def attribution_rows(study: Study, records: Sequence[RunRecord]) -> list[dict[str, Any]]:
    """Each source's signed effect on the attributed metric, per plant and controller.

    For source i: ``delta_i`` = mean over seeds of M_i(seed) - M_nominal(seed) (the same
    noise: a paired difference) with its bootstrap interval over seeds (exact, lo = hi,
    when the runs are deterministic); ``rank_abs_delta`` orders the sources by |delta|;
    ``deviation_rms_m`` = RMS of z_i(t) - z_nominal(t). The ``interaction`` row is
    ``delta_all - sum_i delta_i`` (zero if the effects added up), per seed, with its interval.
    No shares: a share of a sum of signed deltas is meaningless when the signs differ; the
    variance-based indices of a ``saltelli`` Monte Carlo (sobol.csv) attribute variance.
    With a ladder, rows of kind ``ladder`` give each rung's change against the rung below.
    """
    a = study.attribution
    rows: list[dict[str, Any]] = []
    tags = _by_tag(records)
    if a is not None:
        for plant in a.plants:
            for ctrl in a.controllers or study.controllers:
                rows.extend(_attribution_block(a, tags, plant, ctrl))
    if study.ladder is not None:
        rows.extend(_ladder_attribution_rows(study, tags, a.metric if a is not None else "iae_depth"))
    return rows


def _role_records(tags: Mapping[str, list[RunRecord]], plant: str, ctrl: str, role: str) -> list[RunRecord]:
    """The runs of attribution ``role`` (nominal, source/<name>, all) of ``ctrl`` on ``plant``, by seed."""
    return sorted((r for r in tags.get(f"attribution/{plant}/{role}", []) if r.controller == ctrl),
                  key=lambda r: r.seed)


def _attribution_block(a: AttributionSpec, tags: Mapping[str, list[RunRecord]], plant: str,
                       ctrl: str) -> list[dict[str, Any]]:
    """The attribution rows of ``ctrl`` on ``plant``: nominal, each source and all (with
    their paired deltas and the sources' rank), and the interaction."""
    metric = a.metric
    nominal = _role_records(tags, plant, ctrl, "nominal")
    nom_by_seed = {r.seed: r for r in nominal}
    m_nom, lo_nom, hi_nom = _mean_ci([scalar_metrics(r)[metric] for r in nominal])
    base = {"plant": plant, "controller": ctrl, "metric": metric}
    found: list[dict[str, Any]] = [{**base, "kind": "nominal", "source": "nominal", **_cnt(nominal), "value": m_nom,
                                    "value_lo": lo_nom, "value_hi": hi_nom, "overrides": _okey(dict(a.nominal))}]
    roles = [(s, f"source/{s}", "source", _okey(dict(so))) for s, so in a.sources]
    if a.include_all:
        roles.append(("all", "all", "all", "all sources"))
    per_seed_sum: dict[int, float] = defaultdict(float)
    for name, role, kind, ov in roles:
        recs = _role_records(tags, plant, ctrl, role)
        v, lo, hi = _mean_ci([scalar_metrics(r)[metric] for r in recs])
        found.append({**base, "kind": kind, "source": name, **_cnt(recs), "value": v, "value_lo": lo,
                      "value_hi": hi, **_paired_delta(recs, nom_by_seed, metric), "overrides": ov})
        if kind == "source":
            _add_source_deltas(per_seed_sum, recs, nom_by_seed, metric)
    _rank_sources(found)
    if a.include_all:
        found.append({**base, **_interaction(_role_records(tags, plant, ctrl, "all"), nom_by_seed, per_seed_sum,
                                             metric)})
    return found


def _add_source_deltas(per_seed_sum: dict[int, float], recs: Sequence[RunRecord],
                       nom_by_seed: Mapping[int, RunRecord], metric: str) -> None:
    """Add one source's delta against the nominal to ``per_seed_sum``, seed by seed (a
    deterministic source run, flown once, stands for every seed)."""
    for seed in nom_by_seed:
        r = next((x for x in recs if x.seed == seed), recs[0] if recs else None)
        dv = (scalar_metrics(r)[metric] - scalar_metrics(nom_by_seed[seed])[metric]
              if r is not None else math.nan)
        per_seed_sum[seed] += dv


def _rank_sources(found: Sequence[dict[str, Any]]) -> None:
    """``rank_abs_delta`` of each source row with a delta: 1 for the largest |delta|."""
    srcs = [f for f in found if f["kind"] == "source"]
    order = sorted((f for f in srcs if not math.isnan(f["delta"])), key=lambda f: -abs(f["delta"]))
    for k, f in enumerate(order, start=1):
        f["rank_abs_delta"] = k


def _interaction(all_recs: Sequence[RunRecord], nom_by_seed: Mapping[int, RunRecord],
                 per_seed_sum: Mapping[int, float], metric: str) -> dict[str, Any]:
    """The interaction row's columns: delta_all - sum of the single-source deltas, per seed,
    with its interval."""
    inter = []
    for r in all_recs:
        for seed, nm in ([(r.seed, nom_by_seed[r.seed])] if r.seed in nom_by_seed else list(nom_by_seed.items())):
            inter.append(scalar_metrics(r)[metric] - scalar_metrics(nm)[metric] - per_seed_sum[seed])
    iv = np.array([x for x in inter if not math.isnan(x)])
    lo, hi = _delta_interval(iv)
    return {"kind": "interaction", "source": "interaction", "n_runs": 0, "n_not_ok": 0,
            "delta": float(iv.mean()) if iv.size else math.nan, "delta_lo": lo, "delta_hi": hi,
            "n_pairs": int(iv.size), "overrides": "all - nominal - sum of single-source deltas"}


def _ladder_attribution_rows(study: Study, tags: Mapping[str, list[RunRecord]], metric: str) -> list[dict[str, Any]]:
    """Rows of kind ``ladder``: each case's rungs, each against the rung below, per controller."""
    assert study.ladder is not None
    rows: list[dict[str, Any]] = []
    for cname, _ in study.ladder.cases:
        for ctrl in study.ladder.controllers or study.controllers:
            rows.extend(_ladder_rungs(study.ladder.plants, tags.get(f"ladder/{cname}", []), cname, ctrl, metric))
    return rows


def _ladder_rungs(plants: Sequence[str], case_recs: Sequence[RunRecord], cname: str, ctrl: str,
                  metric: str) -> list[dict[str, Any]]:
    """One row per rung (plant) of ladder case ``cname`` for ``ctrl``; a rung above the
    first carries its paired delta against the rung below."""
    rows: list[dict[str, Any]] = []
    prev: tuple[str, dict[int, RunRecord]] | None = None
    for plant in plants:
        recs = [r for r in case_recs if r.plant == plant and r.controller == ctrl]
        v, lo, hi = _mean_ci([scalar_metrics(r)[metric] for r in recs])
        row = {"plant": plant, "controller": ctrl, "kind": "ladder", "metric": metric, **_cnt(recs),
               "value": v, "value_lo": lo, "value_hi": hi, "overrides": cname}
        if prev is not None:
            row["source"] = f"{cname}: {prev[0]} -> {plant}"
            row.update(_paired_delta(recs, prev[1], metric))
        else:
            row["source"] = f"{cname}: {plant}"
        rows.append(row)
        prev = (plant, {r.seed: r for r in recs})
    return rows


def _cnt(recs: Sequence[RunRecord]) -> dict[str, int]:
    return {"n_runs": len(recs), "n_not_ok": sum(r.status is not RunStatus.OK for r in recs)}


def _f(v: Any) -> str:
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.4g}"
    return "-" if v is None else str(v)


def _ci(r: Mapping[str, Any], k: str) -> str:
    lo, hi = r.get(f"{k}_lo"), r.get(f"{k}_hi")
    if lo is None or (isinstance(lo, float) and math.isnan(lo)):
        return _f(r.get(k))
    if lo == hi == r.get(k):
        return f"{_f(r.get(k))} (exact)"
    return f"{_f(r.get(k))} [{_f(lo)}, {_f(hi)}]"


def attribution_markdown(study: Study, rows: Sequence[Mapping[str, Any]], sobol: Sequence[Mapping[str, Any]] = (),
                         title: str = "Attribution") -> str:
    """The attribution (and Sobol) tables as markdown, one table per plant and controller."""
    lines = [f"# {title}: {study.name}", ""]
    if study.description:
        lines += [study.description, ""]
    lines += ["`delta` = metric with the source alone minus the nominal, paired over seeds (same noise), "
              "with its 95 % bootstrap interval (exact when the runs are deterministic); `rank` orders the sources "
              "by |delta|; `interaction` = delta(all) - sum of single-source deltas. Deltas have signs: no shares "
              "are given (a share of a mixed-sign sum is meaningless). `dev` = RMS of z - z_nominal, m. `not ok` "
              "counts failed and diverged runs (left out of the values).", ""]
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[("ladder" if r["kind"] == "ladder" else "attribution", r["plant"] if r["kind"] != "ladder" else "",
                r["controller"])].append(r)
    for (kind, plant, ctrl), rs in groups.items():
        if kind == "ladder":
            lines += [f"## ladder rungs ({ctrl})", "", f"metric: `{rs[0]['metric']}`", "",
                      "| rung | value | delta vs rung below | runs | not ok |", "|---|---:|---:|---:|---:|"]
            for r in rs:
                lines.append(f"| {r['source']} | {_ci(r, 'value')} | {_ci(r, 'delta')} | {r['n_runs']} | "
                             f"{r['n_not_ok']} |")
            lines.append("")
            continue
        lines += [f"## {ctrl} on {plant}", "", f"metric: `{rs[0]['metric']}`", "",
                  "| source | kind | value | delta | rank | dev (m) | runs | not ok |",
                  "|---|---|---:|---:|---:|---:|---:|---:|"]
        for r in rs:
            lines.append(f"| {r['source']} | {r['kind']} | {_ci(r, 'value')} | {_ci(r, 'delta')} | "
                         f"{_f(r.get('rank_abs_delta'))} | {_f(r.get('deviation_rms_m'))} | {r.get('n_runs', '')} | "
                         f"{r.get('n_not_ok', '')} |")
        lines.append("")
    if sobol:
        lines += ["## Sobol indices (Saltelli sampling)", "", "First-order `S1` (variance explained by the parameter "
                  "alone) and total `ST` (with all its interactions), 95 % bootstrap intervals over the base rows; "
                  "`dropped`: base rows with a failed or diverged run.", "",
                  "| controller | plant | metric | parameter | S1 | ST | rows used | dropped |",
                  "|---|---|---|---|---:|---:|---:|---:|"]
        for r in sobol:
            lines.append(f"| {r['controller']} | {r['plant']} | {r['metric']} | {r['parameter']} | {_ci(r, 'S1')} | "
                         f"{_ci(r, 'ST')} | {r['n_used']} | {r['n_dropped']} |")
        lines.append("")
    return "\n".join(lines) + "\n"


def ladder_rows(study: Study, records: Sequence[RunRecord]) -> list[dict[str, Any]]:
    """ladder.csv: per case and controller, the main metrics on each rung (mean [interval])."""
    if study.ladder is None:
        return []
    tags = _by_tag(records)
    rows = []
    for cname, _ in study.ladder.cases:
        for ctrl in study.ladder.controllers or study.controllers:
            for plant in study.ladder.plants:
                recs = [r for r in tags.get(f"ladder/{cname}", []) if r.plant == plant and r.controller == ctrl]
                sms = [scalar_metrics(r) for r in recs]
                row: dict[str, Any] = {"case": cname, "controller": ctrl, "plant": plant, **counts(recs)}
                for m in COMPARISON_METRICS:
                    row[m], row[f"{m}_lo"], row[f"{m}_hi"] = _mean_ci([s[m] for s in sms])
                row["errors"] = " | ".join(sorted({r.error for r in recs if r.error}))[:300]
                rows.append(row)
    return rows


def ladder_markdown(study: Study, rows: Sequence[Mapping[str, Any]]) -> str:
    lines = [f"# Ladder: {study.name}", "", "The same scenarios on each plant: eq. 13 itself (`paper`), the MuJoCo "
             "vehicle's linearisation at trim (`linearized`), the full vehicle (`mujoco`). Means over seeds with "
             "95 % bootstrap intervals. The `paper` plant is eq. 13 as printed: it ignores every `plant.*` value.", "",
             "| case | controller | plant | " + " | ".join(COMPARISON_METRICS) + " | runs | not ok |",
             "|---|---|---|" + "---:|" * (len(COMPARISON_METRICS) + 2)]
    for r in rows:
        vals = " | ".join(_ci(r, m) for m in COMPARISON_METRICS)
        lines.append(f"| {r['case']} | {r['controller']} | {r['plant']} | {vals} | {r['n_runs']} | "
                     f"{r['n_runs'] - r['n_ok']} |")
    return "\n".join(lines) + "\n"
