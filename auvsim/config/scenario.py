"""Scenarios: what a closed-loop run faces, loaded from TOML and validated.

A scenario has six tables, each a frozen dataclass below:

``[run]``          duration and the control/physics timing
``[reference]``    the commanded depth schedule r(t)
``[plant]``        which plant and how the vehicle differs from nominal
``[disturbance]``  currents (constant, Gauss-Markov, vertical), near-surface waves, v(t)
``[sensors]``      noise n(t), bias, quantisation, delay, dropout of each measurement
``[controller]``   which controller and overrides of its tuning

Every key is checked on load: an unknown key, a wrong type or a value out of range is a
:class:`ScenarioError` that names the file and the dotted key. Defaults live here and only
here; the example files in ``experiments/configs/`` set what differs from them.

Units: SI and radians. Depth is positive down, currents are NED (north, east, down) in m/s.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

from mpc.schema import INTERNAL, ConfigError, build, check_keys, fail, rule, settings
from mpc.config import MPCConfig
from mpc.pid import PIDConfig

PlantKind = Literal["paper", "linearized", "mujoco"]
ControllerKind = Literal["mpc", "mpc_unconstrained", "pid"]
#: The plant kinds (:func:`auvsim.sim.factories.build_plant`) and controller kinds
#: (:func:`auvsim.sim.factories.build_controller`) a scenario, a study or a command line may name.
PLANT_KINDS: tuple[str, ...] = get_args(PlantKind)
CONTROLLER_KINDS: tuple[str, ...] = get_args(ControllerKind)


class ScenarioError(ConfigError):
    """A scenario value is missing, unknown, of the wrong type or out of range."""


#: Keys of earlier versions -> the key that replaced them (the old key is an error naming the new).
RENAMED_KEYS: dict[str, str] = {
    # W - B was called an "offset" while VehicleVariant.net_buoyancy_N is B - W: the name now says the sign
    "plant.buoyancy_offset_N": "plant.excess_weight_N",
}


def _check_renamed(dotted: str, source: str) -> None:
    """A key of an earlier version is one line naming its new name."""
    if dotted in RENAMED_KEYS:
        raise fail(ScenarioError, source, dotted, f"renamed: use {RENAMED_KEYS[dotted]!r}")


@dataclass(frozen=True)
class RunTiming:
    """Timing of a run."""

    duration_s: float = field(default=120.0, metadata=rule(0.0, 1e6, lo_open=True))
    #: MuJoCo physics step, s; the controller's Ts must be a whole number of them. ``None``
    #: keeps the MJCF's step. At most 0.01 s: the vehicle's explicit (semi-implicit Euler)
    #: integration is verified to 0.005 s and diverges from about 0.012 s (models/auv_ellipsoid/README.md).
    physics_dt_s: float | None = field(default=None, metadata=rule(0.0, 0.01, lo_open=True))


@dataclass(frozen=True)
class ReferenceSpec:
    """Piecewise-constant depth reference r(t): starts at ``initial_depth_m``.

    ``steps`` is a list of ``[time_s, depth_m]`` pairs in increasing time.
    """

    initial_depth_m: float = field(default=20.0, metadata=rule(0.0, 1e4))
    steps: tuple[tuple[float, float], ...] = ((10.0, 30.0), (80.0, 25.0))

    @property
    def first_manoeuvre_s(self) -> float | None:
        """Time of the first reference step, s (None without steps): where a recording's
        time cursor opens."""
        return float(self.steps[0][0]) if self.steps else None


@dataclass(frozen=True)
class PlantSpec:
    """The plant and its departures from the nominal vehicle (mismatch sources).

    Scales are multiplicative on the MJCF values (1 = nominal); ``None`` keeps the MJCF value.
    """

    kind: PlantKind = "mujoco"
    #: Which vehicle (a folder of models/, ``Vehicle.load``) the mujoco and linearized plants fly.
    vehicle: str = "auv"
    speed_mps: float = field(default=5.0, metadata=rule(0.5, 15.0))
    #: Excess weight W - B added to the vehicle's own, N: positive is heavy (sinks), negative
    #: light (the vehicle's ``VehicleVariant.net_buoyancy_N`` is the opposite sign, B - W).
    excess_weight_N: float = field(default=0.0, metadata=rule(-500.0, 500.0))
    #: Vertical distance of the centre of gravity below the centre of buoyancy, m.
    cg_cb_distance_m: float | None = field(default=None, metadata=rule(0.0, 1.0))
    added_mass_scale: float = field(default=1.0, metadata=rule(0.0, 5.0))
    drag_scale: float = field(default=1.0, metadata=rule(0.0, 10.0))
    lift_scale: float = field(default=1.0, metadata=rule(0.0, 10.0))
    plane_effectiveness: float = field(default=1.0, metadata=rule(0.0, 5.0))
    servo_time_constant_s: float | None = field(default=None, metadata=rule(0.0, 5.0))
    servo_rate_limit_rad_s: float | None = field(default=None, metadata=rule(0.0, 100.0, lo_open=True))
    #: Initial pitch, rad (nose-up positive), and initial depth offset from r(0), m.
    initial_pitch_rad: float = field(default=0.0, metadata=rule(-1.0, 1.0))
    initial_depth_offset_m: float = field(default=0.0, metadata=rule(-100.0, 100.0))


@dataclass(frozen=True)
class DisturbanceSpec:
    """Water motion. All velocities NED, m/s.

    The horizontal and vertical current is ``current_ned_mps`` plus, when its sigma is
    positive, a first-order Gauss-Markov process per axis (``dc/dt = -c/tau + w``, stationary
    standard deviation ``gauss_markov_sigma_mps``). Near-surface waves add linear (Airy)
    deep-water orbital velocities, decaying as exp(-k depth). With ``measured`` the
    vertical water velocity is the measured disturbance v(t) fed forward to the MPC.
    """

    current_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gauss_markov_sigma_mps: float = field(default=0.0, metadata=rule(0.0, 5.0))
    gauss_markov_tau_s: float = field(default=60.0, metadata=rule(0.0, 1e5, lo_open=True))
    wave_height_m: float = field(default=0.0, metadata=rule(0.0, 20.0))
    wave_period_s: float = field(default=8.0, metadata=rule(0.5, 30.0))
    #: Direction the waves travel towards, rad from north.
    wave_heading_rad: float = field(default=0.0, metadata=rule(-math.pi, math.pi))
    #: Feed the measured vertical water velocity forward to the MPC as v(t); its future is
    #: unknown to the controller, so the present value is held over the preview. The
    #: measurement is perfect (no noise or delay): an upper bound on what feedforward buys.
    measured: bool = False


@dataclass(frozen=True)
class ChannelSpec:
    """One measurement channel: y_meas = quantise(y(t - delay) + bias + n(t)), with dropout.

    The noise n(t) is band-limited white noise sampled at the control rate: Gaussian with
    standard deviation ``noise_std`` per sample (the Simulink block with power
    ``noise_std**2 * Ts``). A dropped sample repeats the last delivered value.
    """

    noise_std: float = field(default=0.0, metadata=rule(0.0, 100.0))
    bias: float = field(default=0.0, metadata=rule(-100.0, 100.0))
    quantization: float = field(default=0.0, metadata=rule(0.0, 10.0))
    delay_s: float = field(default=0.0, metadata=rule(0.0, 10.0))
    dropout_probability: float = field(default=0.0, metadata=rule(0.0, 1.0))


@dataclass(frozen=True)
class SensorSpec:
    """Measurements; units follow the channel: depth (m, pressure sensor), pitch (rad,
    AHRS), pitch rate (rad/s, gyro) and heave velocity (m/s, DVL, relative to water).

    The MPC and the PID are fed depth and pitch; pitch rate and heave are measured and
    recorded beside the truth (for estimators and controllers that use them).
    """

    depth: ChannelSpec = ChannelSpec(noise_std=0.05)
    pitch: ChannelSpec = ChannelSpec()
    pitch_rate: ChannelSpec = ChannelSpec()
    heave: ChannelSpec = ChannelSpec()


@dataclass(frozen=True)
class ControllerSpec:
    """Which controller flies the vehicle.

    ``config`` names the controller TOML (relative to the scenario file, or to
    ``experiments/configs/``); ``variant`` selects its table (``constrained`` adds the
    physical bounds). ``overrides`` replaces individual MPC keys; ``pid`` the PID gains.
    """

    kind: ControllerKind = "mpc"
    config: str = "controller.toml"
    variant: Literal["unconstrained", "constrained"] = "constrained"
    overrides: Mapping[str, Any] = field(default_factory=dict)
    pid: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Scenario:
    """A complete closed-loop scenario (see module docstring)."""

    name: str = "scenario"
    run: RunTiming = RunTiming()
    reference: ReferenceSpec = ReferenceSpec()
    plant: PlantSpec = PlantSpec()
    disturbance: DisturbanceSpec = DisturbanceSpec()
    sensors: SensorSpec = SensorSpec()
    controller: ControllerSpec = ControllerSpec()
    #: Where the scenario was read from (for relative paths and messages); not a TOML key.
    source: str = field(default="<defaults>", metadata=INTERNAL)

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario as plain TOML-serialisable data (round-trips with load)."""
        return _to_plain(self)

    def with_values(self, values: Mapping[str, Any]) -> "Scenario":
        """A copy with dotted keys replaced, e.g. ``{"plant.speed_mps": 4.0}``; validated."""
        data = self.to_dict()
        for dotted, value in values.items():
            _check_renamed(dotted, self.source)
            node = data
            parts = dotted.split(".")
            for part in parts[:-1]:
                if not isinstance(node.get(part), dict):
                    raise fail(ScenarioError, self.source, dotted, "unknown key")
                node = node[part]
            if parts[-1] not in node and not _is_optional_field(Scenario, parts):
                raise fail(ScenarioError, self.source, dotted, "unknown key")
            node[parts[-1]] = value
        return scenario_from_mapping(data, source=self.source)


def _is_optional_field(cls: type, parts: list[str]) -> bool:
    """Whether the dotted path names a real field (one whose default may be omitted)."""
    for i, part in enumerate(parts):
        if part not in settings(cls):
            return False
        if i < len(parts) - 1:
            tp = typing.get_type_hints(cls)[part]
            if not (isinstance(tp, type) and dataclasses.is_dataclass(tp)):
                return False
            cls = tp
    return True


def _to_plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj):
        return {
            f.name: _to_plain(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if not f.metadata.get("internal") and getattr(obj, f.name) is not None
        }
    if isinstance(obj, Mapping):
        return {k: _to_plain(v) for k, v in obj.items()}
    if isinstance(obj, tuple):
        return [_to_plain(v) for v in obj]
    return obj


def scenario_from_mapping(data: Mapping[str, Any], source: str = "<mapping>") -> Scenario:
    """Build and validate a :class:`Scenario` from TOML-shaped data."""
    for dotted in RENAMED_KEYS:
        section, _, key = dotted.rpartition(".")
        table = data.get(section) if section else data
        if isinstance(table, Mapping) and key in table:
            _check_renamed(dotted, source)
    scenario = build(Scenario, data, source, "", ScenarioError)
    scenario = dataclasses.replace(scenario, source=source)
    _check_consistency(scenario)
    return scenario


def _check_consistency(s: Scenario) -> None:
    src = s.source
    times = [t for t, _ in s.reference.steps]
    if any(b <= a for a, b in zip(times, times[1:], strict=False)):
        raise fail(ScenarioError, src, "reference.steps", f"expected increasing times, got {times}")
    if any(t <= 0 for t in times):
        raise fail(ScenarioError, src, "reference.steps", f"expected times > 0 (the run starts level at "
                                                          f"reference.initial_depth_m), got {times}")
    # Controller tables are checked here too (their values when the controller is built):
    # a misspelt key must not be ignored because this run happens to fly the other controller.

    for table, cls in (("overrides", MPCConfig), ("pid", PIDConfig)):
        check_keys(getattr(s.controller, table), settings(cls), src, f"controller.{table}", ScenarioError)
    if s.reference.initial_depth_m + s.plant.initial_depth_offset_m < 0:
        raise fail(ScenarioError, src, "plant.initial_depth_offset_m",
                   f"expected a start at or below the surface, got {s.reference.initial_depth_m} + "
                   f"{s.plant.initial_depth_offset_m} m < 0 (puts the start above the surface)")
    # Local: auvsim.plant.vehicles reads vehicle files through this module (import cycle).
    from auvsim.plant.vehicles import vehicle_names  # noqa: PLC0415

    if s.plant.vehicle not in vehicle_names():
        raise fail(ScenarioError, src, "plant.vehicle", f"expected a shipped vehicle ({', '.join(vehicle_names())}), "
                                                        f"got {s.plant.vehicle!r}")
    for i, (_, depth) in enumerate(s.reference.steps):
        if depth < 0:
            raise fail(ScenarioError, src, f"reference.steps[{i}]", f"expected a depth >= 0, got {depth}")


def read_toml(path: Path | str, error: type[Exception], what: str) -> dict[str, Any]:
    """The TOML document at ``path``; a missing file or bad TOML raises ``error`` naming it."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise fail(error, str(p), "", f"{what} file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise fail(error, str(p), "", f"not valid TOML: {exc}") from None


def load_scenario(path: Path | str) -> Scenario:
    """Read and validate a scenario TOML file; errors name the file and the key."""
    return scenario_from_mapping(read_toml(path, ScenarioError, "scenario"), source=str(path))
