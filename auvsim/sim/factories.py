"""Factories the experiment scripts share: the plant and the controller a scenario names.

* :func:`build_controller` - the controller a scenario names, on the eq. 13 model.
* :func:`build_plant` - the plant a scenario names: ``paper`` (eq. 13 itself),
  ``linearized`` (the MuJoCo vehicle's own linearisation at the scenario's trim) or
  ``mujoco`` (the full vehicle).
* :func:`load_run_scenario`, :func:`apply_options`: the scenario of a run (a TOML file or a
  run folder's config.toml, command-line options applied).

The controller always uses eq. 13 (that is the point of the study); only the plant changes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvsim.cli import InputError
from auvsim.config.scenario import CONTROLLER_KINDS, PLANT_KINDS, Scenario, ScenarioError
from auvsim.paths import CONFIG_DIR
from auvsim.plant.plants import LinearPlant, Plant
from auvsim.results.metrics import Bounds
from mpc import MPCConfig, load_controller_configs, paper_model
from mpc.schema import whole_multiple
from mpc import MPC, AnalyticMPC
from auvsim.plant.trim import TrimError
from auvsim.config.scenario import load_scenario, read_toml, scenario_from_mapping
from mpc.pid import CascadedPID


def resolve_config_path(scenario: Scenario, name: str) -> Path:
    """A file named by a scenario: beside the scenario file first, then experiments/configs."""
    candidates = []
    if scenario.source and not scenario.source.startswith("<"):
        candidates.append(Path(scenario.source).parent / name)
    candidates.append(CONFIG_DIR / name)
    for c in candidates:
        if c.is_file():
            return c
    raise ScenarioError(f"{scenario.source}: key 'controller.config' = {name!r}: file not found in "
                        f"{', '.join(str(c.parent) for c in candidates)}")


def controller_config(scenario: Scenario, variant: str | None = None) -> MPCConfig:
    """The MPC tuning of ``scenario`` (its controller file, variant table and overrides)."""
    spec = scenario.controller
    path = resolve_config_path(scenario, spec.config)
    configs = load_controller_configs(str(path))
    cfg = configs[variant or spec.variant]
    if spec.overrides:
        merged = {**cfg.to_mapping(), **dict(spec.overrides)}
        cfg = MPCConfig.from_mapping(merged, source=f"{scenario.source} [controller.overrides]")
    return cfg


def controller_bounds(cfg: MPCConfig, output_names: tuple[str, ...]) -> Bounds:
    """The symmetric physical bounds of a config, for metrics and plots (None if unbounded)."""

    theta = None
    if "theta" in output_names and np.ndim(cfg.y_max) <= 1:
        theta = cfg.symmetric_bound("y_min", "y_max", output_names.index("theta"))
    return Bounds(delta_rad=cfg.symmetric_bound("u_min", "u_max"),
                  delta_rate_rad_s=cfg.symmetric_bound("rate_min", "rate_max"), theta_rad=theta)


def physical_bounds(scenario: Scenario, output_names: Sequence[str]) -> Bounds:
    """The physical bounds every controller of a study is judged against: the constrained MPC's
    (experiments/configs/controller.toml ``[constraints]``), for the MPC and the PID alike
    (no bounds when the scenario's controller file has no usable constrained table)."""
    try:
        return controller_bounds(controller_config(scenario, "constrained"), tuple(output_names))
    except (ValueError, OSError, KeyError):
        return Bounds()


def build_controller(scenario: Scenario, kind: str | None = None, variant: str | None = None) -> Any:
    """The controller of ``scenario`` (``kind`` / ``variant`` override the scenario's)."""

    kind = kind or scenario.controller.kind
    model = paper_model(outputs=("z", "theta"), measured_disturbance=scenario.disturbance.measured)
    if kind == "mpc":
        return MPC(model, controller_config(scenario, variant))
    if kind == "mpc_unconstrained":
        return AnalyticMPC(model, controller_config(scenario, "unconstrained"))
    if kind == "pid":

        # The PID samples at the MPC's Ts unless its table says otherwise.
        table = {"Ts": controller_config(scenario).Ts, **dict(scenario.controller.pid)}
        # ... and shares the constrained MPC's plane limits unless its table sets its own.
        return CascadedPID.from_mapping(table, model=model, source=f"{scenario.source} [controller.pid]",
                                        plane_limits=controller_config(scenario, "constrained"))
    raise ScenarioError(f"{scenario.source}: key 'controller.kind' = {kind!r} "
                        f"is not one of {', '.join(CONTROLLER_KINDS)}")


def paper_plant() -> LinearPlant:
    """Eq. 13 itself as the plant (U = 5 m/s, from its last row dz/dt = -U theta + w)."""
    model = paper_model(outputs=("z",))
    A = np.asarray(model.A)
    return LinearPlant(A, np.asarray(model.B)[:, 0], speed_mps=-A[3, 0], name="paper")


def build_plant(scenario: Scenario, kind: str | None = None, physics_dt_s: float | None = None) -> Plant:
    """The plant of ``scenario`` (``kind`` overrides ``plant.kind``)."""
    kind = kind or scenario.plant.kind
    if kind == "paper":
        return paper_plant()

    try:
        if kind == "linearized":
            from auvsim.plant.mujoco_plant import linearized_plant

            return linearized_plant(scenario)
        if kind == "mujoco":
            from auvsim.plant.mujoco_plant import MujocoPlant

            plant = MujocoPlant.from_scenario(scenario, physics_dt_s=physics_dt_s)
            # a scenario the vehicle cannot trim in is rejected here, before any run
            plant.vehicle.trim(scenario.plant.speed_mps, scenario.reference.initial_depth_m
                               + scenario.plant.initial_depth_offset_m)
            return plant
    except TrimError as exc:
        p = scenario.plant
        keys = ", ".join(f"plant.{k} = {getattr(p, k)}" for k in ("speed_mps", "excess_weight_N", "cg_cb_distance_m")
                         if getattr(p, k) is not None)
        raise ScenarioError(
            f"{scenario.source}: the vehicle cannot fly level with keys {keys} at depth "
            f"{scenario.reference.initial_depth_m + p.initial_depth_offset_m} m: "
            f"{' '.join(str(exc).split())}") from None
    raise ScenarioError(f"{scenario.source}: key 'plant.kind' = {kind!r} is not one of {', '.join(PLANT_KINDS)}")


def vehicle_drawing(name: str | None = None) -> Any:
    """The shapes of vehicle ``name`` (default: the default vehicle) for the Rerun 3D view."""
    from auvsim.plant.mujoco_plant import vehicle_drawing as drawing

    return drawing() if name is None else drawing(name)


def load_run_scenario(path: Path | str) -> tuple[Scenario, int | None]:
    """A scenario TOML, or a run folder's ``config.toml`` (then with the recorded seed).

    From a ``config.toml`` the recorded controller settings are applied as overrides, so
    the run is re-flown with the tuning it had, whatever ``controller.toml`` says now.
    """

    data = read_toml(path, ScenarioError, "scenario")
    if "scenario" not in data or "controllers" not in data:
        return load_scenario(path), None
    sc = dict(data["scenario"])
    ctrl = dict(sc.get("controller", {}))
    kind = ctrl.get("kind", "mpc")
    recorded = data["controllers"].get(kind)
    if isinstance(recorded, Mapping) and "type" not in recorded:
        ctrl["pid" if kind == "pid" else "overrides"] = dict(recorded)
    sc["controller"] = ctrl
    seed = data.get("seed")
    return scenario_from_mapping(sc, source=f"{path} [scenario]"), int(seed) if isinstance(seed, int) else None


def apply_options(scenario: Scenario, values: Mapping[str, Any], keys: Mapping[str, str]) -> Scenario:
    """``scenario`` with command-line ``values`` (by option, None = not given) set at their
    scenario ``keys``; a bad value is an :class:`InputError` naming the option."""
    for option, value in values.items():
        if value is None:
            continue
        try:
            scenario = scenario.with_values({keys[option]: value})
        except ScenarioError as exc:
            msg = str(exc)
            if msg.startswith(f"{scenario.source}: "):
                msg = msg[len(scenario.source) + 2:]
            raise InputError(f"{option} {value}: {msg}") from None
    return scenario


def check_duration(scenario: Scenario, Ts: float, option: str | None = None) -> None:
    """The run's duration must be a whole number of control samples ``Ts`` (s)."""
    d = scenario.run.duration_s
    if not whole_multiple(d, Ts):  # None (not whole) or 0
        where = f"{option} {d:g}" if option else f"{scenario.source}: key 'run.duration_s' = {d:g}"
        raise InputError(f"{where}: must be a whole number (>= 1) of control samples Ts = {Ts:g} s")


def controller_bounds_of(scenario: Scenario, controller: Any) -> tuple[Any, Bounds]:
    """The configuration and physical bounds of the controller that flies (MPC or PID)."""
    kind = scenario.controller.kind
    if kind == "pid":
        cfg = controller.config
        return cfg, Bounds(delta_rad=cfg.delta_limit_rad, delta_rate_rad_s=cfg.delta_rate_limit_rad_s,
                           theta_rad=cfg.pitch_limit_rad)
    cfg = controller_config(scenario, "unconstrained" if kind == "mpc_unconstrained" else None)
    return cfg, controller_bounds(cfg, tuple(controller.model.output_names))
