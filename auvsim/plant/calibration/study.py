"""The calibration study of ``experiments/calibrate_vehicle.py``: fits, confirmation, demands, sweep.

:func:`run_calibration_study` does the four steps and returns a :class:`CalibrationStudy`:

1. Fit (:func:`~auvsim.plant.calibration.eq13_fit.calibrate`) at the operating point, the
   alternatives with other weights, and the best fit at fixed lengths.
2. Confirmation: the best design written into a copy of the source vehicle by MjSpec
   (:func:`~auvsim.plant.calibration.mjcf_edit.write_design_scene`), compiled, trimmed and
   linearised with :func:`auvsim.plant.linearize.linearize_vehicle`; compared with the closed form.
3. What eq. 13 demands: the force derivatives eq. 13 needs from the vehicle's mass matrix
   (:func:`~auvsim.plant.calibration.derivatives.eq13_required_forces`) against those it has.
4. Off-nominal (:func:`offnominal_sweep`): speed, pitch offset and net buoyancy against eq. 13.

:func:`calibration_record` and the sweep's record are what ``calibration.json`` and
``offnominal.json`` hold; ``auvsim.results.model_reports`` writes the report and figures.
The study's settings are :class:`CalibrationStudyConfig`, read from
``experiments/configs/calibrate_vehicle.toml`` (the values live there).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mpc.schema import INTERNAL, rule
from auvsim.plant.linearize import (
    VehicleLinearization,
    linearize_at_state,
    linearize_vehicle,
    scale_eq13_to_speed,
    summarize,
)
from auvsim.plant.calibration.derivatives import eq13_required_forces
from auvsim.plant.calibration.design import AUVDesign, actuator_sizing
from auvsim.plant.calibration.eq13_fit import (
    CALIBRATION_FIXED,
    CALIBRATION_PARAMETERS,
    Calibration,
    calibrate,
)
from auvsim.plant.calibration.features import FEATURE_NAMES, calibration_features, mismatch
from auvsim.plant.calibration.geometry import geometry_from_model
from auvsim.plant.calibration.mjcf_edit import write_design_scene
from auvsim.plant.trim import TrimError
from auvsim.plant.vehicle import Vehicle, VehicleVariant
from auvsim.plant.vehicles import vehicle_dir
from mpc.model import PAPER_A, PAPER_B

__all__ = ["CalibrationStudy", "CalibrationStudyConfig", "StartDesign", "calibration_record",
           "offnominal_sweep", "poles", "run_calibration_study"]


@dataclass(frozen=True)
class StartDesign:
    """The design the fit starts from and takes every unfitted field from (``AUVDesign`` fields)."""

    length_m: float = field(metadata=rule(0.0, lo_open=True))
    diameter_m: float = field(metadata=rule(0.0, lo_open=True))
    plane_thickness_ratio: float = field(metadata=rule(0.0, 1.0, lo_open=True))


@dataclass(frozen=True)
class CalibrationStudyConfig:
    """Settings of the calibration study (the keys of experiments/configs/calibrate_vehicle.toml).

    Attributes:
        speed_mps, depth_m: the operating point of the fit and the confirmation, m/s, m.
        starts, seed: multi-start count and seed of the fits (the fixed-length fits use
            ``max(2, starts // 2)`` starts).
        pole_weight, io_weight: total squared weights of the characteristic-polynomial and
            the frequency-response residuals (:func:`~auvsim.plant.calibration.eq13_fit.calibrate`).
        lengths_m: hull lengths of the best-fit-at-fixed-length table, m.
        start_design: the fit's starting design.
        baseline_vehicle: shipped vehicle (a folder of models/) compared as the baseline;
            its auv.xml / scene.xml are the source the calibrated design is written into.
        offnominal: run the off-nominal sweep.
        speeds_mps: speeds of the sweep, m/s (the largest also sizes thruster and servo).
        pitch_offsets_deg: pitch offsets of the sweep at ``speed_mps``, deg.
        buoyancy_offsets: net buoyancy / weight of the sweep at ``speed_mps``.
    """

    speed_mps: float = field(metadata=rule(0.0, lo_open=True))
    depth_m: float = field(metadata=rule(1.0, lo_open=True))
    starts: int = field(metadata=rule(1))
    seed: int = field(metadata=rule(0))
    pole_weight: float = field(metadata=rule(0.0))
    io_weight: float = field(metadata=rule(0.0))
    lengths_m: tuple[float, ...] = field(metadata=rule(0.0, lo_open=True))
    start_design: StartDesign
    baseline_vehicle: str
    offnominal: bool
    speeds_mps: tuple[float, ...] = field(metadata=rule(0.0, lo_open=True))
    pitch_offsets_deg: tuple[float, ...] = field(metadata=rule(-45.0, 45.0))
    buoyancy_offsets: tuple[float, ...] = field(metadata=rule(-0.5, 0.5))
    source: str = field(default="", metadata=INTERNAL)

    def provenance_record(self, source_scene: Path | str) -> dict[str, Any]:
        """The run's resolved settings for ``config.toml`` (``source_scene``: the baseline
        vehicle's scene as loaded)."""
        return {"speed_mps": self.speed_mps, "depth_m": self.depth_m, "starts": self.starts,
                "pole_weight": self.pole_weight, "speeds": list(self.speeds_mps),
                "pitch_offsets_deg": list(self.pitch_offsets_deg),
                "buoyancy_offsets": list(self.buoyancy_offsets), "lengths_m": list(self.lengths_m),
                "source_scene": str(source_scene),
                "io_weight": self.io_weight, "offnominal": self.offnominal,
                "start_design": {"length_m": self.start_design.length_m,
                                 "diameter_m": self.start_design.diameter_m,
                                 "plane_thickness_ratio": self.start_design.plane_thickness_ratio},
                "baseline_vehicle": self.baseline_vehicle, "config": self.source}


def poles(A: np.ndarray) -> list[list[float]]:
    """Eigenvalues of ``A`` (sorted), as [real, imag] pairs, 1/s."""
    return [[float(p.real), float(p.imag)] for p in np.sort_complex(np.linalg.eigvals(A))]


@dataclass(frozen=True, eq=False)
class CalibrationStudy:
    """Everything :func:`run_calibration_study` found (see the module docstring).

    Attributes:
        config: the settings.
        target_A, target_B: eq. 13, (4, 4) and (4, 1); target: its 11 features.
        cal: the calibration with the default objective; alternatives: other weightings;
        equal_weight: the equal-weight alternative (the figure's middle series).
        by_length: best fit at each of ``config.lengths_m`` (cost, values, bounds, poles).
        baseline_scene: the baseline vehicle's scene; baseline_A, baseline_B, baseline_features:
            its closed-form model at ``speed_mps``.
        sizing: :func:`~auvsim.plant.calibration.design.actuator_sizing` of the design.
        scene: the written calibrated vehicle's scene.
        lin: its MuJoCo linearisation; analytic_vs_mujoco: max relative difference of the
            closed form to it; features_mujoco: its 11 features.
        mass_matrix: (2, 2) its (w, q) mass matrix; need, have: force derivatives eq. 13
            needs from it and those the vehicle has; demands: the ratios eq. 13 implies.
        offnominal: the sweep's record (None when not run).
    """

    config: CalibrationStudyConfig
    target_A: np.ndarray
    target_B: np.ndarray
    target: np.ndarray
    cal: Calibration
    alternatives: dict[str, Calibration]
    equal_weight: Calibration
    by_length: list[dict[str, Any]]
    baseline_scene: Path
    baseline_A: np.ndarray
    baseline_B: np.ndarray
    baseline_features: np.ndarray
    sizing: dict[str, float]
    scene: Path
    lin: VehicleLinearization
    analytic_vs_mujoco: float
    features_mujoco: np.ndarray
    mass_matrix: np.ndarray
    need: dict[str, float]
    have: dict[str, float]
    demands: dict[str, dict[str, float]]
    offnominal: dict[str, list[dict[str, Any]]] | None


def offnominal_sweep(scene: Path, A13: np.ndarray, B13: np.ndarray, cfg: CalibrationStudyConfig
                     ) -> dict[str, list[dict[str, Any]]]:
    """Mismatch of the vehicle of ``scene`` against eq. 13 (A13 (4, 4), B13 (4, 1)) over speed
    (against eq. 13 as printed and carried to U by eq. 5), pitch offset and net buoyancy.
    A net buoyancy the vehicle cannot trim is recorded with its error."""
    speed, depth = cfg.speed_mps, cfg.depth_m
    res: dict[str, list[dict[str, Any]]] = {"speed": [], "pitch": [], "buoyancy": []}
    v = Vehicle(scene=scene)
    for U in cfg.speeds_mps:
        lin = linearize_vehicle(v, U, depth)
        A5, B5 = scale_eq13_to_speed(A13, B13, U)
        res["speed"].append({"speed_mps": U, "vs_eq13": mismatch(lin.A, lin.B, A13, B13),
                             "vs_eq13_at_U": mismatch(lin.A, lin.B, A5, B5),
                             "A": lin.A.tolist(), "B": lin.B.ravel().tolist(), "poles": poles(lin.A),
                             "trim": {"delta_rad": lin.trim.delta_rad, "pitch_rad": lin.trim.pitch_rad,
                                      "thrust_N": lin.trim.thrust_N}})
    tr = v.trim(speed, depth)
    for deg in cfg.pitch_offsets_deg:
        th = np.radians(deg)
        v.set_state_frd(depth, th, [speed, 0, 0, 0, 0, 0], delta_rad=tr.delta_rad, thrust_N=tr.thrust_N)
        lin = linearize_at_state(v)
        res["pitch"].append({"pitch_deg": deg, "vs_eq13": mismatch(lin.A, lin.B, A13, B13),
                             "A": lin.A.tolist(), "B": lin.B.ravel().tolist(), "poles": poles(lin.A),
                             "rate_at_point": lin.trim_residual.tolist()})
    weight = v.weight_N
    for frac in cfg.buoyancy_offsets:
        vb = Vehicle(VehicleVariant(net_buoyancy_N=frac * weight), scene=scene)
        row: dict[str, Any] = {"net_buoyancy_over_weight": frac, "net_buoyancy_N": frac * weight}
        try:
            lin = linearize_vehicle(vb, speed, depth)
        except (TrimError, ValueError) as exc:
            row["error"] = str(exc)
        else:
            row.update({"vs_eq13": mismatch(lin.A, lin.B, A13, B13), "A": lin.A.tolist(),
                        "B": lin.B.ravel().tolist(), "poles": poles(lin.A),
                        "trim": {"delta_rad": lin.trim.delta_rad, "pitch_rad": lin.trim.pitch_rad}})
        res["buoyancy"].append(row)
    return res


def _fits(cfg: CalibrationStudyConfig, A13: np.ndarray, B13: np.ndarray
          ) -> tuple[Calibration, dict[str, Calibration], list[dict[str, Any]]]:
    speed = cfg.speed_mps
    sd = cfg.start_design
    base = AUVDesign(length_m=sd.length_m, diameter_m=sd.diameter_m, plane_thickness_ratio=sd.plane_thickness_ratio)
    common: dict[str, Any] = {"base": base, "n_starts": cfg.starts, "seed": cfg.seed, "pole_weight": cfg.pole_weight}
    cal = calibrate(A13, B13, speed, io_weight=cfg.io_weight, **common)
    alternatives = {
        "equal entry weights, no frequency response": calibrate(A13, B13, speed, weighting="equal",
                                                                io_weight=0.0, **common),
        "share entry weights, no frequency response": calibrate(A13, B13, speed, io_weight=0.0, **common),
        "share entry weights, frequency response weight 2": calibrate(A13, B13, speed, io_weight=2.0, **common),
    }
    by_length = []
    params_wo_L = tuple(p for p in CALIBRATION_PARAMETERS if p.name != "length_m")
    for L in cfg.lengths_m:
        c = calibrate(A13, B13, speed, params=params_wo_L, base=base.replace(length_m=L, diameter_m=L / 8.0),
                      n_starts=max(2, cfg.starts // 2), seed=cfg.seed, pole_weight=cfg.pole_weight,
                      fixed_values={"length_m": L}, io_weight=cfg.io_weight)
        by_length.append({"length_m": L, "cost": c.fit.cost, "values": dict(c.fit.values),
                          "at_bound": dict(c.fit.at_bound), "poles": poles(c.A)})
    return cal, alternatives, by_length


def run_calibration_study(cfg: CalibrationStudyConfig, model_dir: Path | str) -> CalibrationStudy:
    """Run the study of the module docstring; the calibrated vehicle is written into ``model_dir``.

    Args:
        cfg: the settings.
        model_dir: folder for the calibrated vehicle's ``auv.xml`` and ``scene.xml`` (created).
    """

    speed = cfg.speed_mps
    A13, B13 = np.array(PAPER_A), np.array(PAPER_B).reshape(4, 1)
    target = calibration_features(A13, B13)

    # ---- 1. fits
    cal, alternatives, by_length = _fits(cfg, A13, B13)
    baseline = Vehicle.load(cfg.baseline_vehicle)
    base_A, base_B = geometry_from_model(baseline.model).state_space(speed)
    baseline_features = calibration_features(base_A, base_B)

    # ---- 2. confirmation in MuJoCo
    sizing = actuator_sizing(cal.design, max_speed_mps=max(cfg.speeds_mps))
    scene = write_design_scene(cal.design, model_dir, models_dir=vehicle_dir(cfg.baseline_vehicle),
                               thrust_max_N=round(sizing["thrust_max_N"], -1), servo_scale=sizing["servo_scale"])
    vcal = Vehicle(scene=scene)
    lin = linearize_vehicle(vcal, speed, cfg.depth_m)
    A_an, B_an = geometry_from_model(vcal.model).state_space(speed, pitch_rad=lin.trim.pitch_rad)
    an_err = float(max(np.abs(A_an - lin.A).max() / np.abs(lin.A).max(),
                       np.abs(B_an - lin.B).max() / np.abs(lin.B).max()))

    # ---- 3. what eq. 13 demands
    der = geometry_from_model(vcal.model).derivatives(speed)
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

    # ---- 4. off-nominal
    off = offnominal_sweep(scene, A13, B13, cfg) if cfg.offnominal else None
    return CalibrationStudy(
        config=cfg, target_A=A13, target_B=B13, target=target, cal=cal, alternatives=alternatives,
        equal_weight=alternatives["equal entry weights, no frequency response"], by_length=by_length,
        baseline_scene=baseline.scene_path, baseline_A=base_A, baseline_B=base_B,
        baseline_features=baseline_features, sizing=sizing, scene=scene, lin=lin, analytic_vs_mujoco=an_err,
        features_mujoco=calibration_features(lin.A, lin.B), mass_matrix=Mm, need=need, have=have,
        demands=demands, offnominal=off)


def _fit_record(c: Calibration) -> dict[str, Any]:
    return {"values": dict(c.fit.values), "at_bound": dict(c.fit.at_bound), "cost": c.fit.cost,
            "features_fit": dict(zip(FEATURE_NAMES, c.fit.entries_fit.tolist(), strict=False)),
            "residuals": dict(zip(FEATURE_NAMES, c.fit.residuals.tolist(), strict=False)),
            "pole_weight": c.pole_weight, "weights": c.weights.tolist(), "io_weight": c.io_weight,
            "io_gain_log_ratio": c.io_log_ratio.real.tolist(),
            "io_phase_deg": np.degrees(c.io_log_ratio.imag).tolist(), "success": c.fit.success,
            "message": c.fit.message, "nfev": c.fit.nfev, "starts": c.fit.starts,
            "design": {k: getattr(c.design, k) for k in c.design.__dataclass_fields__},
            "A": c.A.tolist(), "B": c.B.ravel().tolist(), "poles": poles(c.A)}


def calibration_record(s: CalibrationStudy) -> dict[str, Any]:
    """What ``calibration.json`` holds (JSON-serialisable with ``default=float``)."""
    cfg, lin = s.config, s.lin
    return {
        "speed_mps": cfg.speed_mps, "depth_m": cfg.depth_m,
        "target_features": dict(zip(FEATURE_NAMES, s.target.tolist(), strict=False)),
        "parameters": [{"name": p.name, "lower": p.lower, "upper": p.upper, "unit": p.unit, "why": p.why}
                       for p in CALIBRATION_PARAMETERS],
        "fixed": {k: {"value": v, "why": w} for k, (v, w) in CALIBRATION_FIXED.items()},
        "fit": _fit_record(s.cal), "alternatives": {k: _fit_record(v) for k, v in s.alternatives.items()},
        "best_by_length": s.by_length,
        "baseline_features": dict(zip(FEATURE_NAMES, s.baseline_features.tolist(), strict=False)),
        "mjcf_values": dict(s.cal.design.mjcf_values()),
        "actuator_sizing": s.sizing,
        "mujoco": {"A": lin.A.tolist(), "B": lin.B.ravel().tolist(), "poles": poles(lin.A),
                   "features": dict(zip(FEATURE_NAMES, s.features_mujoco.tolist(), strict=False)),
                   "analytic_vs_mujoco_max_rel": s.analytic_vs_mujoco, "trim": lin.as_dict()["trim"],
                   "summary": summarize(lin.A, lin.B).as_dict(),
                   "vs_eq13": mismatch(lin.A, lin.B, s.target_A, s.target_B)},
        "baseline_vs_eq13": mismatch(s.baseline_A, s.baseline_B, s.target_A, s.target_B),
        "eq13_summary": summarize(s.target_A, s.target_B).as_dict(),
        "demands": s.demands, "eq13_needs_from_this_mass_matrix": {k: float(v) for k, v in s.need.items()},
        "vehicle_has": {k: float(v) for k, v in s.have.items()},
        "mass_matrix_wq": s.mass_matrix.tolist(),
    }
