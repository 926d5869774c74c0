"""Calibrate the vehicle's physical parameters so its linearisation at U = 5 m/s comes as
close to the paper's eq. 13 as plausible physics allows, and measure what is left.

    python experiments/calibrate_vehicle.py --out runs/calibration [--starts 8] [--seed 0]

Steps (all numbers into ``--out``):

1. Fit (``auvsim.calibration.calibrate``): bounded least squares over the physical
   parameters of ``CALIBRATION_PARAMETERS`` (bounds and their reasons in the report) of the
   closed-form linearisation, residuals = log-ratios of the 8 physical entries of (A, B)
   and of the 3 characteristic-polynomial coefficients (the poles). An equal-weight fit and
   the best fit at fixed lengths are reported beside it.
2. Confirmation: the best design is written into a copy of ``models/auv.xml``
   (``model/auv.xml``, ``model/scene.xml``), compiled, trimmed and linearised with the
   MuJoCo route of ``auvsim.linearize``; its (A, B) are compared with the closed form and
   with eq. 13.
3. What eq. 13 demands: the force derivatives eq. 13 would need from the fitted vehicle's
   mass matrix, against those the vehicle has.
4. Off-nominal mismatch of the calibrated MuJoCo vehicle against eq. 13: speed 3-7 m/s
   (against eq. 13 as printed and eq. 13 carried to U by eq. 5), pitch offset, buoyancy offset.

Outputs: ``report.md``, ``calibration.json``, ``offnominal.json``, ``fit.png``,
``offnominal.png``, ``model/``, ``config.toml``, ``provenance.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


SPEED = 5.0
DEPTH = 20.0
SPEEDS = (3.0, 4.0, 5.0, 6.0, 7.0)
PITCH_OFFSETS_DEG = (-10.0, -5.0, 0.0, 5.0, 10.0)
BUOYANCY_OFFSETS = (-0.01, -0.005, 0.0, 0.005, 0.01)  # net buoyancy / weight
LENGTHS = (1.6, 2.5, 3.5, 4.5, 6.0)


def _parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--starts", type=int, default=8, help="multi-start count of the fit (default 8)")
    p.add_argument("--seed", type=int, default=0, help="seed of the multi-start draws (default 0)")
    p.add_argument("--pole-weight", type=float, default=1.0,
                   help="weight of the characteristic-polynomial residuals (default 1)")
    p.add_argument("--io-weight", type=float, default=4.0,
                   help="weight of the frequency-response residuals (default 4)")
    p.add_argument("--skip-offnominal", action="store_true", help="fit and confirmation only")
    a = p.parse_args(argv)
    if a.starts < 1:
        p.error("--starts must be >= 1")
    if a.pole_weight < 0:
        p.error("--pole-weight must be >= 0")
    if a.io_weight < 0:
        p.error("--io-weight must be >= 0")
    return a


def mismatch(A, B, A_ref, B_ref, floor: float = 0.1) -> dict:
    """Mismatch of a marine (A, B) against a reference, in the calibration's own measure.

    ``rms`` is the root-mean-square symlog residual over the 11 calibration features (8
    entries + 3 characteristic-polynomial coefficients, floors from the reference), i.e.
    roughly the RMS natural-log ratio; ``max_abs`` its largest term; ``ratios`` the plain
    model / reference ratios of the features.
    """
    import numpy as np

    from auvsim.calibration import FEATURE_NAMES, calibration_features, frequency_responses, symlog

    f, fr = calibration_features(A, B), calibration_features(A_ref, B_ref)
    s = floor * np.abs(fr)
    r = symlog(f, s) - symlog(fr, s)
    lr = np.log(frequency_responses(A, B) / frequency_responses(A_ref, B_ref))
    return {"rms": float(np.sqrt(np.mean(r ** 2))), "max_abs": float(np.max(np.abs(r))),
            "io_rms_gain": float(np.sqrt(np.mean(lr.real ** 2))),
            "io_rms_phase_deg": float(np.degrees(np.sqrt(np.mean(lr.imag ** 2)))),
            "io_gain_log_ratio": {"theta/delta": lr[0].real.tolist(), "z/delta": lr[1].real.tolist()},
            "io_phase_deg": {"theta/delta": np.degrees(lr[0].imag).tolist(),
                             "z/delta": np.degrees(lr[1].imag).tolist()},
            "residuals": dict(zip(FEATURE_NAMES, r.tolist())),
            "ratios": dict(zip(FEATURE_NAMES, (f / fr).tolist()))}


def _poles(A) -> list:
    import numpy as np

    return [[float(p.real), float(p.imag)] for p in np.sort_complex(np.linalg.eigvals(A))]


def _offnominal(scene: Path, A13, B13) -> dict:
    import numpy as np

    from auvsim.linearize import linearize_at_state, linearize_vehicle, scale_eq13_to_speed
    from auvsim.trim import TrimError
    from auvsim.vehicle import Vehicle, VehicleVariant

    res: dict = {"speed": [], "pitch": [], "buoyancy": []}
    v = Vehicle(scene=scene)
    for U in SPEEDS:
        lin = linearize_vehicle(v, U, DEPTH)
        A5, B5 = scale_eq13_to_speed(A13, B13, U)
        res["speed"].append({"speed_mps": U, "vs_eq13": mismatch(lin.A, lin.B, A13, B13),
                             "vs_eq13_at_U": mismatch(lin.A, lin.B, A5, B5),
                             "A": lin.A.tolist(), "B": lin.B.ravel().tolist(), "poles": _poles(lin.A),
                             "trim": {"delta_rad": lin.trim.delta_rad, "pitch_rad": lin.trim.pitch_rad,
                                      "thrust_N": lin.trim.thrust_N}})
    tr = v.trim(SPEED, DEPTH)
    for deg in PITCH_OFFSETS_DEG:
        th = np.radians(deg)
        v.set_state_frd(DEPTH, th, [SPEED, 0, 0, 0, 0, 0], delta_rad=tr.delta_rad, thrust_N=tr.thrust_N)
        lin = linearize_at_state(v)
        res["pitch"].append({"pitch_deg": deg, "vs_eq13": mismatch(lin.A, lin.B, A13, B13),
                             "A": lin.A.tolist(), "B": lin.B.ravel().tolist(), "poles": _poles(lin.A),
                             "rate_at_point": lin.trim_residual.tolist()})
    weight = v.weight_N
    for frac in BUOYANCY_OFFSETS:
        vb = Vehicle(VehicleVariant(net_buoyancy_N=frac * weight), scene=scene)
        row = {"net_buoyancy_over_weight": frac, "net_buoyancy_N": frac * weight}
        try:
            lin = linearize_vehicle(vb, SPEED, DEPTH)
        except (TrimError, ValueError) as exc:
            row["error"] = str(exc)
        else:
            row.update({"vs_eq13": mismatch(lin.A, lin.B, A13, B13), "A": lin.A.tolist(),
                        "B": lin.B.ravel().tolist(), "poles": _poles(lin.A),
                        "trim": {"delta_rad": lin.trim.delta_rad, "pitch_rad": lin.trim.pitch_rad}})
        res["buoyancy"].append(row)
    return res


def _plot_fit(cal, alternative, default_feats, target, path: Path) -> None:
    """Bars of log10 |model / eq. 13| per feature; hatched bars: the sign is wrong."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from auvsim.calibration import FEATURE_NAMES

    x = np.arange(len(FEATURE_NAMES))
    fig, ax = plt.subplots(figsize=(10, 4.5))
    wdt = 0.27
    series = (("REMUS-100 baseline (models/auv.xml before calibration)", default_feats),
              ("fit without frequency response (equal entry weights)", alternative.fit.entries_fit),
              ("calibrated (default objective)", cal.fit.entries_fit))
    for k, (lab, f) in enumerate(series):
        ratio = np.asarray(f) / target
        bars = ax.bar(x + (k - 1) * wdt, np.log10(np.abs(ratio)), wdt, label=lab)
        for bar, r in zip(bars, ratio):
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


def _plot_offnominal(off: dict, path: Path) -> None:
    """Top: RMS log-ratio over the 11 features; bottom: RMS ln gain ratio of theta/delta and
    z/delta over 0.2-5 rad/s (what the eq. 13 controller sees)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    import numpy as np

    from auvsim.calibration import (
        CALIBRATION_FIXED,
        CALIBRATION_PARAMETERS,
        FEATURE_NAMES,
        AUVDesign,
        actuator_sizing,
        calibrate,
        calibration_features,
        eq13_required_forces,
        geometry_from_model,
        write_design_scene,
    )
    from auvsim.linearize import linearize_vehicle, summarize
    from auvsim.provenance import write_provenance
    from auvsim.vehicle import Vehicle
    from mpc.model import PAPER_A, PAPER_B

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    A13, B13 = np.array(PAPER_A), np.array(PAPER_B).reshape(4, 1)
    target = calibration_features(A13, B13)

    # ---- 1. fits --------------------------------------------------------------------
    base = AUVDesign(length_m=3.0, diameter_m=0.35, plane_thickness_ratio=0.5)
    cal = calibrate(A13, B13, SPEED, base=base, n_starts=args.starts, seed=args.seed,
                    pole_weight=args.pole_weight, io_weight=args.io_weight)
    alternatives = {
        "equal entry weights, no frequency response": calibrate(
            A13, B13, SPEED, base=base, n_starts=args.starts, seed=args.seed,
            pole_weight=args.pole_weight, weighting="equal", io_weight=0.0),
        "share entry weights, no frequency response": calibrate(
            A13, B13, SPEED, base=base, n_starts=args.starts, seed=args.seed,
            pole_weight=args.pole_weight, io_weight=0.0),
        "share entry weights, frequency response weight 2": calibrate(
            A13, B13, SPEED, base=base, n_starts=args.starts, seed=args.seed,
            pole_weight=args.pole_weight, io_weight=2.0),
    }
    cal0 = alternatives["equal entry weights, no frequency response"]
    by_length = []
    params_wo_L = tuple(p for p in CALIBRATION_PARAMETERS if p.name != "length_m")
    for L in LENGTHS:
        c = calibrate(A13, B13, SPEED, params=params_wo_L, base=base.replace(length_m=L, diameter_m=L / 8.0),
                      n_starts=max(2, args.starts // 2), seed=args.seed, pole_weight=args.pole_weight,
                       fixed_values={"length_m": L}, io_weight=args.io_weight)
        by_length.append({"length_m": L, "cost": c.fit.cost, "values": dict(c.fit.values),
                          "at_bound": dict(c.fit.at_bound), "poles": _poles(c.A)})
    default_vehicle = Vehicle.load("auv_ellipsoid")  # the ellipsoid calibration's own vehicle
    default_geo = geometry_from_model(default_vehicle.model)
    default_feats = calibration_features(*default_geo.state_space(SPEED))

    # ---- 2. confirmation in MuJoCo --------------------------------------------------
    sizing = actuator_sizing(cal.design, max_speed_mps=max(SPEEDS))
    scene = write_design_scene(cal.design, out / "model", thrust_max_N=round(sizing["thrust_max_N"], -1),
                               servo_scale=sizing["servo_scale"])
    vcal = Vehicle(scene=scene)
    lin = linearize_vehicle(vcal, SPEED, DEPTH)
    A_an, B_an = geometry_from_model(vcal.model).state_space(SPEED, pitch_rad=lin.trim.pitch_rad)
    an_err = float(max(np.abs(A_an - lin.A).max() / np.abs(lin.A).max(),
                       np.abs(B_an - lin.B).max() / np.abs(lin.B).max()))
    feats_mj = calibration_features(lin.A, lin.B)

    # ---- 3. what eq. 13 demands ----------------------------------------------------
    der = geometry_from_model(vcal.model).derivatives(SPEED)
    Mm = der.mass_matrix()
    need = eq13_required_forces(A13, B13, Mm)
    F = der.force_matrix()
    have = {"Z_theta": F[0, 0], "Z_w": F[0, 1], "Z_q_total": F[0, 2], "M_theta": F[1, 0],
            "M_w": F[1, 1], "M_q_total": F[1, 2], "Z_delta": der.Z_delta, "M_delta": der.M_delta,
            "lever_m": der.M_delta / der.Z_delta}
    demands = {
        "first_moment_over_heave_mass_m": {"eq13": float(-A13[1, 0] / A13[2, 0]),
                                           "vehicle": float(Mm[0, 1] / Mm[0, 0])},
        "B_q_over_B_w_per_m": {"eq13": float(B13[2, 0] / B13[1, 0]),
                               "vehicle": float(lin.B[2, 0] / lin.B[1, 0])},
        "plane_lever_over_pitch_gyration_sq_per_m": {
            "vehicle": float(abs(cal.design.plane_centre_x_m) * Mm[0, 0] / Mm[1, 1])},
        "A_wq_times_A_qw": {"eq13": float(A13[1, 2] * A13[2, 1]), "vehicle": float(lin.A[1, 2] * lin.A[2, 1])},
    }

    # ---- 4. off-nominal --------------------------------------------------------------
    off = None if args.skip_offnominal else _offnominal(scene, A13, B13)

    # ---- write ---------------------------------------------------------------------------
    def fitdict(c):
        return {"values": dict(c.fit.values), "at_bound": dict(c.fit.at_bound), "cost": c.fit.cost,
                "features_fit": dict(zip(FEATURE_NAMES, c.fit.entries_fit.tolist())),
                "residuals": dict(zip(FEATURE_NAMES, c.fit.residuals.tolist())),
                "pole_weight": c.pole_weight, "weights": c.weights.tolist(), "io_weight": c.io_weight,
                "io_gain_log_ratio": c.io_log_ratio.real.tolist(),
                "io_phase_deg": np.degrees(c.io_log_ratio.imag).tolist(), "success": c.fit.success, "message": c.fit.message,
                "nfev": c.fit.nfev, "starts": c.fit.starts, "design": {k: getattr(c.design, k) for k in
                                                                      c.design.__dataclass_fields__},
                "A": c.A.tolist(), "B": c.B.ravel().tolist(), "poles": _poles(c.A)}

    calib = {
        "speed_mps": SPEED, "depth_m": DEPTH,
        "target_features": dict(zip(FEATURE_NAMES, target.tolist())),
        "parameters": [{"name": p.name, "lower": p.lower, "upper": p.upper, "unit": p.unit, "why": p.why}
                       for p in CALIBRATION_PARAMETERS],
        "fixed": {k: {"value": v, "why": w} for k, (v, w) in CALIBRATION_FIXED.items()},
        "fit": fitdict(cal), "alternatives": {k: fitdict(v) for k, v in alternatives.items()}, "best_by_length": by_length,
        "baseline_features": dict(zip(FEATURE_NAMES, default_feats.tolist())),
        "mjcf_values": {k: v for k, v in cal.design.mjcf_values().items()},
        "actuator_sizing": sizing,
        "mujoco": {"A": lin.A.tolist(), "B": lin.B.ravel().tolist(), "poles": _poles(lin.A),
                   "features": dict(zip(FEATURE_NAMES, feats_mj.tolist())),
                   "analytic_vs_mujoco_max_rel": an_err, "trim": lin.as_dict()["trim"],
                   "summary": summarize(lin.A, lin.B).as_dict(),
                   "vs_eq13": mismatch(lin.A, lin.B, A13, B13)},
        "baseline_vs_eq13": mismatch(*default_geo.state_space(SPEED), A13, B13),
        "eq13_summary": summarize(A13, B13).as_dict(),
        "demands": demands, "eq13_needs_from_this_mass_matrix": {k: float(v) for k, v in need.items()},
        "vehicle_has": {k: float(v) for k, v in have.items()},
        "mass_matrix_wq": Mm.tolist(),
    }
    (out / "calibration.json").write_text(json.dumps(calib, indent=2, default=float) + "\n")
    if off is not None:
        (out / "offnominal.json").write_text(json.dumps(off, indent=2) + "\n")
        _plot_offnominal(off, out / "offnominal.png")
    _plot_fit(cal, cal0, default_feats, target, out / "fit.png")

    L = ["# Calibration of the vehicle against eq. 13", ""]
    L.append(f"Fit at U = {SPEED} m/s (closed-form linearisation, then confirmed in MuJoCo): bounded "
             f"least squares over the physical parameters below of (i) log-ratios (symlog, floor 10 %) of "
             f"the 8 physical entries of (A, B), each weighted by its dynamical share of its row in "
             f"eq. 13's own pulse response (weights^2 = " + ", ".join(f"{w * w:.3f}" for w in cal.weights[:8]) +
             f"), (ii) log-ratios of the 3 characteristic-polynomial coefficients (the poles; total "
             f"weight {cal.pole_weight:g}), (iii) complex log-ratios of theta/delta and z/delta at "
             f"0.2, 0.5, 1, 2, 5 rad/s (total weight {cal.io_weight:g}); {cal.fit.starts} starts "
             f"(seed {args.seed}). Alternatives with other weights are listed below.")
    L.append("")
    L.append("## Parameters")
    L.append("")
    L.append("| parameter | lower | upper | fit | at bound | equal-weight fit | why these bounds |")
    L.append("|---|---|---|---|---|---|---|")
    for p in CALIBRATION_PARAMETERS:
        L.append(f"| {p.name} ({p.unit}) | {p.lower:g} | {p.upper:g} | {cal.fit.values[p.name]:.4g} | "
                 f"{cal.fit.at_bound[p.name] or '-'} | {cal0.fit.values[p.name]:.4g} | {p.why} |")
    for k, (v, w) in CALIBRATION_FIXED.items():
        L.append(f"| {k} (fixed) | | | {v:g} | | | {w} |")
    d = cal.design
    L.append("")
    L.append(f"Design: L = {d.length_m:.3f} m, D = {d.diameter_m:.3f} m, mass {1025 * d.volume_m3():.1f} kg, "
             f"BG = {d.bg_m * 1000:.1f} mm, plane halves {2 * d.plane_semichord_m:.3f} m chord x "
             f"{d.plane_semispan_m:.3f} m semi-span (total area {2 * np.pi * d.plane_semichord_m * d.plane_semispan_m:.4f} m^2) "
             f"at x = {d.hinge_x_m:.3f} m; thruster range 0-{round(sizing['thrust_max_N'], -1):g} N, "
             f"servo x{sizing['servo_scale']:.3g} (kp, kv, armature).")
    L.append("")
    L.append("## Residual per feature (U = 5 m/s)")
    L.append("")
    L.append("| feature | eq. 13 | fit (analytic) | MuJoCo (calibrated) | ratio MuJoCo / eq. 13 | "
             "log-ratio residual | equal-weight fit | REMUS baseline |")
    L.append("|---|---|---|---|---|---|---|---|")
    for k, n in enumerate(FEATURE_NAMES):
        L.append(f"| {n} | {target[k]:.4g} | {cal.fit.entries_fit[k]:.4g} | {feats_mj[k]:.4g} | "
                 f"{feats_mj[k] / target[k]:.3g} | {cal.fit.residuals[k]:+.3f} | "
                 f"{cal0.fit.entries_fit[k]:.4g} | {default_feats[k]:.4g} |")
    L.append("")
    L.append(f"Cost 0.5 sum r^2: default fit {cal.fit.cost:.3f}, equal-weight fit {cal0.fit.cost:.3f} "
             f"(its own measure), RMS log-ratio mismatch of the calibrated MuJoCo vehicle "
             f"{calib['mujoco']['vs_eq13']['rms']:.3f} vs {calib['baseline_vs_eq13']['rms']:.3f} for the "
             f"REMUS-100 baseline.")
    L.append("")
    L.append("Poles (1/s): eq. 13 " + ", ".join(f"{a:.3g}{b:+.3g}j" for a, b in _poles(A13)) +
             "; calibrated MuJoCo " + ", ".join(f"{a:.3g}{b:+.3g}j" for a, b in _poles(lin.A)) +
             "; equal-weight fit " + ", ".join(f"{a:.3g}{b:+.3g}j" for a, b in _poles(cal0.A)) + ".")
    L.append("")
    L.append(f"Closed form vs MuJoCo linearisation of the written model: max relative difference {an_err:.2e}. "
             f"Trim: plane {lin.trim.delta_rad:.3g} rad, pitch {lin.trim.pitch_rad:.3g} rad, thrust "
             f"{lin.trim.thrust_N:.4g} N.")
    L.append("")
    L.append("Frequency response of the fit against eq. 13 (ln of the gain ratio / phase difference in deg) at "
             "0.2, 0.5, 1, 2, 5 rad/s: theta/delta " +
             ", ".join(f"{g:+.2f}/{np.degrees(p):+.0f}" for g, p in zip(cal.io_log_ratio[0].real, cal.io_log_ratio[0].imag)) +
             "; z/delta " + ", ".join(f"{g:+.2f}/{np.degrees(p):+.0f}" for g, p in zip(cal.io_log_ratio[1].real, cal.io_log_ratio[1].imag)) + ".")
    L.append("")
    L.append("## Other weightings")
    L.append("")
    L.append("| weighting | L (m) | D (m) | plane span/D | B[q] ratio | theta/delta gain ln-ratio (0.2..5 rad/s) | poles |")
    L.append("|---|---|---|---|---|---|---|")
    for name, c in {**alternatives, "default (this calibration)": cal}.items():
        L.append(f"| {name} | {c.design.length_m:.3g} | {c.design.diameter_m:.3g} | "
                 f"{2 * c.design.plane_semispan_m / c.design.diameter_m:.2g} | "
                 f"{c.fit.entries_fit[7] / target[7]:.3g} | " +
                 ", ".join(f"{g:+.2f}" for g in c.io_log_ratio[0].real) + " | " +
                 ", ".join(f"{a:.3g}{b:+.3g}j" for a, b in _poles(c.A)) + " |")
    L.append("")
    L.append("## Best fit at fixed length")
    L.append("")
    L.append("| L (m) | cost | parameters at a bound | poles |")
    L.append("|---|---|---|---|")
    for r in by_length:
        ab = ", ".join(f"{k} ({v})" for k, v in r["at_bound"].items() if v) or "-"
        L.append(f"| {r['length_m']:g} | {r['cost']:.3f} | {ab} | " +
                 ", ".join(f"{a:.3g}{b:+.3g}j" for a, b in r["poles"]) + " |")
    L.append("")
    L.append("## What eq. 13 demands of this vehicle")
    L.append("")
    L.append("Force derivatives eq. 13 implies for the calibrated vehicle's mass matrix "
             "(F = M [A; B] rows w, q; dimensional, Z in N per unit state, M in N m):")
    L.append("")
    L.append("| derivative | eq. 13 needs | vehicle has |")
    L.append("|---|---|---|")
    for k in need:
        L.append(f"| {k} | {need[k]:.4g} | {have[k]:.4g} |")
    L.append("")
    for k, v in demands.items():
        L.append(f"- {k}: " + ", ".join(f"{a} {b:.4g}" for a, b in v.items()))
    if off is not None:
        L.append("")
        L.append("## Off-nominal mismatch of the calibrated MuJoCo vehicle")
        L.append("")
        L.append("RMS log-ratio over the 11 features (0 = eq. 13 exactly; 0.69 = a factor 2 on average).")
        L.append("")
        L.append("Columns: RMS log-ratio over the 11 features; RMS ln gain ratio and RMS phase error of "
                 "theta/delta and z/delta over 0.2-5 rad/s; against eq. 13 as printed (U = 5 m/s) and, "
                 "for the speed sweep, against eq. 13 carried to U by eq. 5.")
        L.append("")
        L.append("| operating point | features vs eq. 13 | gain vs eq. 13 | phase (deg) vs eq. 13 | "
                 "features vs eq. 13 at U | gain vs eq. 13 at U | poles (1/s) |")
        L.append("|---|---|---|---|---|---|---|")

        def row(label, r, r_u=None):
            m_ = r["vs_eq13"]
            cells = [f"{m_['rms']:.3f}", f"{m_['io_rms_gain']:.3f}", f"{m_['io_rms_phase_deg']:.1f}"]
            cells += ([f"{r_u['rms']:.3f}", f"{r_u['io_rms_gain']:.3f}"] if r_u else ["", ""])
            return (f"| {label} | " + " | ".join(cells) + " | " +
                    ", ".join(f"{a:.3g}{b:+.3g}j" for a, b in r["poles"]) + " |")

        for r in off["speed"]:
            L.append(row(f"U = {r['speed_mps']:g} m/s", r, r["vs_eq13_at_U"]))
        for r in off["pitch"]:
            L.append(row(f"pitch {r['pitch_deg']:+g} deg", r))
        for r in off["buoyancy"]:
            if "error" in r:
                L.append(f"| net buoyancy {100 * r['net_buoyancy_over_weight']:+g} % W | no trim: {r['error']} | | | | | |")
            else:
                L.append(row(f"net buoyancy {100 * r['net_buoyancy_over_weight']:+g} % W", r))
        L.append("")
        L.append("![off-nominal](offnominal.png)")
    L.append("")
    L.append("![fit](fit.png)")
    (out / "report.md").write_text("\n".join(L) + "\n")

    write_provenance(out, {"speed_mps": SPEED, "depth_m": DEPTH, "starts": args.starts,
                           "pole_weight": args.pole_weight, "speeds": list(SPEEDS),
                           "pitch_offsets_deg": list(PITCH_OFFSETS_DEG),
                           "buoyancy_offsets": list(BUOYANCY_OFFSETS), "lengths_m": list(LENGTHS),
                           "source_scene": str(default_vehicle.scene_path)}, seed=args.seed, argv=sys.argv)
    print(f"wrote {out / 'report.md'}")
    return 0


if __name__ == "__main__":
    from auvsim.cli import guarded  # one-line errors naming the option or file, exit codes, --debug

    raise SystemExit(guarded(main))
