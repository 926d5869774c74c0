"""Performance and mismatch metrics of a closed-loop run.

Depth error is ``e(t) = z(t) - r(t)`` of the TRUE depth (not the noisy measurement). Integrals
are rectangle sums at the control rate, which is exact for the sampled signals the MPC sees.

Per step change of the reference (at ``t_i`` from ``r_old`` to ``r_new``, until the next
change or the end of the run):

* overshoot: the largest excursion beyond ``r_new`` in the direction of the step, m (>= 0);
* settling time (2 %): the time after ``t_i`` from which ``|e| <= 0.02 |r_new - r_old|``
  holds to the end of the segment; ``None`` if it never does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from auvsim.sim.closed_loop import RunResult

SETTLING_BAND = 0.02  # 2 % of the step size, the usual settling criterion


@dataclass(frozen=True)
class Bounds:
    """Physical bounds the controller enforces (for activity and violation counts).

    delta_rad: |delta| limit, rad; delta_rate_rad_s: |d delta/dt| limit, rad/s;
    theta_rad: |theta| limit, rad. ``None``: that bound is not imposed.
    """

    delta_rad: float | None = None
    delta_rate_rad_s: float | None = None
    theta_rad: float | None = None


def _segments(t: np.ndarray, r: np.ndarray) -> list[tuple[int, int, float, float]]:
    """(start, end, r_old, r_new) index ranges of each reference step change."""
    change = np.flatnonzero(np.abs(np.diff(r)) > 1e-12) + 1
    bounds = list(change) + [len(r)]
    return [(int(i0), int(i1), float(r[i0 - 1]), float(r[i0])) for i0, i1 in zip(bounds[:-1], bounds[1:], strict=False)]


def step_response_metrics(t: np.ndarray, z: np.ndarray, r: np.ndarray) -> list[dict[str, Any]]:
    """Overshoot and 2 % settling time for every step change of ``r`` (see module doc)."""
    out = []
    for i0, i1, r_old, r_new in _segments(t, r):
        step = r_new - r_old
        e = z[i0:i1] - r_new
        overshoot = float(max(0.0, np.max(np.sign(step) * e))) if len(e) else 0.0
        outside = np.flatnonzero(np.abs(e) > SETTLING_BAND * abs(step))
        if len(outside) == 0:
            settling: float | None = 0.0
        elif outside[-1] == len(e) - 1:
            settling = None
        else:
            settling = round(float(t[i0 + outside[-1] + 1] - t[i0]), 9)  # sample times: drop fp noise
        out.append(
            {
                "t_step_s": float(t[i0]),
                "from_m": r_old,
                "to_m": r_new,
                "overshoot_m": overshoot,
                "settling_time_s": settling,
            }
        )
    return out


def prediction_errors(result: RunResult, horizons: tuple[int, ...] | None = None) -> dict[str, Any]:
    """RMS error of the controller's own j-step-ahead predictions of depth and pitch.

    ``y_pred[k, j-1]`` is the prediction made at sample k of the output at sample k+j; it is
    compared with the true value at k+j. ``horizons`` defaults to (1, 10, p).
    """
    N, p = result.y_pred.shape[:2]
    horizons = horizons or tuple(sorted({1, min(10, p), p}))
    truth = {"z": result.signals["depth_m"], "theta": result.signals["pitch_rad"]}
    out: dict[str, Any] = {}
    for name, series in truth.items():
        if name not in result.output_names:
            continue
        j_out = result.output_names.index(name)
        unit = "m" if name == "z" else "rad"
        label = "depth" if name == "z" else "pitch"
        for j in horizons:
            if N <= j:
                out[f"prediction_rms_{label}_{j}_step_{unit}"] = None
                continue
            pred = result.y_pred[: N - j, j - 1, j_out]
            err = pred - series[j:N]
            out[f"prediction_rms_{label}_{j}_step_{unit}"] = float(np.sqrt(np.mean(err**2)))
    return out


def model_replay_errors(result: RunResult, horizons: tuple[int, ...] | None = None) -> dict[str, Any]:
    """RMS error of the controller's MODEL replayed with the inputs actually applied.

    From the estimate ``[x_est[k], d_est[k]]``, the controller's discrete prediction model
    (augmented with its integrating disturbance states, which stay constant) is driven by the applied
    ``u[k..k+j-1]`` and the measured disturbance; its j-step output is compared with the true output at k+j. Unlike
    :func:`prediction_errors`, this does not count plan changes (a new reference, a
    re-optimised move) as error: on the controller's own plant it is zero up to estimation
    error, so on another plant it measures model mismatch.
    """
    cm = result.prediction_model
    N, p = result.y_pred.shape[:2]
    if cm is None or N == 0:
        return {}
    Ad, Bd, C, Bvd = cm.Ad, cm.Bd, cm.C, cm.Bvd
    horizons = horizons or tuple(sorted({1, min(10, p), p}))
    u = result.signals["delta_cmd_rad"]
    v = result.signals["v_measured_mps"]
    xa = result.x_est
    if Ad.shape[0] > xa.shape[1]:  # augmented model: the state carries the disturbances
        xa = np.hstack([xa, result.d_est])
    truth = {"z": result.signals["depth_m"], "theta": result.signals["pitch_rad"]}
    out: dict[str, Any] = {}
    for j in horizons:
        if N <= j:
            continue
        X = xa[: N - j].copy()
        for i in range(j):
            X = X @ Ad.T + np.outer(u[i : N - j + i], Bd[:, 0])
            if Bvd.shape[1]:
                X += np.outer(v[i : N - j + i], Bvd[:, 0])
        Y = X @ C.T
        for name, series in truth.items():
            if name in result.output_names:
                jo = result.output_names.index(name)
                label, unit = ("depth", "m") if name == "z" else ("pitch", "rad")
                err = Y[:, jo] - series[j:N]
                out[f"model_replay_rms_{label}_{j}_step_{unit}"] = float(np.sqrt(np.mean(err**2)))
    return out


def run_metrics(result: RunResult, bounds: Bounds | None = None) -> dict[str, Any]:
    """The standard metrics of one run (JSON-serialisable; ``None`` where undefined)."""
    s = result.signals
    Ts = result.Ts
    t, z, r = s["t"], s["depth_m"], s["reference_depth_m"]
    e = z - r
    steps = step_response_metrics(t, z, r)
    for st, (i0, i1, _, _) in zip(steps, _segments(t, r), strict=False):
        # per manoeuvre: what it took to fly each step
        st["max_abs_delta_rad"] = float(np.max(np.abs(s["delta_rad"][i0:i1])))  # the plane's actual angle
        st["max_abs_theta_rad"] = float(np.max(np.abs(s["pitch_rad"][i0:i1])))
        st["iae_depth"] = float(np.sum(np.abs(e[i0:i1])) * Ts)
    bounds = bounds or Bounds()
    n = len(t)

    # A sample is constrained when the QP reports active rows or a slack, or (for a
    # controller that reports none) when a bound is reached within solver tolerance.
    active = (s["epsilon"] > 1e-8) | (s["n_active"] > 0)
    violations: dict[str, int] = {}
    if bounds.delta_rad is not None:
        active |= np.abs(s["delta_cmd_rad"]) >= bounds.delta_rad * (1 - 1e-4)
        violations["delta"] = int(np.sum(np.abs(s["delta_cmd_rad"]) > bounds.delta_rad * (1 + 1e-6)))
    if bounds.delta_rate_rad_s is not None:
        active |= np.abs(s["delta_rate_rad_s"]) >= bounds.delta_rate_rad_s * (1 - 1e-4)
        violations["delta_rate"] = int(np.sum(np.abs(s["delta_rate_rad_s"]) > bounds.delta_rate_rad_s * (1 + 1e-6)))
    if bounds.theta_rad is not None and "theta" in result.output_names:
        j = result.output_names.index("theta")
        active |= np.nanmax(np.abs(result.y_pred[:, :, j]), axis=1, initial=0.0) >= bounds.theta_rad * (1 - 1e-4)
        violations["theta"] = int(np.sum(np.abs(s["pitch_rad"]) > bounds.theta_rad))

    codes, counts = np.unique(s["qp_status"][~np.isnan(s["qp_status"])].astype(int), return_counts=True)
    status_counts = {result.status_names.get(int(c), str(int(c))): int(k) for c, k in zip(codes, counts, strict=False)}
    solve_ms = s["solve_time_s"] * 1e3
    last = steps[-1] if steps else None
    tail = slice(max(0, n - max(1, int(round(0.1 * n)))), n)  # last 10 % of the run

    def _max_or_none(values: list[float | None]) -> float | None:
        vals = [v for v in values if v is not None]
        return max(vals) if vals else None

    metrics: dict[str, Any] = {
        "n_samples": n,
        "duration_s": float(n * Ts),
        "iae_depth": float(np.sum(np.abs(e)) * Ts),
        "ise_depth": float(np.sum(e**2) * Ts),
        "max_abs_depth_error_m": float(np.max(np.abs(e))) if n else None,
        "overshoot_m": _max_or_none([st["overshoot_m"] for st in steps]),
        "settling_time_s": [st["settling_time_s"] for st in steps],
        "steps": steps,
        # mean error over the last 10 % of the run: a steady-state offset only if the last
        # manoeuvre settled (else None; the raw window mean is final_window_error_m)
        "final_window_error_m": float(np.mean(e[tail])) if n else None,
        "steady_state_offset_m": (float(np.mean(e[tail])) if n and (last is None or last["settling_time_s"] is not None)
                                  else None),
        # the plane's actual angle (after servo lag and rate limit); the command's is beside it
        "max_abs_delta_rad": float(np.max(np.abs(s["delta_rad"]))) if n else None,
        "max_abs_delta_cmd_rad": float(np.max(np.abs(s["delta_cmd_rad"]))) if n else None,
        "max_abs_delta_rate_rad_s": float(np.max(np.abs(s["delta_rate_rad_s"][1:]))) if n > 1 else 0.0,
        "max_abs_theta_rad": float(np.max(np.abs(s["pitch_rad"]))) if n else None,
        "active_constraint_fraction": float(np.mean(active)) if n else 0.0,
        "constraint_violations": violations,
        "max_epsilon": float(np.max(s["epsilon"])) if n else 0.0,
        "qp_status_counts": status_counts,
        "solve_time_ms_median": float(np.median(solve_ms)) if n else None,
        "solve_time_ms_p99": float(np.percentile(solve_ms, 99)) if n else None,
        "controller_step_ms_median": float(np.median(s["step_wall_s"]) * 1e3) if n else None,
        "controller_step_ms_p99": float(np.percentile(s["step_wall_s"], 99) * 1e3) if n else None,
        "wall_time_s": result.wall_time_s,
        "error": result.error,
    }
    if last is None:
        metrics["settling_time_s"] = []
    metrics.update(prediction_errors(result))
    metrics.update(model_replay_errors(result))
    return metrics


def bound_chatter(constrained: RunResult, unconstrained: RunResult, theta_bound: float, t_from: float = 0.0,
                  margin: float = 0.02) -> dict[str, Any]:
    """Plane chatter while pitch rides its bound (issue 9's criterion).

    The window: from the first to the last sample at or after ``t_from`` (s) where the
    constrained run's |theta| >= (1 - margin) * theta_bound (rad). Over it, for both runs:
    the number of sign changes of the plane rate (moves below 1e-9 rad ignored) and the
    total variation sum |delta(k+1) - delta(k)| of the plane command (rad); ratios are
    constrained over unconstrained (the criterion: both <= 1.5).
    """
    t, th = constrained.signals["t"], constrained.signals["pitch_rad"]
    idx = np.flatnonzero((t >= t_from) & (np.abs(th) >= (1.0 - margin) * theta_bound))
    out: dict = {"window_s": None, "n_samples": int(idx.size)}
    if not idx.size:
        return out
    win = slice(int(idx[0]), int(idx[-1]) + 1)
    out["window_s"] = [float(t[idx[0]]), float(t[idx[-1]])]
    for name, res in (("constrained", constrained), ("unconstrained", unconstrained)):
        dd = np.diff(res.signals["delta_cmd_rad"][win])
        sg = np.sign(dd[np.abs(dd) > 1e-9])
        out[name] = {"rate_sign_changes": int(np.sum(sg[1:] != sg[:-1])),
                     "total_variation_rad": float(np.sum(np.abs(dd)))}
    c, u = out["constrained"], out["unconstrained"]
    out["sign_change_ratio"] = c["rate_sign_changes"] / max(u["rate_sign_changes"], 1)
    out["total_variation_ratio"] = c["total_variation_rad"] / max(u["total_variation_rad"], 1e-12)
    return out
