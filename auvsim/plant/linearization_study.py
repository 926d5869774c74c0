"""The vehicle's linearisation at trim against the paper's eq. 13 (``experiments/compare_linearization.py``).

:func:`compare_with_eq13` linearises a vehicle (:func:`auvsim.plant.linearize.linearize_vehicle`),
sets it beside eq. 13 as printed (and eq. 13 carried to the speed through eq. 5 when the
speed is not 5 m/s) and, for the ellipsoid fluid model, beside the closed form of
:mod:`auvsim.plant.calibration`; it cross-checks the continuous Jacobian against the
``mjd_transitionFD`` route at the model's dt and dt/10, and flies a plane step on the
nonlinear vehicle beside the linear models' step responses.  The result is a
:class:`LinearizationComparison`; :func:`matrices_record` is what ``matrices.json`` holds
and ``auvsim.results.model_reports`` writes the report and figures.  The settings are
:class:`ComparisonConfig`, read from ``experiments/configs/compare_linearization.toml``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import signal

from mpc.schema import INTERNAL, rule
from auvsim.plant.linearize import (
    ModelSummary,
    VehicleLinearization,
    entry_table,
    linearize_vehicle,
    scale_eq13_to_speed,
    summarize,
)
from auvsim.plant.calibration.geometry import geometry_from_model
from auvsim.plant.vehicle import Vehicle, VehicleDiverged, VehicleVariant
from auvsim.plant.vehicles import HydroModelKind
from mpc.model import PAPER_A, PAPER_B

__all__ = ["ComparisonConfig", "LinearizationComparison", "compare_with_eq13", "load_vehicle",
           "matrices_record", "provenance_record", "step_responses", "transition_check"]

#: eq. 13's speed U, m/s (the paper's operating point)
EQ13_SPEED_MPS = 5.0


@dataclass(frozen=True)
class ComparisonConfig:
    """Settings of the comparison (the keys of experiments/configs/compare_linearization.toml).

    Attributes:
        speed_mps: trim speed U, m/s.
        depth_m: trim depth, m (> 1 m: the hull must be submerged).
        step_rad: plane step of the step-response figure, rad.
        step_duration_s: length of the step responses, s.
        vehicle: shipped vehicle (a folder of models/); None with ``scene`` None: the default vehicle.
        scene: scene MJCF of a vehicle outside models/ (not with ``vehicle``).
    """

    speed_mps: float = field(metadata=rule(0.0, lo_open=True))
    depth_m: float = field(metadata=rule(1.0, lo_open=True))
    step_rad: float = field(metadata=rule(-0.5, 0.5))
    step_duration_s: float = field(metadata=rule(0.0, lo_open=True))
    vehicle: str | None = None
    scene: str | None = None
    source: str = field(default="", metadata=INTERNAL)

    def __post_init__(self) -> None:
        if self.vehicle is not None and self.scene is not None:
            raise ValueError("keys 'vehicle' and 'scene' exclude each other")


def load_vehicle(cfg: ComparisonConfig) -> Vehicle:
    """The vehicle ``cfg`` names (its scene, its folder, or the default vehicle)."""
    if cfg.scene is not None:
        return Vehicle(scene=Path(cfg.scene))
    return Vehicle.load(cfg.vehicle) if cfg.vehicle is not None else Vehicle()


@dataclass(frozen=True, eq=False)
class LinearizationComparison:
    """What :func:`compare_with_eq13` found.

    Attributes:
        config: the settings; vehicle_name, hydro_kind, scene: the vehicle compared.
        lin: its linearisation.
        models: name -> (A (4, 4), B (4, 1)): "eq. 13", "MuJoCo", "analytic" (ellipsoid
            model only), "eq. 13 at U (eq. 5)" (speed other than 5 m/s).
        table: :func:`auvsim.plant.linearize.entry_table` of the models against eq. 13.
        summaries: name -> poles, zeros, gains.
        transition: the ``mjd_transitionFD`` cross-check (:func:`transition_check`).
        analytic_vs_mujoco: max relative difference of the closed form (None: not ellipsoid).
        t: (n,) times of the step responses, s; responses: name -> (n, 4) deviations from
            trim of [theta, w, q, z] (the linear models and "MuJoCo (nonlinear)").
        step_diverged: the nonlinear step's divergence message, or None.
    """

    config: ComparisonConfig
    vehicle_name: str
    hydro_kind: HydroModelKind
    scene: Path
    lin: VehicleLinearization
    models: dict[str, tuple[np.ndarray, np.ndarray]]
    table: list[dict[str, Any]]
    summaries: dict[str, ModelSummary]
    transition: dict[str, dict[str, Any]]
    analytic_vs_mujoco: float | None
    t: np.ndarray
    responses: dict[str, np.ndarray]
    step_diverged: str | None

    @property
    def plot_models(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The models drawn in the figures (the closed form coincides with MuJoCo's)."""
        return {k: v for k, v in self.models.items() if k != "analytic"}


def step_responses(models: dict[str, tuple[np.ndarray, np.ndarray]], vehicle: Vehicle,
                   lin: VehicleLinearization, step_rad: float, duration_s: float
                   ) -> tuple[np.ndarray, dict[str, np.ndarray], str | None]:
    """Linear step responses of each model, and the MuJoCo vehicle's own (plane commanded).

    Returns ``(t (n,), {name: (n, 4) deviation from trim}, divergence message or None)``;
    the nonlinear response is NaN after a divergence. The vehicle is reset to trim after.
    """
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


def transition_check(scene: Path, speed: float, depth: float, lin_c: VehicleLinearization
                     ) -> dict[str, dict[str, Any]]:
    """mjd_transitionFD route at the model's dt and at dt/10, against the continuous Jacobian."""
    res: dict[str, dict[str, Any]] = {}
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


def compare_with_eq13(vehicle: Vehicle, cfg: ComparisonConfig) -> LinearizationComparison:
    """Linearise ``vehicle`` at ``cfg``'s operating point and compare it with eq. 13."""

    speed, depth = cfg.speed_mps, cfg.depth_m
    scene = vehicle.scene_path
    lin = linearize_vehicle(vehicle, speed, depth)
    A13, B13 = np.array(PAPER_A), np.array(PAPER_B).reshape(4, 1)
    models = {"eq. 13": (A13, B13), "MuJoCo": (lin.A, lin.B)}
    an_err = None
    if vehicle.hydro_kind is HydroModelKind.ELLIPSOID:  # the closed form is that of MuJoCo's ellipsoid model
        A_an, B_an = geometry_from_model(vehicle.model).state_space(speed, pitch_rad=lin.trim.pitch_rad)
        models["analytic"] = (A_an, B_an)
        an_err = float(max(np.abs(A_an - lin.A).max() / np.abs(lin.A).max(),
                           np.abs(B_an - lin.B).max() / np.abs(lin.B).max()))
    if abs(speed - EQ13_SPEED_MPS) > 1e-9:
        models["eq. 13 at U (eq. 5)"] = scale_eq13_to_speed(A13, B13, speed)
    table = entry_table(models, "eq. 13")
    summaries = {k: summarize(*v) for k, v in models.items()}
    check = transition_check(scene, speed, depth, lin)
    plot_models = {k: v for k, v in models.items() if k != "analytic"}
    t, resp, diverged = step_responses(plot_models, vehicle, lin, cfg.step_rad, cfg.step_duration_s)
    return LinearizationComparison(
        config=cfg, vehicle_name=vehicle.name, hydro_kind=vehicle.hydro_kind, scene=scene, lin=lin,
        models=models, table=table, summaries=summaries, transition=check, analytic_vs_mujoco=an_err,
        t=t, responses=resp, step_diverged=diverged)


def matrices_record(c: LinearizationComparison) -> dict[str, Any]:
    """What ``matrices.json`` holds."""
    return {
        "speed_mps": c.config.speed_mps, "depth_m": c.config.depth_m,
        "models": {k: {"A": np.asarray(A).tolist(), "B": np.asarray(B).ravel().tolist()}
                   for k, (A, B) in c.models.items()},
        "summaries": {k: s.as_dict() for k, s in c.summaries.items()},
        "linearization": c.lin.as_dict(),
        "analytic_vs_mujoco_max_rel": c.analytic_vs_mujoco,
        "transition_route": c.transition,
        "step_response_diverged": c.step_diverged,
    }


def provenance_record(c: LinearizationComparison) -> dict[str, Any]:
    """The run's resolved settings for ``config.toml``."""
    return {"speed_mps": c.config.speed_mps, "depth_m": c.config.depth_m, "vehicle": c.vehicle_name,
            "scene": str(c.scene), "step_rad": c.config.step_rad, "step_duration_s": c.config.step_duration_s}
