"""Reports and figures of the model studies: the calibration against eq. 13
(``experiments/calibrate_vehicle.py``) and the linearisation comparison
(``experiments/compare_linearization.py``).

The numbers come from :mod:`auvsim.plant.calibration.study` and
:mod:`auvsim.plant.linearization_study`; this module only lays them out: ``report.md``,
the JSON records and the PNG figures (matplotlib on the Agg backend, no display needed).
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy import signal  # noqa: E402

from auvsim.plant.calibration.eq13_fit import CALIBRATION_FIXED, CALIBRATION_PARAMETERS  # noqa: E402
from auvsim.plant.calibration.features import FEATURE_NAMES, mismatch  # noqa: E402
from auvsim.plant.calibration.study import CalibrationStudy, calibration_record, poles  # noqa: E402
from auvsim.plant.linearization_study import LinearizationComparison, matrices_record  # noqa: E402

__all__ = ["bode_figure", "calibration_report", "comparison_report", "fit_figure", "offnominal_figure",
           "step_figure", "write_calibration_study", "write_comparison"]


# ------------------------------------------------------------------ calibration against eq. 13
def fit_figure(cal, alternative, default_feats, target, path: Path) -> None:
    """Bars of log10 |model / eq. 13| per feature; hatched bars: the sign is wrong.

    Args:
        cal: the calibration (default objective); alternative: the equal-weight one.
        default_feats: (11,) the baseline vehicle's features; target: (11,) eq. 13's.
        path: the PNG to write.
    """
    x = np.arange(len(FEATURE_NAMES))
    fig, ax = plt.subplots(figsize=(10, 4.5))
    wdt = 0.27
    series = (("REMUS-100 baseline (models/auv.xml before calibration)", default_feats),
              ("fit without frequency response (equal entry weights)", alternative.fit.entries_fit),
              ("calibrated (default objective)", cal.fit.entries_fit))
    for k, (lab, f) in enumerate(series):
        ratio = np.asarray(f) / target
        bars = ax.bar(x + (k - 1) * wdt, np.log10(np.abs(ratio)), wdt, label=lab)
        for bar, r in zip(bars, ratio, strict=False):
            if r < 0:
                bar.set_hatch("//")
                bar.set_edgecolor("k")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(x, FEATURE_NAMES, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("log10 |model / eq. 13|")
    ax.set_title("per-feature mismatch at U = 5 m/s (0 = eq. 13; hatched: wrong sign)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def offnominal_figure(off: dict, path: Path) -> None:
    """Top: RMS log-ratio over the 11 features; bottom: RMS ln gain ratio of theta/delta and
    z/delta over 0.2-5 rad/s (what the eq. 13 controller sees)."""
    fig, axs = plt.subplots(2, 3, figsize=(12, 6.5), sharey="row", sharex="col")
    sweeps = (("speed", "speed_mps", "speed (m/s)", 1.0),
              ("pitch", "pitch_deg", "pitch offset (deg), U = 5 m/s", 1.0),
              ("buoyancy", "net_buoyancy_over_weight", "net buoyancy (% of weight), U = 5 m/s", 100.0))
    for col, (key, xk, xlabel, xs) in enumerate(sweeps):
        rows = [r for r in off[key] if "vs_eq13" in r]
        x = [xs * r[xk] for r in rows]
        for row, metric in enumerate(("rms", "io_rms_gain")):
            ax = axs[row, col]
            ax.plot(x, [r["vs_eq13"][metric] for r in rows], "o-", label="vs eq. 13 (U = 5)")
            if key == "speed":
                ax.plot(x, [r["vs_eq13_at_U"][metric] for r in rows], "s--",
                        label="vs eq. 13 carried to U (eq. 5)")
            ax.grid(alpha=0.3)
        axs[1, col].set_xlabel(xlabel)
    axs[0, 0].set_ylabel("features: RMS log-ratio")
    axs[1, 0].set_ylabel("theta/delta, z/delta: RMS ln gain ratio")
    axs[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def calibration_report(s: CalibrationStudy) -> str:
    """``report.md`` of the calibration study: parameters, residuals, alternatives, fixed
    lengths, what eq. 13 demands, the off-nominal table."""
    L = ["# Calibration of the vehicle against eq. 13", ""]
    L += _fit_description(s)
    L += _parameters_section(s)
    L += _residuals_section(s)
    L += _alternatives_section(s)
    L += _demands_section(s)
    if s.offnominal is not None:
        L += _offnominal_section(s.offnominal)
    L.append("")
    L.append("![fit](fit.png)")
    return "\n".join(L) + "\n"


def _pole_list(pairs: Iterable[Sequence[float]]) -> str:
    """Poles as ``re+imj`` separated by commas (``pairs``: (real, imaginary) of each, 1/s)."""
    return ", ".join(f"{a:.3g}{b:+.3g}j" for a, b in pairs)


def _fit_description(s: CalibrationStudy) -> list[str]:
    """The paragraph saying what the fit minimises."""
    cfg, cal = s.config, s.cal
    return [f"Fit at U = {cfg.speed_mps} m/s (closed-form linearisation, then confirmed in MuJoCo): bounded "
            f"least squares over the physical parameters below of (i) log-ratios (symlog, floor 10 %) of "
            f"the 8 physical entries of (A, B), each weighted by its dynamical share of its row in "
            f"eq. 13's own pulse response (weights^2 = " + ", ".join(f"{w * w:.3f}" for w in cal.weights[:8]) +
            f"), (ii) log-ratios of the 3 characteristic-polynomial coefficients (the poles; total "
            f"weight {cal.pole_weight:g}), (iii) complex log-ratios of theta/delta and z/delta at "
            f"0.2, 0.5, 1, 2, 5 rad/s (total weight {cal.io_weight:g}); {cal.fit.starts} starts "
            f"(seed {cfg.seed}). Alternatives with other weights are listed below.", ""]


def _parameters_section(s: CalibrationStudy) -> list[str]:
    """## Parameters: each fitted parameter with its bounds and fit, the fixed ones, the design."""
    cal, cal0, sizing = s.cal, s.equal_weight, s.sizing
    L = ["## Parameters", "",
         "| parameter | lower | upper | fit | at bound | equal-weight fit | why these bounds |",
         "|---|---|---|---|---|---|---|"]
    for p in CALIBRATION_PARAMETERS:
        L.append(f"| {p.name} ({p.unit}) | {p.lower:g} | {p.upper:g} | {cal.fit.values[p.name]:.4g} | "
                 f"{cal.fit.at_bound[p.name] or '-'} | {cal0.fit.values[p.name]:.4g} | {p.why} |")
    for k, (v, w) in CALIBRATION_FIXED.items():
        L.append(f"| {k} (fixed) | | | {v:g} | | | {w} |")
    d = cal.design
    L.append("")
    L.append(f"Design: L = {d.length_m:.3f} m, D = {d.diameter_m:.3f} m, mass {1025 * d.volume_m3():.1f} kg, "
             f"BG = {d.bg_m * 1000:.1f} mm, plane halves {2 * d.plane_semichord_m:.3f} m chord x "
             f"{d.plane_semispan_m:.3f} m semi-span "
             f"(total area {2 * np.pi * d.plane_semichord_m * d.plane_semispan_m:.4f} m^2) "
             f"at x = {d.hinge_x_m:.3f} m; thruster range 0-{round(sizing['thrust_max_N'], -1):g} N, "
             f"servo x{sizing['servo_scale']:.3g} (kp, kv, armature).")
    L.append("")
    return L


def _residuals_section(s: CalibrationStudy) -> list[str]:
    """## Residual per feature, the costs, the poles, the closed form against MuJoCo and the
    frequency response of the fit."""
    cal, cal0, lin, target, feats_mj = s.cal, s.equal_weight, s.lin, s.target, s.features_mujoco
    mujoco_vs_eq13 = mismatch(lin.A, lin.B, s.target_A, s.target_B)["rms"]
    baseline_vs_eq13 = mismatch(s.baseline_A, s.baseline_B, s.target_A, s.target_B)["rms"]
    L = ["## Residual per feature (U = 5 m/s)", "",
         "| feature | eq. 13 | fit (analytic) | MuJoCo (calibrated) | ratio MuJoCo / eq. 13 | "
         "log-ratio residual | equal-weight fit | REMUS baseline |",
         "|---|---|---|---|---|---|---|---|"]
    for i, n in enumerate(FEATURE_NAMES):
        L.append(f"| {n} | {target[i]:.4g} | {cal.fit.entries_fit[i]:.4g} | {feats_mj[i]:.4g} | "
                 f"{feats_mj[i] / target[i]:.3g} | {cal.fit.residuals[i]:+.3f} | "
                 f"{cal0.fit.entries_fit[i]:.4g} | {s.baseline_features[i]:.4g} |")
    L.append("")
    L.append(f"Cost 0.5 sum r^2: default fit {cal.fit.cost:.3f}, equal-weight fit {cal0.fit.cost:.3f} "
             f"(its own measure), RMS log-ratio mismatch of the calibrated MuJoCo vehicle "
             f"{mujoco_vs_eq13:.3f} vs {baseline_vs_eq13:.3f} for the "
             f"REMUS-100 baseline.")
    L.append("")
    L.append("Poles (1/s): eq. 13 " + _pole_list(poles(s.target_A)) +
             "; calibrated MuJoCo " + _pole_list(poles(lin.A)) +
             "; equal-weight fit " + _pole_list(poles(cal0.A)) + ".")
    L.append("")
    L.append(f"Closed form vs MuJoCo linearisation of the written model: max relative difference "
             f"{s.analytic_vs_mujoco:.2e}. "
             f"Trim: plane {lin.trim.delta_rad:.3g} rad, pitch {lin.trim.pitch_rad:.3g} rad, thrust "
             f"{lin.trim.thrust_N:.4g} N.")
    L.append("")
    L.append("Frequency response of the fit against eq. 13 (ln of the gain ratio / phase difference in deg) at "
             "0.2, 0.5, 1, 2, 5 rad/s: theta/delta " +
             ", ".join(f"{g:+.2f}/{np.degrees(p):+.0f}" for g, p in zip(cal.io_log_ratio[0].real,
                                                                        cal.io_log_ratio[0].imag, strict=False)) +
             "; z/delta " + ", ".join(f"{g:+.2f}/{np.degrees(p):+.0f}"
                                      for g, p in zip(cal.io_log_ratio[1].real, cal.io_log_ratio[1].imag, strict=False))
             + ".")
    L.append("")
    return L


def _alternatives_section(s: CalibrationStudy) -> list[str]:
    """## Other weightings and ## Best fit at fixed length."""
    target = s.target
    L = ["## Other weightings", "",
         "| weighting | L (m) | D (m) | plane span/D | B[q] ratio "
         "| theta/delta gain ln-ratio (0.2..5 rad/s) | poles |",
         "|---|---|---|---|---|---|---|"]
    for name, c in {**s.alternatives, "default (this calibration)": s.cal}.items():
        L.append(f"| {name} | {c.design.length_m:.3g} | {c.design.diameter_m:.3g} | "
                 f"{2 * c.design.plane_semispan_m / c.design.diameter_m:.2g} | "
                 f"{c.fit.entries_fit[7] / target[7]:.3g} | " +
                 ", ".join(f"{g:+.2f}" for g in c.io_log_ratio[0].real) + " | " +
                 _pole_list(poles(c.A)) + " |")
    L += ["", "## Best fit at fixed length", "",
          "| L (m) | cost | parameters at a bound | poles |",
          "|---|---|---|---|"]
    for r in s.by_length:
        ab = ", ".join(f"{k} ({v})" for k, v in r["at_bound"].items() if v) or "-"
        L.append(f"| {r['length_m']:g} | {r['cost']:.3f} | {ab} | " + _pole_list(r["poles"]) + " |")
    L.append("")
    return L


def _demands_section(s: CalibrationStudy) -> list[str]:
    """## What eq. 13 demands of this vehicle: the force derivatives it needs against those
    the vehicle has, and the ratios it implies."""
    need, have = s.need, s.have
    L = ["## What eq. 13 demands of this vehicle", "",
         "Force derivatives eq. 13 implies for the calibrated vehicle's mass matrix "
         "(F = M [A; B] rows w, q; dimensional, Z in N per unit state, M in N m):", "",
         "| derivative | eq. 13 needs | vehicle has |",
         "|---|---|---|"]
    for k in need:
        L.append(f"| {k} | {need[k]:.4g} | {have[k]:.4g} |")
    L.append("")
    for name, demand in s.demands.items():
        L.append(f"- {name}: " + ", ".join(f"{a} {b:.4g}" for a, b in demand.items()))
    return L


def _offnominal_section(off: dict) -> list[str]:
    """## Off-nominal mismatch: one row per operating point of the speed, pitch and buoyancy sweeps."""
    L = ["", "## Off-nominal mismatch of the calibrated MuJoCo vehicle", "",
         "RMS log-ratio over the 11 features (0 = eq. 13 exactly; 0.69 = a factor 2 on average).", "",
         "Columns: RMS log-ratio over the 11 features; RMS ln gain ratio and RMS phase error of "
         "theta/delta and z/delta over 0.2-5 rad/s; against eq. 13 as printed (U = 5 m/s) and, "
         "for the speed sweep, against eq. 13 carried to U by eq. 5.", "",
         "| operating point | features vs eq. 13 | gain vs eq. 13 | phase (deg) vs eq. 13 | "
         "features vs eq. 13 at U | gain vs eq. 13 at U | poles (1/s) |",
         "|---|---|---|---|---|---|---|"]
    for r in off["speed"]:
        L.append(_offnominal_row(f"U = {r['speed_mps']:g} m/s", r, r["vs_eq13_at_U"]))
    for r in off["pitch"]:
        L.append(_offnominal_row(f"pitch {r['pitch_deg']:+g} deg", r))
    for r in off["buoyancy"]:
        if "error" in r:
            L.append(f"| net buoyancy {100 * r['net_buoyancy_over_weight']:+g} % W "
                     f"| no trim: {r['error']} | | | | | |")
        else:
            L.append(_offnominal_row(f"net buoyancy {100 * r['net_buoyancy_over_weight']:+g} % W", r))
    L.append("")
    L.append("![off-nominal](offnominal.png)")
    return L


def _offnominal_row(label: str, r: dict, r_u: dict | None = None) -> str:
    """One row of the off-nominal table (``r_u``: the comparison with eq. 13 carried to U)."""
    m_ = r["vs_eq13"]
    cells = [f"{m_['rms']:.3f}", f"{m_['io_rms_gain']:.3f}", f"{m_['io_rms_phase_deg']:.1f}"]
    cells += ([f"{r_u['rms']:.3f}", f"{r_u['io_rms_gain']:.3f}"] if r_u else ["", ""])
    return f"| {label} | " + " | ".join(cells) + " | " + _pole_list(r["poles"]) + " |"


def write_calibration_study(s: CalibrationStudy, out: Path) -> None:
    """Write ``calibration.json``, ``offnominal.json`` (when the sweep ran), ``offnominal.png``,
    ``fit.png`` and ``report.md`` into ``out``."""
    (out / "calibration.json").write_text(json.dumps(calibration_record(s), indent=2, default=float) + "\n")
    if s.offnominal is not None:
        (out / "offnominal.json").write_text(json.dumps(s.offnominal, indent=2) + "\n")
        offnominal_figure(s.offnominal, out / "offnominal.png")
    fit_figure(s.cal, s.equal_weight, s.baseline_features, s.target, out / "fit.png")
    (out / "report.md").write_text(calibration_report(s))


# ------------------------------------------------------------------ linearisation against eq. 13
def bode_figure(models, path: Path, output: str, speed: float) -> None:


    idx = {"z": 3, "theta": 0}[output]
    w = np.logspace(-3, 2, 600)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True)
    for name, (A, B) in models.items():
        n = 4 if output == "z" else 3
        C = np.zeros((1, n))
        C[0, idx] = 1.0
        _, H = signal.freqresp(signal.StateSpace(A[:n, :n], np.asarray(B).reshape(4, 1)[:n], C,
                                                 np.zeros((1, 1))), w)
        ax1.semilogx(w, 20 * np.log10(np.abs(H)), label=name)
        ax2.semilogx(w, np.degrees(np.unwrap(np.angle(H))), label=name)
    unit = "m/rad" if output == "z" else "rad/rad"
    ax1.set_ylabel(f"|{output}/delta| (dB re 1 {unit})")
    ax2.set_ylabel("phase (deg)")
    ax2.set_xlabel("frequency (rad/s)")
    ax1.set_title(f"{output}/delta at U = {speed:g} m/s")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def step_figure(t, resp, path: Path, step_rad: float) -> None:


    fig, axs = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    labels = ("theta (rad)", "w (m/s)", "q (rad/s)", "z (m)")
    for k, ax in enumerate(axs.ravel()):
        for name, y in resp.items():
            ax.plot(t, y[:, k], label=name, lw=1.2, ls="--" if "nonlinear" in name else "-")
        ax.set_ylabel("d" + labels[k])
        ax.grid(alpha=0.3)
    for ax in axs[1]:
        ax.set_xlabel("t (s)")
    axs[0, 0].legend(fontsize=8)
    fig.suptitle(f"response to a {np.degrees(step_rad):.2g} deg plane step (deviation from trim)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fmt(v, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, complex) or (hasattr(v, "imag") and abs(getattr(v, "imag", 0.0)) > 0):
        return f"{v.real:.{digits}g}{v.imag:+.{digits}g}j"
    return f"{float(v):.{digits}g}"


def _cplx(v) -> str:
    v = complex(v)
    return f"{v.real:.4g}" if abs(v.imag) < 1e-12 else f"{v.real:.4g} {'+' if v.imag >= 0 else '-'} {abs(v.imag):.4g}j"


def comparison_report(c: LinearizationComparison) -> str:
    """``report.md`` of the comparison: A and B entry by entry, poles, zeros, gains, cross-checks."""
    cfg, lin, vehicle_name, scene = c.config, c.lin, c.vehicle_name, c.scene
    models, table, summaries, check = c.models, c.table, c.summaries, c.transition
    an_err, diverged = c.analytic_vs_mujoco, c.step_diverged
    names = list(models)
    others = [n for n in names if n != "eq. 13"]
    L = [f"# Vehicle linearisation vs eq. 13 (U = {cfg.speed_mps:g} m/s, depth {cfg.depth_m:g} m)", ""]
    L.append(f"Vehicle `{vehicle_name}` ({c.hydro_kind.value} model), scene `{scene}`. "
             f"Trim: thrust {lin.trim.thrust_N:.4g} N, "
             f"plane {lin.trim.delta_rad:.3g} rad, pitch {lin.trim.pitch_rad:.3g} rad "
             f"(servo setpoint {lin.trim.delta_cmd_rad:.3g} rad).")
    L.append(f"Linearisation: {lin.method} Jacobian of MuJoCo's dynamics, {lin.input_mode}; "
             f"physics step {lin.dt:g} s.")
    L.append("")
    L.append("## A and B entry by entry")
    L.append("")
    L.append("| entry | " + " | ".join(names) + " | " + " | ".join(f"rel. diff {n}" for n in others) + " |")
    L.append("|---" * (1 + len(names) + len(others)) + "|")
    for row in table:
        vals = [_fmt(row[n]) for n in names]
        rels = ["-" if row[f"rel_{n}"] is None else f"{100 * row[f'rel_{n}']:+.1f} %" for n in others]
        L.append(f"| {row['entry']} | " + " | ".join(vals) + " | " + " | ".join(rels) + " |")
    L.append("")
    L.append("Relative difference = (model - eq. 13) / |eq. 13|.")
    L.append("")
    L.append("## Poles, zeros, gains")
    L.append("")
    L.append("| quantity | " + " | ".join(names) + " |")
    L.append("|---" * (1 + len(names)) + "|")
    rows = [
        ("poles (1/s)", lambda s: ", ".join(_cplx(p) for p in s.poles)),
        ("stable (excl. depth integrator)", lambda s: str(s.stable)),
        ("zeros of z/delta (1/s)", lambda s: ", ".join(_cplx(p) for p in s.zeros_z) or "none"),
        ("leading coefficient of z/delta", lambda s: _fmt(s.gain_z)),
        ("zeros of theta/delta (1/s)", lambda s: ", ".join(_cplx(p) for p in s.zeros_theta) or "none"),
        ("leading coefficient of theta/delta", lambda s: _fmt(s.gain_theta)),
        ("steady theta per delta (rad/rad)", lambda s: _fmt(s.dc_theta_per_delta)),
        ("steady w per delta ((m/s)/rad)", lambda s: _fmt(s.dc_w_per_delta)),
        ("steady dz/dt per delta ((m/s)/rad)", lambda s: _fmt(s.dc_climb_per_delta)),
    ]
    for label, f in rows:
        L.append(f"| {label} | " + " | ".join(f(summaries[n]) for n in names) + " |")
    L.append("")
    L.append("z has an integrator (dz/dt = -U theta + w), so its steady-state gain is given as the "
             "steady depth rate per plane angle; theta/delta's DC gain is that of the "
             "(theta, w, q) block.")
    L.append("")
    L.append("## Cross-checks of the linearisation")
    L.append("")
    if an_err is not None:
        L.append(f"- Closed-form model (auvsim.plant.calibration) vs MuJoCo: max |difference| / max |entry| = "
                 f"{an_err:.2e}.")
    for label, r in check.items():
        if "error" in r:
            L.append(f"- mjd_transitionFD + matrix log at {label} ({r['dt']:g} s): not usable - {r['error']}")
        else:
            L.append(f"- mjd_transitionFD + matrix log at {label} ({r['dt']:g} s): max relative "
                     f"difference to the continuous Jacobian {r['max_rel_diff']:.3g} (first order in dt).")
    cpl = ", ".join(f"{k} {v:.1e}" for k, v in lin.coupling.items())
    L.append(f"- Coupling of the dropped states into the marine rows (relative): {cpl}.")
    L.append(f"- Marine-state rate left at trim: {np.array2string(lin.trim_residual, precision=2)}.")
    if diverged:
        L.append(f"- The nonlinear step response diverged: {diverged}")
    L.append("")
    L.append("## Figures")
    L.append("")
    L.append("![z/delta](bode_z.png)\n\n![theta/delta](bode_theta.png)\n\n![step](step.png)")
    return "\n".join(L) + "\n"


def write_comparison(c: LinearizationComparison, out: Path) -> None:
    """Write ``matrices.json``, ``bode_z.png``, ``bode_theta.png``, ``step.png`` and ``report.md`` into ``out``."""
    (out / "matrices.json").write_text(json.dumps(matrices_record(c), indent=2) + "\n")
    speed = c.config.speed_mps
    with warnings.catch_warnings():
        # scipy's tf normalisation warns about the structurally zero leading numerator terms
        # of z/delta and theta/delta (B[theta] = B[z] = 0); they are exact zeros, not noise.
        warnings.simplefilter("ignore", signal.BadCoefficients)
        bode_figure(c.plot_models, out / "bode_z.png", "z", speed)
        bode_figure(c.plot_models, out / "bode_theta.png", "theta", speed)
    step_figure(c.t, c.responses, out / "step.png", c.config.step_rad)
    (out / "report.md").write_text(comparison_report(c))
