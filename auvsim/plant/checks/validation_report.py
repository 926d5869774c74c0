"""The validation run of one vehicle and its report (``experiments/validate_vehicle.py``).

``validate_vehicle(name)`` gathers: the depth-plane derivatives against the vehicle's
published ones and a plane step with the speed hold beside its reference model's
(``auvsim.plant.checks.validation``), and the
free-surface, water-inertia and propulsion checks (``auvsim.plant.checks.physics_checks``);
``write_validation`` writes ``validation.json``, the figures and ``report.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from auvsim.plant.checks.physics_checks import (PropulsionCheck, SurfaceCheck, WaveFollowing, propulsion_check,
                                   surface_check, wave_following)
from auvsim.plant.checks import validation
from auvsim.plant.vehicle import Vehicle, VehicleVariant
from pathlib import Path
from auvsim.results.run_folder import write_json

__all__ = ["SETTINGS", "ValidationResult", "validate_vehicle", "write_validation"]


#: Settings of the checks (recorded in config.toml by the experiment).
SETTINGS: dict = {
    "derivative_depth_m": 20.0,
    # plane step (deg, from trim): REMUS 100 -5 deg as issue #8 asks (nose down: its trim plane
    # is +9 of the 13.6 deg limit); the 5 m/s vehicles -1 deg (eq. 13's plane is strong: 5 deg
    # held for 10 s loops them past 90 deg of pitch)
    "step_deg": {"remus100": -5.0, "*": -1.0},
    "step_duration_s": 10.0,
    "surface_mass_fraction": 0.5,
    "fall_time_s": 0.3,
    "wave_period_s": 8.0,
    "wave_amplitude_mps": 0.3,
    "wave_depth_m": 5.0,
    "wave_periods": 3,
    "wave_sample_s": 0.05,
    "propulsion_depth_m": 20.0,
    "propulsion_slow_fraction": 0.8,
    "propulsion_duration_s": 40.0,
}


@dataclass(frozen=True)
class ValidationResult:
    """Everything ``validate_vehicle`` measured for one vehicle (see the module docstring)."""

    vehicle: str
    nominal_speed_mps: float
    derivatives: list[dict]
    step_response: dict
    step_traces: dict
    surface: SurfaceCheck
    wave: WaveFollowing
    propulsion: PropulsionCheck
    settings: dict

    def as_json(self) -> dict:
        """The ``validation.json`` content (keys of issue #8 plus the propulsion checks)."""
        p = self.propulsion
        return {
            "vehicle": self.vehicle,
            "nominal_speed_mps": self.nominal_speed_mps,
            "derivatives": self.derivatives,
            "step_response": self.step_response,
            "surface": self.surface.as_dict(),
            "wave_following_ratio": self.wave.ratio,
            "propulsion": {"open_water": p.open_water, "trim_rpm": p.trim_rpm,
                           "speed_set_mps": p.speed_set_mps, "speed_start_mps": p.speed_start_mps,
                           "speed_final_mps": p.speed_final_mps,
                           "speed_error_final": p.speed_error_final},
        }


def validate_vehicle(name: str) -> ValidationResult:
    """Run every check on vehicle ``name`` (a fresh vehicle per check: the checks set state
    and the surface check lightens its vehicle)."""

    S = SETTINGS
    base = Vehicle.load(name)
    U = base.nominal_speed_mps
    derivs = [{"name": e.name, "value": e.value, "reference": e.reference, "unit": e.unit,
               "source": e.source} for e in validation.derivative_table(base, U, S["derivative_depth_m"])]
    step_rad = math.radians(S["step_deg"].get(name, S["step_deg"]["*"]))
    cmp = validation.step_response_comparison(Vehicle.load(name), U, step_rad, S["step_duration_s"])
    sr = cmp.simulated
    step = dict(cmp.as_dict(), step_rad=step_rad, duration_s=S["step_duration_s"], speed_mps=U)
    traces = {"t_s": sr.t_s, "depth_m": sr.depth_m - sr.depth_m[0], "pitch_rad": sr.pitch_rad,
              "speed_mps": sr.speed_mps}
    surf = surface_check(Vehicle.load(name), S["surface_mass_fraction"], S["fall_time_s"])
    neutral = VehicleVariant(net_buoyancy_N=0.0)
    wave = wave_following(Vehicle.load(name, neutral), S["wave_period_s"], S["wave_amplitude_mps"],
                          S["wave_depth_m"], int(S["wave_periods"]), S["wave_sample_s"])
    prop = propulsion_check(Vehicle.load(name, neutral), U, S["propulsion_depth_m"],
                            S["propulsion_slow_fraction"], S["propulsion_duration_s"])
    return ValidationResult(vehicle=name, nominal_speed_mps=U, derivatives=derivs, step_response=step,
                            step_traces=traces, surface=surf, wave=wave, propulsion=prop,
                            settings=dict(S))


def _save(fig, path):
    """Lay out, write (PNG, 110 dpi) and close ``fig``; returns ``path``."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _rel(a: float, b: float) -> str:
    return f"{(a - b) / abs(b) * 100:+.2f} %" if b else "-"


def write_validation(res: ValidationResult, out_dir) -> list:
    """Write ``validation.json``, ``report.md`` and the figures into ``out_dir``; returns
    the paths."""

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_json(out / "validation.json", res.as_json())]

    # surface: restoring curves are what the kernel integrates; the figure shows the numbers
    s = res.surface
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
    ax[0].bar(["measured", "expected"], [s.draft_m, s.draft_expected_m], color=["C0", "C7"])
    ax[0].set_title("draft (keel depth), m")
    ax[1].bar(["measured", "expected", "rho g I_L"], [s.pitch_stiffness_Nm_per_rad,
              s.pitch_stiffness_expected_Nm_per_rad, s.waterplane_term_Nm_per_rad],
              color=["C0", "C7", "C8"])
    ax[1].set_title("pitch stiffness, N m/rad")
    ax[2].bar(["in air", "g"], [s.fall_acceleration_mps2, s.gravity_mps2], color=["C0", "C7"])
    ax[2].set_title("fall acceleration, m/s^2")
    fig.suptitle(f"{res.vehicle}: floating at rest (mass x {s.mass_fraction:g}) and falling in air")
    paths.append(_save(fig, out / "surface.png"))

    w = res.wave
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.plot(w.t_s, w.water_z_m, "k--", label="water particle")
    ax.plot(w.t_s, w.vehicle_z_m, "C0", label=f"vehicle (ratio {w.ratio:.4f})")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("heave displacement (m, down +)")
    ax.invert_yaxis()
    ax.legend()
    ax.set_title(f"{res.vehicle}: neutral vehicle in a {w.period_s:g} s, {w.amplitude_mps:g} m/s vertical flow")
    paths.append(_save(fig, out / "wave_following.png"))

    p = res.propulsion
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.6))
    J = [r["J"] for r in p.open_water]
    ax[0].plot(J, [r["K_T"] for r in p.open_water], "C0", label="K_T")
    ax[0].plot(J, [10 * r["K_Q"] for r in p.open_water], "C1", label="10 K_Q")
    ax[0].set_xlabel("J")
    ax[0].legend()
    ax[0].set_title("open water")
    ax[1].plot(p.t_s, p.speed_mps, "C0", label="u (m/s)")
    ax[1].axhline(p.speed_set_mps, color="k", ls="--", lw=0.8)
    ax2 = ax[1].twinx()
    ax2.plot(p.t_s, p.rpm, "C3", lw=0.8, label="rpm")
    ax2.set_ylabel("rpm")
    ax[1].set_xlabel("t (s)")
    ax[1].set_ylabel("u (m/s)")
    ax[1].set_title("speed hold from 80 % of the set point")
    paths.append(_save(fig, out / "propulsion.png"))

    if res.derivatives:
        fig, ax = plt.subplots(figsize=(9, 3.6))
        names = [d["name"] for d in res.derivatives]
        ratio = [d["value"] / d["reference"] if d["reference"] else float("nan") for d in res.derivatives]
        if all(r != r for r in ratio):  # no published reference: show the values
            ratio = [d["value"] for d in res.derivatives]
        ax.bar(names, ratio)
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_ylabel("ours / reference")
        ax.set_title(f"{res.vehicle}: depth-plane derivatives")
        paths.append(_save(fig, out / "derivatives.png"))

    tr = res.step_traces
    if tr:
        fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
        for i, (key, lab) in enumerate((("depth_m", "depth change (m)"), ("pitch_rad", "pitch (rad)"),
                                        ("speed_mps", "u (m/s)"))):
            ax[i].plot(tr["t_s"], tr[key], "C0", label="MuJoCo vehicle")
            ax[i].set_xlabel("t (s)")
            ax[i].set_ylabel(lab)
        sr = res.step_response
        ax[0].axhline(sr["reference_depth_change_m"], color="k", ls="--", lw=0.8,
                      label=f"reference final ({sr['reference_source']})")
        ax[0].legend(fontsize=7)
        fig.suptitle(f"{res.vehicle}: plane step of {math.degrees(sr['step_rad']):g} deg, speed hold on")
        paths.append(_save(fig, out / "step_response.png"))

    sr = res.step_response
    lines = [f"# Validation of `{res.vehicle}`", "",
             f"Nominal speed {res.nominal_speed_mps:g} m/s.  Reproduce: "
             f"`python experiments/validate_vehicle.py --vehicle {res.vehicle} --out DIR`.", "",
             "## Depth-plane derivatives (FRD, at the nominal speed)", "",
             "| name | ours | reference | difference | source |", "| --- | --- | --- | --- | --- |"]
    for d in res.derivatives:
        ref = d["reference"]
        lines.append(f"| {d['name']} ({d['unit']}) | {d['value']:.5g} | "
                     f"{'-' if ref is None else f'{ref:.5g}'} | "
                     f"{'-' if ref is None else _rel(d['value'], ref)} | {d['source'] or '-'} |")
    lines += ["", "## Plane step response", "", "| quantity | value |", "| --- | --- |"]
    for k, v in sr.items():
        lines.append(f"| {k} | {v:.5g} |" if isinstance(v, float) else f"| {k} | {'-' if v is None else v} |")
    lines += ["", "## Free surface (vehicle lightened to "
              f"{s.mass_fraction:g} of its buoyancy, floating at rest)", "",
              "| quantity | measured | expected | difference |", "| --- | --- | --- | --- |",
              f"| draft (keel depth), m | {s.draft_m:.5g} | {s.draft_expected_m:.5g} | "
              f"{_rel(s.draft_m, s.draft_expected_m)} |",
              f"| pitch stiffness, N m/rad | {s.pitch_stiffness_Nm_per_rad:.5g} | "
              f"{s.pitch_stiffness_expected_Nm_per_rad:.5g} | "
              f"{_rel(s.pitch_stiffness_Nm_per_rad, s.pitch_stiffness_expected_Nm_per_rad)} |",
              f"| heave stiffness, N/m | {s.heave_stiffness_N_per_m:.5g} | "
              f"{s.heave_stiffness_expected_N_per_m:.5g} | "
              f"{_rel(s.heave_stiffness_N_per_m, s.heave_stiffness_expected_N_per_m)} |",
              f"| fall acceleration in air, m/s^2 | {s.fall_acceleration_mps2:.5g} | {s.gravity_mps2:.5g} | "
              f"{_rel(s.fall_acceleration_mps2, s.gravity_mps2)} |", "",
              f"Expected: rho g V_sub(draft) = W and rho g I_L + W (z_B - z_G) by quadrature of the "
              f"continuous hull profile (rho g I_L alone: {s.waterplane_term_Nm_per_rad:.5g} N m/rad); "
              "measured: the vehicle's own generalised forces (mj_forward with the project "
              "hydrodynamics) at its equilibrium.  Left out near the surface: radiation damping, "
              "wave diffraction, the incident wave's elevation (auvsim/plant/hydrostatics.py).", "",
              "## Water-motion inertia", "",
              f"Neutral vehicle at rest at {w.depth_m:g} m in a uniform vertical flow of "
              f"{w.amplitude_mps:g} m/s amplitude and {w.period_s:g} s period: heave displacement / "
              f"water particle displacement = **{w.ratio:.4f}** (1 from Froude-Krylov plus added mass).", "",
              "## Propulsion", "",
              f"Trim {p.trim_rpm:.1f} rpm at {p.speed_set_mps:g} m/s; started at {p.speed_start_mps:.4g} m/s "
              f"with the speed hold on, the speed settles at {p.speed_final_mps:.5g} m/s "
              f"({p.speed_error_final * 100:+.3f} %).", ""]
    paths.append(out / "report.md")
    paths[-1].write_text("\n".join(lines) + "\n")
    return paths
