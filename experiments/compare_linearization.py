"""Compare the MuJoCo vehicle's linearisation at trim with the paper's eq. 13.

    python experiments/compare_linearization.py --out runs/compare [--speed 5.0] [--depth 20.0]
                                                [--vehicle NAME | --scene SCENE.xml]

Writes into ``--out``: ``report.md`` (tables: A and B entry by entry with relative
differences, poles, zeros, steady-state gains, the linearisation cross-checks),
``matrices.json``, ``bode_z.png``, ``bode_theta.png``, ``step.png``, ``config.toml`` and
``provenance.json``.

Models compared: eq. 13 as printed (U = 5 m/s; at another ``--speed`` also eq. 13 carried to
that speed through eq. 5's structure), the vehicle's linearisation (continuous Jacobian of
MuJoCo's dynamics, plane angle as input, see ``auvsim.linearize``), and the closed-form
model of ``auvsim.calibration`` for the same compiled vehicle (a consistency check; ellipsoid
fluid model only).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--speed", type=float, default=5.0, help="trim speed U, m/s (default 5)")
    p.add_argument("--depth", type=float, default=20.0, help="trim depth, m (default 20)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--vehicle", default=None, help="vehicle name (a folder of models/; default: the default vehicle)")
    g.add_argument("--scene", default=None, help="scene MJCF of a vehicle outside models/")
    p.add_argument("--step-rad", type=float, default=0.005,
                   help="plane step for the step-response figure, rad (default 0.005)")
    p.add_argument("--step-duration", type=float, default=20.0, help="step response length, s")
    a = p.parse_args(argv)
    if not a.speed > 0:
        p.error("--speed must be > 0")
    if not a.depth > 1.0:
        p.error("--depth must be > 1 m (the hull must be submerged)")
    if not a.step_duration > 0:
        p.error("--step-duration must be > 0")
    return a


def _fmt(v, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, complex) or (hasattr(v, "imag") and abs(getattr(v, "imag", 0.0)) > 0):
        return f"{v.real:.{digits}g}{v.imag:+.{digits}g}j"
    return f"{float(v):.{digits}g}"


def _cplx(v) -> str:
    v = complex(v)
    return f"{v.real:.4g}" if abs(v.imag) < 1e-12 else f"{v.real:.4g} {'+' if v.imag >= 0 else '-'} {abs(v.imag):.4g}j"


def _step_responses(models, vehicle, lin, step_rad: float, duration_s: float):
    """Linear step responses of each model, and the MuJoCo vehicle's own (plane commanded)."""
    import numpy as np
    from scipy import signal

    t = np.arange(0.0, duration_s, vehicle.dt)
    out = {}
    for name, (A, B) in models.items():
        sys_ = signal.StateSpace(A, np.asarray(B).reshape(4, 1), np.eye(4), np.zeros((4, 1)))
        _, y, _ = signal.lsim(sys_, U=np.full(t.size, step_rad), T=t)
        out[name] = y
    tr = lin.trim
    vehicle.reset(depth_m=lin.depth_m, speed_mps=lin.speed_mps)
    x0 = vehicle.marine_state().x()
    vehicle.set_plane_command(tr.delta_cmd_rad + step_rad)
    ys = []
    diverged = None
    from auvsim.vehicle import VehicleDiverged

    for _ in range(t.size):
        ys.append(vehicle.marine_state().x() - x0)
        try:
            vehicle.step(1)
        except VehicleDiverged as exc:
            diverged = str(exc)
            break
    y = np.full((t.size, 4), np.nan)
    y[: len(ys)] = np.array(ys)
    out["MuJoCo (nonlinear)"] = y
    vehicle.reset(depth_m=lin.depth_m, speed_mps=lin.speed_mps)
    return t, out, diverged


def _transition_check(scene, speed: float, depth: float, lin_c) -> dict:
    """mjd_transitionFD route at the model's dt and at dt/10, against the continuous Jacobian."""
    import numpy as np

    from auvsim.linearize import linearize_vehicle
    from auvsim.vehicle import Vehicle, VehicleVariant

    res = {}
    for label, factor in (("model dt", 1.0), ("dt / 10", 0.1)):
        v = Vehicle(VehicleVariant(timestep_s=lin_c.dt * factor), scene=scene)
        ref = linearize_vehicle(v, speed, depth, method="continuous")
        try:
            lt = linearize_vehicle(v, speed, depth, method="transition")
            err = max(float(np.abs(lt.A - ref.A).max() / np.abs(ref.A).max()),
                      float(np.abs(lt.B - ref.B).max() / np.abs(ref.B).max()))
            res[label] = {"dt": v.dt, "max_rel_diff": err, "A": lt.A.tolist(), "B": lt.B.ravel().tolist()}
        except ValueError as exc:
            res[label] = {"dt": v.dt, "error": str(exc)}
    return res


def _bode(models, path: Path, output: str, speed: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from scipy import signal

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


def _plot_steps(t, resp, path: Path, step_rad: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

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


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    import warnings

    import numpy as np
    from scipy import signal as _signal

    # scipy's tf normalisation warns about the structurally zero leading numerator terms
    # of z/delta and theta/delta (B[theta] = B[z] = 0); they are exact zeros, not noise.
    warnings.filterwarnings("ignore", category=_signal.BadCoefficients)

    from auvsim.calibration import geometry_from_model
    from auvsim.linearize import entry_table, linearize_vehicle, scale_eq13_to_speed, summarize
    from auvsim.provenance import write_provenance
    from auvsim.vehicle import Vehicle
    from auvsim.vehicles import HydroModelKind
    from mpc.model import PAPER_A, PAPER_B

    out = Path(args.out)
    vehicle = Vehicle(scene=Path(args.scene)) if args.scene else (
        Vehicle.load(args.vehicle) if args.vehicle else Vehicle())
    out.mkdir(parents=True, exist_ok=True)
    scene = vehicle.scene_path
    lin = linearize_vehicle(vehicle, args.speed, args.depth)
    A13, B13 = np.array(PAPER_A), np.array(PAPER_B).reshape(4, 1)
    models = {"eq. 13": (A13, B13), "MuJoCo": (lin.A, lin.B)}
    ellipsoid = vehicle.hydro_kind is HydroModelKind.ELLIPSOID
    if ellipsoid:  # the closed form of auvsim.calibration is that of MuJoCo's ellipsoid model
        A_an, B_an = geometry_from_model(vehicle.model).state_space(args.speed, pitch_rad=lin.trim.pitch_rad)
        models["analytic"] = (A_an, B_an)
    if abs(args.speed - 5.0) > 1e-9:
        models["eq. 13 at U (eq. 5)"] = scale_eq13_to_speed(A13, B13, args.speed)
    table = entry_table(models, "eq. 13")
    summaries = {k: summarize(*v) for k, v in models.items()}
    check = _transition_check(scene, args.speed, args.depth, lin)
    an_err = float(max(np.abs(A_an - lin.A).max() / np.abs(lin.A).max(),
                       np.abs(B_an - lin.B).max() / np.abs(lin.B).max())) if ellipsoid else None

    plot_models = {k: v for k, v in models.items() if k != "analytic"}
    _bode(plot_models, out / "bode_z.png", "z", args.speed)
    _bode(plot_models, out / "bode_theta.png", "theta", args.speed)
    t, resp, diverged = _step_responses(plot_models, vehicle, lin, args.step_rad, args.step_duration)
    _plot_steps(t, resp, out / "step.png", args.step_rad)

    matrices = {
        "speed_mps": args.speed, "depth_m": args.depth,
        "models": {k: {"A": np.asarray(A).tolist(), "B": np.asarray(B).ravel().tolist()}
                   for k, (A, B) in models.items()},
        "summaries": {k: s.as_dict() for k, s in summaries.items()},
        "linearization": lin.as_dict(),
        "analytic_vs_mujoco_max_rel": an_err,
        "transition_route": check,
        "step_response_diverged": diverged,
    }
    (out / "matrices.json").write_text(json.dumps(matrices, indent=2) + "\n")

    # ---- report -------------------------------------------------------------------
    names = list(models)
    others = [n for n in names if n != "eq. 13"]
    L = [f"# Vehicle linearisation vs eq. 13 (U = {args.speed:g} m/s, depth {args.depth:g} m)", ""]
    L.append(f"Vehicle `{vehicle.name}` ({vehicle.hydro_kind.value} model), scene `{scene}`. "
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
        L.append(f"- Closed-form model (auvsim.calibration) vs MuJoCo: max |difference| / max |entry| = "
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
    (out / "report.md").write_text("\n".join(L) + "\n")

    write_provenance(out, {"speed_mps": args.speed, "depth_m": args.depth,
                           "vehicle": vehicle.name, "scene": str(scene), "step_rad": args.step_rad,
                           "step_duration_s": args.step_duration}, seed=None, argv=sys.argv)
    print(f"wrote {out / 'report.md'}")
    return 0


if __name__ == "__main__":
    from auvsim.cli import guarded  # one-line errors naming the option or file, exit codes, --debug

    raise SystemExit(guarded(main))
