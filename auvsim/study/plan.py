"""Planning a study: a TOML file that names a base scenario and what to vary, validated whole at load.

A study expands into a deterministic list of :class:`PlannedRun` (plant, controller, dotted
scenario overrides, noise seed), each with a stable id, which :mod:`auvsim.study.execute`
flies. Everything that can be known before the first run is checked by :func:`load_study`
(see "Validation" below); a run can then fail only for reasons found by flying it (a trim
that does not exist, a diverged vehicle, a crash).

Study file (every key below is checked: an unknown key, a wrong type or a value out of
range is a :class:`StudyError` naming the study file and the key)::

    name = "speed_buoyancy"                 # required, [A-Za-z0-9_-]+
    description = "..."                      # optional free text
    base_scenario = "speed_buoyancy_base.toml"   # required, relative to the study file
    plants = ["mujoco"]                      # subset of paper, linearized, mujoco
    controllers = ["mpc", "pid"]             # subset of mpc, mpc_unconstrained, pid
    seeds = [0, 1]                           # noise seeds of the grid, attribution and ladder
                                             # runs (or {first = 0, count = 10})

    [overrides]                              # dotted scenario keys fixed for every run
    "run.duration_s" = 60.0

    [grid]                                   # cartesian product of the listed values
    "plant.speed_mps" = [3.0, 5.0, 7.0]
    "plant.excess_weight_N" = [-20.0, 0.0, 20.0]
    "plant.kind" = ["paper", "mujoco"]       # a grid over plant.kind / controller.kind
                                             # replaces `plants` / `controllers` for the grid

    [monte_carlo]                            # random draws of scenario values
    samples = 50                             # draws (saltelli: base draws N, see below)
    seed = 7                                 # seeds the draws and the runs' noise seeds
    method = "random"                        # random | lhs | sobol | saltelli
    repeats = 1                              # noise realisations per draw
    [monte_carlo.parameters."plant.drag_scale"]
    distribution = "uniform"                 # low, high
    low = 0.8
    high = 1.2
    [monte_carlo.parameters."sensors.depth.bias"]
    distribution = "normal"                  # mean, std, optional low/high (truncated normal)
    mean = 0.0
    std = 0.05
    [monte_carlo.parameters."plant.servo_time_constant_s"]
    distribution = "choice"                  # values, equally likely
    values = [0.05, 0.1, 0.3]

    [attribution]                            # each source alone from the nominal, then all
    metric = "iae_depth"                     # the metric whose change is attributed
    plants = ["mujoco"]                      # default: the study's plants (also: controllers, seeds)
    include_all = true                       # also run every source together
    [attribution.nominal]                    # overrides defining "no mismatch"
    [attribution.sources.buoyancy]           # a source: a named set of dotted overrides
    "plant.excess_weight_N" = 20.0

    [ladder]                                 # the same scenarios on a ladder of plants
    plants = ["paper", "linearized", "mujoco"]   # optional controllers, seeds: default the study's
    [ladder.cases.nominal]                   # named override sets (default: one, no overrides)

    [output]
    heatmap_axes = ["plant.speed_mps", "plant.excess_weight_N"]   # default: first two grid keys
    heatmap_metrics = ["iae_depth", "max_abs_depth_error_m"]
    record_runs = 6                          # runs re-flown into recording.rrd (0: none)
    trace_dt_s = 1.0                         # depth trace kept per run, s (0: none)

Sections combine as a union: the grid, the Monte Carlo draws, the attribution set and the
ladder each contribute their runs (times plants, controllers and seeds); a run that two
sections share (same plant, controller, overrides and seed) is flown once and carries both
tags. With no section, the study is the base scenario alone on every plant x controller x
seed.

Monte Carlo: every method maps points u of the unit hypercube through each parameter's
inverse CDF (a normal with low/high is the truncated normal). ``random``: independent
uniform u, one stream per parameter (adding a parameter leaves the others' draws
unchanged); ``lhs``: a Latin hypercube (``scipy.stats.qmc.LatinHypercube``, its
points shuffled to lower the centred discrepancy, ``optimization="random-cd"``, up to
2048 points); ``sobol``:
a scrambled Sobol sequence (``samples`` must be a power of 2); ``saltelli``: two
independent Sobol blocks A and B of N = ``samples`` rows and the d blocks AB_i (A with
column i from B), N (d + 2) draws for first-order and total Sobol indices
(:mod:`auvsim.study.stats`). Each draw and repeat gets its own noise seed (drawn from
``seed``), shared by the controllers (common random numbers for paired comparisons); an
AB_i row flies with the noise seed of its A row.

Deterministic configurations (no sensor noise or dropout, no Gauss-Markov current: nothing
in the run draws a random number) are flown once, with the first seed, whatever the
number of seeds or repeats: more seeds would be identical runs.

Validation (:func:`load_study`): the study, base scenario and controller files are read
(a directory, a missing file, bad TOML or non-UTF-8 text is a named error); every override
value is applied to the base scenario; every combination of the grid keys that act jointly
(reference, run timing, controller settings, kinds, initial depth offset) is validated
together; each distinct controller is built once and its ``Ts`` checked to divide the
duration; on MuJoCo plants the physics step must divide ``Ts``. Run counts are computed
before anything is expanded, so :func:`plan_size` of a 10^6-run grid costs nothing and
:func:`expand_study` refuses a plan above ``max_runs`` with :class:`PlanTooLarge`.

Run ids: the first 16 hex digits of SHA-256 over the canonical JSON of (base digest, plant,
controller, sorted overrides, seed). The base digest covers the resolved base scenario
(with the study's fixed overrides), the controller tuning file it names and the vehicle's
MJCF. What code and packages produced a result is not part of the id but of the results
generation (:mod:`auvsim.study.version`).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import numpy as np

from auvsim.config.scenario import CONTROLLER_KINDS, PLANT_KINDS, Scenario, ScenarioError, scenario_from_mapping
from mpc.schema import ConfigError, Rule, check_integer, check_keys, check_number, check_table, fail, whole_multiple
from auvsim.study.version import models_digest
from auvsim.plant.vehicle import Vehicle, VehicleVariant
from auvsim.sim.factories import build_controller, resolve_config_path
from scipy.stats import qmc
from scipy.stats import norm, truncnorm

DISTRIBUTIONS: tuple[str, ...] = ("uniform", "normal", "choice")
SAMPLING_METHODS: tuple[str, ...] = ("random", "lhs", "sobol", "saltelli")
#: Plants integrated by MuJoCo's physics step (the linearised plant is discretised exactly).
MUJOCO_STEPPED_PLANTS: tuple[str, ...] = ("mujoco",)
#: Default size guard of a plan, runs (``max_runs`` of :func:`expand_study`).
DEFAULT_MAX_RUNS = 200_000

#: Scalar metrics a study can map or attribute (see :func:`auvsim.study.tables.scalar_metrics`).
SCALAR_METRICS: tuple[str, ...] = (
    "iae_depth",  # integral of |z - r|, m s
    "ise_depth",  # integral of (z - r)^2, m^2 s
    "max_abs_depth_error_m",
    "overshoot_m",
    "settling_time_s",  # the longest 2 % settling time over the reference steps, s
    "abs_steady_state_offset_m",  # |mean depth error| over the last 10 % of the run, m (NaN: never settled)
    "steady_state_offset_m",
    "max_abs_delta_rad",
    "max_abs_delta_rate_rad_s",
    "max_abs_theta_rad",
    "active_constraint_fraction",
    "constraint_violations",  # samples beyond a physical bound, all bounds together
    "max_epsilon",
    "qp_not_solved",  # samples whose input is not from a verified solution (held; QPStatus.ok false)
    # The controller's own model replayed with the applied inputs from its estimate, 10 samples
    # ahead, against the true depth: model mismatch seen in closed loop, m (MPC only).
    "model_replay_rms_depth_10_step_m",
)

#: Unit of each scalar metric (colour bars, table headers).
METRIC_UNITS: dict[str, str] = {
    "iae_depth": "m s", "ise_depth": "m^2 s", "max_abs_depth_error_m": "m", "overshoot_m": "m",
    "settling_time_s": "s", "abs_steady_state_offset_m": "m", "steady_state_offset_m": "m",
    "max_abs_delta_rad": "rad", "max_abs_delta_rate_rad_s": "rad/s", "max_abs_theta_rad": "rad",
    "active_constraint_fraction": "1", "constraint_violations": "samples", "max_epsilon": "1",
    "qp_not_solved": "samples", "model_replay_rms_depth_10_step_m": "m",
}

_NAME_RE = re.compile(r"^[A-Za-z0-9_\-]+$")
#: Scenario keys read together by a check (scenario consistency, control and physics timing,
#: controller construction): combinations of grid values under these prefixes are validated
#: jointly; any other key is validated value by value (nothing reads it together with another).
_COUPLED_PREFIXES: tuple[str, ...] = ("reference", "run", "controller", "plant.kind", "plant.initial_depth_offset_m",
                                      "disturbance.measured")
#: Keys a run's randomness depends on (see :func:`is_deterministic`).
_RANDOM_PREFIXES: tuple[str, ...] = ("sensors", "disturbance")
_KIND_KEYS = {"plant.kind": "plants", "controller.kind": "controllers"}


class StudyError(ConfigError):
    """A study file value is missing, unknown, of the wrong type or out of range, or the plan
    it describes cannot be flown (found at load, before any run)."""


class PlanTooLarge(StudyError):
    """The plan has more runs than the size guard allows (pass a larger ``max_runs``)."""


Override = tuple[str, Any]


@dataclass(frozen=True)
class Distribution:
    """One Monte Carlo parameter: the dotted scenario key and its distribution.

    ``uniform``: on [low, high). ``normal``: mean, std, truncated to [low, high] when
    given. ``choice``: one of ``values`` with equal probability.
    """

    key: str
    kind: Literal["uniform", "normal", "choice"]
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None
    values: tuple[Any, ...] = ()

    def ppf(self, u: np.ndarray) -> list[Any]:
        """The values at probabilities ``u`` in [0, 1) (inverse CDF), as plain Python values."""
        u = np.asarray(u, dtype=float)
        if self.kind == "uniform":
            assert self.low is not None and self.high is not None  # required by the loader
            return [float(v) for v in self.low + u * (self.high - self.low)]
        if self.kind == "normal":
            assert self.mean is not None and self.std is not None  # required by the loader

            if self.low is None and self.high is None:
                v = norm.ppf(u, loc=self.mean, scale=self.std)
            else:
                a = -np.inf if self.low is None else (self.low - self.mean) / self.std
                b = np.inf if self.high is None else (self.high - self.mean) / self.std
                v = truncnorm.ppf(u, a, b, loc=self.mean, scale=self.std)
            return [float(x) for x in v]
        idx = np.minimum((u * len(self.values)).astype(int), len(self.values) - 1)
        return [self.values[i] for i in idx]


@dataclass(frozen=True)
class MonteCarloSpec:
    """Random draws of every parameter (see module docstring for ``method``)."""

    samples: int
    seed: int
    parameters: tuple[Distribution, ...]
    method: Literal["random", "lhs", "sobol", "saltelli"] = "random"
    repeats: int = 1

    @property
    def n_draws(self) -> int:
        """Distinct parameter sets: ``samples``, or N (d + 2) for ``saltelli``."""
        return self.samples * (len(self.parameters) + 2) if self.method == "saltelli" else self.samples


@dataclass(frozen=True)
class AttributionSpec:
    """Mismatch sources switched on one at a time from a nominal, then all together."""

    metric: str
    plants: tuple[str, ...]
    nominal: tuple[Override, ...]
    sources: tuple[tuple[str, tuple[Override, ...]], ...]
    include_all: bool = True
    controllers: tuple[str, ...] | None = None
    seeds: tuple[int, ...] | None = None


@dataclass(frozen=True)
class LadderSpec:
    """The same cases flown on each plant of the ladder (eq. 13 -> linearised -> MuJoCo)."""

    plants: tuple[str, ...]
    cases: tuple[tuple[str, tuple[Override, ...]], ...]
    controllers: tuple[str, ...] | None = None
    seeds: tuple[int, ...] | None = None


@dataclass(frozen=True)
class OutputSpec:
    """What the sweep writes besides the results (see module docstring)."""

    heatmap_axes: tuple[str, str] | None = None
    heatmap_metrics: tuple[str, ...] = ("iae_depth", "max_abs_depth_error_m")
    record_runs: int = 6
    trace_dt_s: float = 1.0


@dataclass(frozen=True)
class PlannedRun:
    """One closed-loop run of a study.

    Attributes:
        id: stable hex id (see module docstring).
        plant: plant kind for :func:`auvsim.sim.factories.build_plant`.
        controller: controller kind for :func:`auvsim.sim.factories.build_controller`.
        overrides: sorted (dotted key, value) pairs applied to the study's base scenario.
        seed: seed of the sensor noise and water motion.
        tags: which study sections asked for the run, e.g. ``("grid",)`` or
            ``("attribution/mujoco/source/buoyancy",)``; not part of the id.
    """

    id: str
    plant: str
    controller: str
    overrides: tuple[Override, ...]
    seed: int
    tags: tuple[str, ...] = ()

    @property
    def overrides_dict(self) -> dict[str, Any]:
        return dict(self.overrides)


@dataclass(frozen=True)
class Study:
    """A validated study (see module docstring). ``base`` already holds the fixed overrides."""

    name: str
    description: str
    source: str
    base_scenario_path: Path
    base: Scenario
    base_digest: str
    plants: tuple[str, ...]
    controllers: tuple[str, ...]
    seeds: tuple[int, ...]
    overrides: tuple[Override, ...] = ()
    grid: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    monte_carlo: MonteCarloSpec | None = None
    attribution: AttributionSpec | None = None
    ladder: LadderSpec | None = None
    output: OutputSpec = field(default_factory=OutputSpec)
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)
    #: the controller tuning files the plan reads (absolute paths), for versioning
    controller_files: tuple[Path, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """The study as read (TOML-shaped), with the base scenario path made absolute."""
        d = json.loads(json.dumps(self.raw))
        d["base_scenario"] = str(self.base_scenario_path)
        return d

    @property
    def all_controllers(self) -> tuple[str, ...]:
        """Every controller kind some section of the study flies, in first-mention order."""
        kinds = list(self.controllers)
        for k in dict(self.grid).get("controller.kind", ()):
            if k not in kinds:
                kinds.append(k)
        for sec in (self.attribution, self.ladder):
            for k in (sec.controllers or ()) if sec is not None else ():
                if k not in kinds:
                    kinds.append(k)
        return tuple(kinds)

    @property
    def all_plants(self) -> tuple[str, ...]:
        """Every plant kind some section of the study flies."""
        kinds = list(self.plants)
        for k in dict(self.grid).get("plant.kind", ()):
            if k not in kinds:
                kinds.append(k)
        for sec in (self.attribution, self.ladder):
            for k in sec.plants if sec is not None else ():
                if k not in kinds:
                    kinds.append(k)
        return tuple(kinds)

    def expand(self, max_runs: int | None = DEFAULT_MAX_RUNS) -> list[PlannedRun]:
        """The study's runs in a deterministic order (see :func:`expand_study`)."""
        return expand_study(self, max_runs=max_runs)


# --------------------------------------------------------------------------- loading
def _err(source: str, key: str, msg: str) -> StudyError:
    return fail(StudyError, source, key, msg)


def _check_keys(table: Mapping[str, Any], allowed: Sequence[str], source: str, prefix: str) -> None:
    check_keys(table, allowed, source, prefix, StudyError)


def _table(value: Any, source: str, key: str) -> Mapping[str, Any]:
    return check_table(value, key, source, StudyError)


def _number(value: Any, source: str, key: str, lo: float | None = None, hi: float | None = None,
            lo_open: bool = False) -> float:
    return check_number(value, key, source, Rule(lo, hi, lo_open), StudyError)


def _integer(value: Any, source: str, key: str, lo: int | None = None, hi: int | None = None) -> int:
    return check_integer(value, key, source, lo, hi, StudyError)


def _kinds(value: Any, allowed: tuple[str, ...], source: str, key: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not value:
        raise _err(source, key, f"expected a non-empty array of {', '.join(allowed)}, got {value!r}")
    for i, v in enumerate(value):
        if v not in allowed:
            raise _err(source, f"{key}[{i}]", f"expected one of {', '.join(allowed)}, got {v!r}")
    if len(set(value)) != len(value):
        raise _err(source, key, f"expected each kind once, got {value!r}")
    return tuple(value)


def _canonical_value(scenario: Scenario, key: str) -> Any:
    """The value at dotted ``key`` of the validated scenario, as plain data."""
    node: Any = scenario.to_dict()
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return None  # an optional key set to None is dropped by to_dict
        node = node[part]
    return node


def _apply(base: Scenario, overrides: Mapping[str, Any], source: str,
           key: str) -> tuple[Scenario, tuple[Override, ...]]:
    """Validate ``overrides`` on ``base``; return the scenario and the canonical overrides."""
    try:
        scenario = base.with_values(dict(overrides))
    except ScenarioError as exc:
        raise _err(source, key, str(exc)) from None
    canon = tuple(sorted((k, _canonical_value(scenario, k)) for k in overrides))
    return scenario, canon


def _overrides_table(value: Any, source: str, key: str) -> dict[str, Any]:
    table = _table(value, source, key)
    out: dict[str, Any] = {}
    for k, v in table.items():
        if isinstance(v, Mapping) and "." not in k:
            # TOML read a dotted key without quotes as nested tables: flatten it back.
            for kk, vv in _overrides_table(v, source, f"{key}.{k}").items():
                out[f"{k}.{kk}"] = vv
        else:
            out[k] = v
    return out


def _flatten_dotted(table: Mapping[str, Any], source: str, key: str) -> dict[str, Any]:
    """A table of dotted scenario keys -> values, accepting quoted or bare dotted keys.

    A bare TOML key ``plant.speed_mps = 4.0`` arrives nested (``{"plant": {"speed_mps":
    4.0}}``); a quoted one ``"plant.speed_mps" = 4.0`` arrives flat. Whole-table values
    (``"controller.pid" = {kp_depth = 0.1}``) must be quoted.
    """
    return _overrides_table(table, source, key)


def read_study_toml(path: Path, what: str = "study") -> dict[str, Any]:
    """The TOML document at ``path``; every way of not being one is a :class:`StudyError`.

    A missing file, a directory, an unreadable file, text that is not UTF-8 and invalid TOML
    each give one message naming the file.
    """
    p = Path(path)
    if p.is_dir():
        raise StudyError(f"{p}: is a directory, not a {what} file (give the .toml file inside it)")
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise StudyError(f"{p}: {what} file not found") from None
    except OSError as exc:
        raise StudyError(f"{p}: cannot read the {what} file: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise StudyError(f"{p}: the {what} file is not UTF-8 text (byte {exc.start}: {raw[exc.start:exc.start + 1]!r});"
                         f" TOML files must be UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{p}: not valid TOML: {exc}") from None


def study_from_mapping(data: Mapping[str, Any], source: str = "<mapping>", base_dir: Path | None = None) -> Study:
    """Build and validate a :class:`Study` from TOML-shaped data (see module docstring)."""
    _check_keys(data, ("name", "description", "base_scenario", "plants", "controllers", "seeds", "overrides",
                       "grid", "monte_carlo", "attribution", "ladder", "output"), source, "")
    name, description = _name_and_description(data, source)
    base_path, base0 = _base_scenario(data, source, base_dir)

    plants = _kinds(data.get("plants", ["paper"]), PLANT_KINDS, source, "plants")
    controllers = _kinds(data.get("controllers", ["mpc"]), CONTROLLER_KINDS, source, "controllers")
    seeds = _seeds(data.get("seeds", [0]), source)

    fixed = _flatten_dotted(data.get("overrides", {}), source, "overrides")
    _no_kind_keys(fixed, source, "overrides")
    base, fixed_canon = _apply(base0, fixed, source, "overrides")
    digest = _base_digest(base)

    grid = _grid(data["grid"], base, source) if "grid" in data else []
    mc = _monte_carlo(data["monte_carlo"], base, source) if "monte_carlo" in data else None
    attribution = _attribution(data["attribution"], base, plants, source) if "attribution" in data else None
    ladder = _ladder(data["ladder"], base, source) if "ladder" in data else None
    output = _output(data.get("output", {}), grid, source)

    study = Study(
        name=name, description=description, source=source, base_scenario_path=base_path, base=base,
        base_digest=digest, plants=plants, controllers=controllers, seeds=seeds, overrides=fixed_canon,
        grid=tuple(grid), monte_carlo=mc, attribution=attribution, ladder=ladder, output=output,
        raw=json.loads(json.dumps(data)),
    )
    files = check_plan(study)
    return Study(**{**{f: getattr(study, f) for f in study.__dataclass_fields__}, "controller_files": files})


def _name_and_description(data: Mapping[str, Any], source: str) -> tuple[str, str]:
    """The study's ``name`` (required; letters, digits, '_', '-') and ``description``."""
    if "name" not in data:
        raise _err(source, "name", "expected a name, got none (the key is required)")
    name = data["name"]
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise _err(source, "name", f"expected a string of letters, digits, '_' or '-', got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise _err(source, "description", f"expected a string, got {description!r}")
    return name, description


def _base_scenario(data: Mapping[str, Any], source: str, base_dir: Path | None) -> tuple[Path, Scenario]:
    """The ``base_scenario`` file (required; relative to ``base_dir``, None: the working
    directory), resolved, and its scenario."""
    if "base_scenario" not in data:
        raise _err(source, "base_scenario",
                   "expected the scenario file every run starts from, got none (the key is required)")
    if not isinstance(data["base_scenario"], str):
        raise _err(source, "base_scenario", f"expected a path string, got {data['base_scenario']!r}")
    base_path = ((base_dir or Path.cwd()) / data["base_scenario"]).resolve()
    try:
        base0 = scenario_from_mapping(read_study_toml(base_path, "base scenario"), source=str(base_path))
    except (StudyError, ScenarioError) as exc:
        raise _err(source, "base_scenario", str(exc)) from None
    return base_path, base0


def _grid(value: Any, base: Scenario, source: str) -> list[tuple[str, tuple[Any, ...]]]:
    """The ``grid`` table: each dotted key with its values (kinds checked, values canonical)."""
    gtab = _flatten_dotted(_table(value, source, "grid"), source, "grid")
    if not gtab:
        raise _err(source, "grid", "expected at least one dotted key with its values, got an empty table")
    return [(k, _grid_values(k, values, base, source)) for k, values in gtab.items()]


def _grid_values(k: str, values: Any, base: Scenario, source: str) -> tuple[Any, ...]:
    """The values of grid key ``k``: kinds for plant.kind / controller.kind, else each value
    validated on ``base`` and made canonical (each once)."""
    gk = f"grid.{k}"
    if not isinstance(values, list) or not values:
        raise _err(source, gk, f"expected a non-empty array of values, got {values!r}")
    if k in _KIND_KEYS:
        return _kinds(values, PLANT_KINDS if k == "plant.kind" else CONTROLLER_KINDS, source, gk)
    canon_vals = [_apply(base, {k: v}, source, f"{gk}[{i}]")[1][0][1] for i, v in enumerate(values)]
    if len({json.dumps(v, sort_keys=True) for v in canon_vals}) != len(canon_vals):
        raise _err(source, gk, f"expected each value once, got {values!r}")
    return tuple(canon_vals)


def _no_kind_keys(overrides: Mapping[str, Any], source: str, key: str) -> None:
    """plant.kind / controller.kind choose what a run flies: only ``plants``, ``controllers``
    and a grid over them may set them (an override elsewhere would be silently ignored)."""
    for k, where in _KIND_KEYS.items():
        if k in overrides:
            raise _err(source, f"{key}.{k}", f"cannot be set here: list the kinds in `{where} = [...]` "
                                            f"(or make {k!r} a grid key)")


def _seeds(value: Any, source: str, key: str = "seeds") -> tuple[int, ...]:
    if isinstance(value, Mapping):
        _check_keys(value, ("first", "count"), source, key)
        first = _integer(value.get("first", 0), source, f"{key}.first", 0, 2**32 - 1)
        count = _integer(value.get("count", 1), source, f"{key}.count", 1, 100000)
        return tuple(range(first, first + count))
    if not isinstance(value, list) or not value:
        raise _err(source, key, f"expected a non-empty array of integers or {{first, count}}, got {value!r}")
    seeds = tuple(_integer(v, source, f"{key}[{i}]", 0, 2**32 - 1) for i, v in enumerate(value))
    if len(set(seeds)) != len(seeds):
        raise _err(source, key, f"expected each seed once, got {list(seeds)}")
    return seeds


def _monte_carlo(value: Any, base: Scenario, source: str) -> MonteCarloSpec:
    tab = _table(value, source, "monte_carlo")
    _check_keys(tab, ("samples", "seed", "parameters", "method", "repeats"), source, "monte_carlo")
    samples = _integer(tab.get("samples", 0), source, "monte_carlo.samples", 1, 1_000_000)
    seed = _integer(tab.get("seed", 0), source, "monte_carlo.seed", 0, 2**32 - 1)
    repeats = _integer(tab.get("repeats", 1), source, "monte_carlo.repeats", 1, 10_000)
    method = _sampling_method(tab.get("method", "random"), samples, source)
    params_tab = _table(tab.get("parameters", {}), source, "monte_carlo.parameters")
    if not params_tab:
        raise _err(source, "monte_carlo.parameters", "expected at least one parameter table, got an empty table")
    params = tuple(_mc_parameter(k, spec, base, source) for k, spec in params_tab.items())
    return MonteCarloSpec(samples=samples, seed=seed, parameters=params, method=method, repeats=repeats)


def _sampling_method(method: Any, samples: int, source: str) -> Any:
    """``monte_carlo.method``, one of :data:`SAMPLING_METHODS`; the Sobol-based ones need 2^m samples."""
    if method not in SAMPLING_METHODS:
        raise _err(source, "monte_carlo.method", f"expected one of {', '.join(SAMPLING_METHODS)}, got {method!r}")
    if method in ("sobol", "saltelli") and samples & (samples - 1):
        raise _err(source, "monte_carlo.samples", f"expected a power of 2 for method {method!r} (a Sobol "
                                                  f"sequence is balanced only at 2^m points), got {samples}")
    return method


def _mc_parameter(k: str, value: Any, base: Scenario, source: str) -> Distribution:
    """Monte Carlo parameter ``k``'s table as a :class:`Distribution` whose whole range the
    scenario accepts."""
    pk = f"monte_carlo.parameters.{k}"
    if k in _KIND_KEYS:
        raise _err(source, pk, f"cannot be drawn: list the kinds in `{_KIND_KEYS[k]} = [...]`")
    spec = _table(value, source, pk)
    kind = spec.get("distribution")
    if kind not in DISTRIBUTIONS:
        raise _err(source, f"{pk}.distribution", f"expected one of {', '.join(DISTRIBUTIONS)}, got {kind!r}")
    if kind == "uniform":
        d, probes = _uniform(k, spec, source, pk)
    elif kind == "normal":
        d, probes = _normal(k, spec, source, pk)
    else:
        d, probes = _choice(k, spec, base, source, pk), []
    _probe_range(base, k, kind, probes, source, pk)
    return d


def _require(spec: Mapping[str, Any], needs: Sequence[str], kind: str, source: str, pk: str) -> None:
    """Every key of ``needs`` is in the parameter table ``spec`` of a ``kind`` distribution."""
    for need in needs:
        if need not in spec:
            raise _err(source, f"{pk}.{need}", f"expected a number (required for a {kind} distribution), got none")


def _uniform(k: str, spec: Mapping[str, Any], source: str, pk: str) -> tuple[Distribution, list[float]]:
    """A uniform distribution on [low, high) and the values to probe (its ends)."""
    _check_keys(spec, ("distribution", "low", "high"), source, pk)
    _require(spec, ("low", "high"), "uniform", source, pk)
    lo, hi = _number(spec["low"], source, f"{pk}.low"), _number(spec["high"], source, f"{pk}.high")
    if not hi > lo:
        raise _err(source, f"{pk}.high", f"expected a number > low = {lo}, got {hi}")
    return Distribution(k, "uniform", low=lo, high=hi), [lo, hi]


def _normal(k: str, spec: Mapping[str, Any], source: str, pk: str) -> tuple[Distribution, list[float]]:
    """A normal distribution (truncated to [low, high] where given) and the values to probe."""
    _check_keys(spec, ("distribution", "mean", "std", "low", "high"), source, pk)
    _require(spec, ("mean", "std"), "normal", source, pk)
    mean = _number(spec["mean"], source, f"{pk}.mean")
    std = _number(spec["std"], source, f"{pk}.std", 0.0, lo_open=True)
    nlo = _number(spec["low"], source, f"{pk}.low") if "low" in spec else None
    nhi = _number(spec["high"], source, f"{pk}.high") if "high" in spec else None
    if nlo is not None and nhi is not None and not nhi > nlo:
        raise _err(source, f"{pk}.high", f"expected a number > low = {nlo}, got {nhi}")
    # An untruncated normal reaches any value; probe 6 sigma (p ~ 1e-9 beyond).
    probes = [nlo if nlo is not None else mean - 6 * std, nhi if nhi is not None else mean + 6 * std]
    return Distribution(k, "normal", low=nlo, high=nhi, mean=mean, std=std), probes


def _choice(k: str, spec: Mapping[str, Any], base: Scenario, source: str, pk: str) -> Distribution:
    """A choice among ``values``, each validated on ``base`` and made canonical."""
    _check_keys(spec, ("distribution", "values"), source, pk)
    vals = spec.get("values")
    if not isinstance(vals, list) or not vals:
        raise _err(source, f"{pk}.values", f"expected a non-empty array, got {vals!r}")
    canon = [_apply(base, {k: v}, source, f"{pk}.values[{i}]")[1][0][1] for i, v in enumerate(vals)]
    return Distribution(k, "choice", values=tuple(canon))


def _probe_range(base: Scenario, k: str, kind: str, probes: Sequence[float], source: str, pk: str) -> None:
    """The scenario accepts each of ``probes`` (the ends of a distribution's range) at ``k``."""
    for v in probes:
        try:
            base.with_values({k: v})
        except ScenarioError as exc:
            hint = " (truncate the normal with low/high)" if kind == "normal" else ""
            raise _err(source, pk, f"expected a distribution the scenario accepts{hint}, got one that "
                                   f"reaches {v!r}: {exc}") from None


def _attribution(value: Any, base: Scenario, study_plants: tuple[str, ...], source: str) -> AttributionSpec:
    tab = _table(value, source, "attribution")
    _check_keys(tab, ("metric", "plants", "controllers", "seeds", "nominal", "sources", "include_all"), source,
                "attribution")
    controllers, seeds = _section_kinds(tab, source, "attribution")
    metric = tab.get("metric", "iae_depth")
    if metric not in SCALAR_METRICS:
        raise _err(source, "attribution.metric", f"expected one of {', '.join(SCALAR_METRICS)}, got {metric!r}")
    plants = _kinds(tab["plants"], PLANT_KINDS, source, "attribution.plants") if "plants" in tab else study_plants
    include_all = tab.get("include_all", True)
    if not isinstance(include_all, bool):
        raise _err(source, "attribution.include_all", f"expected true or false, got {include_all!r}")
    nominal = _flatten_dotted(tab.get("nominal", {}), source, "attribution.nominal")
    _no_kind_keys(nominal, source, "attribution.nominal")
    nominal_scn, nominal_canon = _apply(base, nominal, source, "attribution.nominal")
    src_tab = _table(tab.get("sources", {}), source, "attribution.sources")
    if not src_tab:
        raise _err(source, "attribution.sources", "expected at least one mismatch source, got an empty table")
    sources = []
    owner: dict[str, str] = {}
    for sname, so in src_tab.items():
        sk = f"attribution.sources.{sname}"
        if not _NAME_RE.match(sname):
            raise _err(source, sk, f"expected a source name of letters, digits, '_' and '-', got {sname!r}")
        so = _flatten_dotted(_table(so, source, sk), source, sk)
        _no_kind_keys(so, source, sk)
        if not so:
            raise _err(source, sk,
                       "expected at least one override (a source switches something on), got an empty table")
        for k in so:
            if k in owner:
                raise _err(source, f"{sk}.{k}", f"is also set by source {owner[k]!r}: sources must not "
                                                f"share a key, or 'all sources together' is ambiguous")
            owner[k] = sname
        _, canon = _apply(nominal_scn, so, source, sk)
        sources.append((sname, canon))
    if include_all:
        merged = {k: v for _, c in sources for k, v in c}
        _apply(nominal_scn, merged, source, "attribution.sources (all together)")
    return AttributionSpec(metric=metric, plants=plants, nominal=nominal_canon, sources=tuple(sources),
                           include_all=include_all, controllers=controllers, seeds=seeds)


def _section_kinds(tab: Mapping[str, Any], source: str, section: str
                   ) -> tuple[tuple[str, ...] | None, tuple[int, ...] | None]:
    """Optional ``controllers`` / ``seeds`` of a section (None: the study's)."""
    controllers = (_kinds(tab["controllers"], CONTROLLER_KINDS, source, f"{section}.controllers")
                   if "controllers" in tab else None)
    seeds = _seeds(tab["seeds"], source, f"{section}.seeds") if "seeds" in tab else None
    return controllers, seeds


def _ladder(value: Any, base: Scenario, source: str) -> LadderSpec:
    tab = _table(value, source, "ladder")
    _check_keys(tab, ("plants", "controllers", "seeds", "cases"), source, "ladder")
    controllers, seeds = _section_kinds(tab, source, "ladder")
    plants = _kinds(tab.get("plants", list(PLANT_KINDS)), PLANT_KINDS, source, "ladder.plants")
    cases_tab = _table(tab.get("cases", {"nominal": {}}), source, "ladder.cases")
    if not cases_tab:
        raise _err(source, "ladder.cases",
                   "expected at least one case (omit the table for one nominal case), got an empty table")
    cases = []
    for cname, co in cases_tab.items():
        ck = f"ladder.cases.{cname}"
        if not _NAME_RE.match(cname):
            raise _err(source, ck, f"expected a case name of letters, digits, '_' and '-', got {cname!r}")
        co = _flatten_dotted(_table(co, source, ck), source, ck)
        _no_kind_keys(co, source, ck)
        _, canon = _apply(base, co, source, ck)
        cases.append((cname, canon))
    return LadderSpec(plants=plants, cases=tuple(cases), controllers=controllers, seeds=seeds)


def _output(value: Any, grid: list[tuple[str, tuple[Any, ...]]], source: str) -> OutputSpec:
    tab = _table(value, source, "output")
    _check_keys(tab, ("heatmap_axes", "heatmap_metrics", "record_runs", "trace_dt_s"), source, "output")
    axes: tuple[str, str] | None = None
    grid_keys = [k for k, _ in grid]
    if "heatmap_axes" in tab:
        ax = tab["heatmap_axes"]
        if not isinstance(ax, list) or len(ax) != 2 or ax[0] == ax[1]:
            raise _err(source, "output.heatmap_axes", f"expected two different grid keys, got {ax!r}")
        for i, a in enumerate(ax):
            if a not in grid_keys:
                raise _err(source, f"output.heatmap_axes[{i}]",
                           f"expected a grid key ({', '.join(grid_keys)}), got {a!r}")
        axes = (ax[0], ax[1])
    elif len(grid_keys) >= 2:
        axes = (grid_keys[0], grid_keys[1])
    metrics = tab.get("heatmap_metrics", list(OutputSpec.heatmap_metrics))
    if not isinstance(metrics, list) or not metrics:
        raise _err(source, "output.heatmap_metrics", f"expected a non-empty array of metric names, got {metrics!r}")
    for i, m in enumerate(metrics):
        if m not in SCALAR_METRICS:
            raise _err(source, f"output.heatmap_metrics[{i}]", f"expected a run metric "
                                                               f"({', '.join(SCALAR_METRICS)}), got {m!r}")
    record_runs = _integer(tab.get("record_runs", OutputSpec.record_runs), source, "output.record_runs", 0, 64)
    trace_dt = _number(tab.get("trace_dt_s", OutputSpec.trace_dt_s), source, "output.trace_dt_s", 0.0, 3600.0)
    return OutputSpec(heatmap_axes=axes, heatmap_metrics=tuple(metrics), record_runs=record_runs,
                      trace_dt_s=trace_dt)


def _base_digest(base: Scenario) -> str:
    """Digest of the resolved base scenario, the controller tuning file it names and the
    vehicle's MJCF: editing any of them changes every run id, so a resumed sweep never
    mixes runs of two different vehicles or tunings."""

    h = hashlib.sha256()
    h.update(json.dumps(base.to_dict(), sort_keys=True).encode())
    h.update(models_digest().encode())
    try:

        h.update(resolve_config_path(base, base.controller.config).read_bytes())
    except (ScenarioError, OSError):
        h.update(b"<no controller file>")  # checked by check_plan where a controller needs it
    return h.hexdigest()


def load_study(path: Path | str) -> Study:
    """Read and validate a study TOML file and its whole plan; errors name the file and the key."""
    p = Path(path)
    data = read_study_toml(p, "study")
    return study_from_mapping(data, source=str(p), base_dir=p.resolve().parent)


# --------------------------------------------------------------------------- plan checks
def _coupled(key: str) -> bool:
    return key.startswith(_COUPLED_PREFIXES) or key in ("plant", "disturbance")


@lru_cache(maxsize=1)
def default_physics_dt_s() -> float:
    """The MJCF's physics step, s (models/scene.xml), used when ``run.physics_dt_s`` is unset."""

    return float(Vehicle(VehicleVariant()).dt)


#: (where, coupled overrides, plants, controllers): one joint combination the checks validate
OverrideSet = tuple[str, dict[str, Any], tuple[str, ...], tuple[str, ...]]


def _override_sets(study: Study) -> Iterator[OverrideSet]:
    """(where, coupled overrides, plants, controllers) for every distinct joint combination
    of the keys checks read together (see ``_COUPLED_PREFIXES``)."""
    yield from _grid_override_sets(study)
    yield from _monte_carlo_override_sets(study)
    yield from _attribution_override_sets(study)
    yield from _ladder_override_sets(study)
    if not (study.grid or study.monte_carlo or study.attribution or study.ladder):
        yield "base_scenario", {}, study.plants, study.controllers


def _grid_override_sets(study: Study) -> Iterator[OverrideSet]:
    """Every combination of the grid's coupled keys (one, empty, when none is coupled)."""
    if not study.grid:
        return
    ckeys = [(k, v) for k, v in study.grid if _coupled(k)]
    for combo in itertools.product(*(v for _, v in ckeys)):
        o = dict(zip((k for k, _ in ckeys), combo, strict=False))
        plants = (o["plant.kind"],) if "plant.kind" in o else study.plants
        ctrls = (o["controller.kind"],) if "controller.kind" in o else study.controllers
        where = "grid" + (f" combination {json.dumps(o, sort_keys=True)}" if o else "")
        yield where, o, plants, ctrls


def _monte_carlo_override_sets(study: Study) -> Iterator[OverrideSet]:
    """Each Monte Carlo draw's coupled values (one empty set when no parameter is coupled)."""
    if study.monte_carlo is None:
        return
    mc_coupled = [d.key for d in study.monte_carlo.parameters if _coupled(d.key)]
    if not mc_coupled:
        yield "monte_carlo", {}, study.plants, study.controllers
        return
    for i, s in enumerate(monte_carlo_draws(study.monte_carlo)):
        yield f"monte_carlo draw {i}", {k: s[k] for k in mc_coupled}, study.plants, study.controllers


def _attribution_override_sets(study: Study) -> Iterator[OverrideSet]:
    """The attribution's nominal, each source on it, and all sources together."""
    a = study.attribution
    if a is None:
        return
    ctrls = a.controllers or study.controllers
    nominal = dict(a.nominal)
    yield "attribution.nominal", nominal, a.plants, ctrls
    for sname, so in a.sources:
        yield f"attribution.sources.{sname}", {**nominal, **dict(so)}, a.plants, ctrls
    if a.include_all:
        yield "attribution.sources (all together)", {**nominal, **{k: v for _, so in a.sources for k, v in so}}, \
            a.plants, ctrls


def _ladder_override_sets(study: Study) -> Iterator[OverrideSet]:
    """Each case of the ladder."""
    if study.ladder is None:
        return
    for cname, co in study.ladder.cases:
        yield f"ladder.cases.{cname}", dict(co), study.ladder.plants, study.ladder.controllers or study.controllers


def check_plan(study: Study) -> tuple[Path, ...]:
    """Check what every run will need before any flies; return the controller files read.

    For each distinct joint combination: the scenario with its overrides validates; each
    controller kind builds (its tuning file exists, is UTF-8 TOML with valid values); the
    duration is a whole number of the controller's samples Ts; on a MuJoCo plant the physics
    step divides Ts. Raises :class:`StudyError` naming the section and the key.
    """

    src = study.source
    built: dict[str, float] = {}
    files: dict[str, Path] = {}
    checked: set[str] = set()
    for where, overrides, plants, ctrls in _override_sets(study):
        memo = json.dumps([overrides, plants, ctrls], sort_keys=True, default=str)
        if memo in checked:
            continue
        checked.add(memo)
        try:
            scn = study.base.with_values({k: v for k, v in overrides.items() if k not in _KIND_KEYS})
        except ScenarioError as exc:
            raise _err(src, where, str(exc)) from None
        for ctrl in ctrls:
            Ts = _controller_Ts(scn, ctrl, src, where, built, files)
            _check_timing(scn, ctrl, Ts, plants, src, where)
    return tuple(files.values())


def _controller_Ts(scn: Scenario, ctrl: str, src: str, where: str, built: dict[str, float],
                   files: dict[str, Path]) -> float:
    """The sample time Ts, s, of controller kind ``ctrl`` built for ``scn``; a build is
    memoised in ``built`` by what it reads, and the tuning file it reads is added to ``files``."""
    ckey = json.dumps([ctrl, scn.to_dict()["controller"], scn.disturbance.measured], sort_keys=True)
    if ckey not in built:
        try:
            path = resolve_config_path(scn, scn.controller.config)
            files[str(path)] = path
            read_study_toml(path, "controller tuning")  # non-UTF-8 / bad TOML named here
            built[ckey] = float(build_controller(scn, ctrl).Ts)
        except (StudyError, ScenarioError) as exc:
            raise _err(src, where, f"controller {ctrl!r}: controller.config: {exc}") from None
        except Exception as exc:  # noqa: BLE001 - any failure to build is a bad input here
            raise _err(src, where, f"controller {ctrl!r} cannot be built from "
                             f"'controller.config' = {scn.controller.config!r} and 'controller.*': "
                             f"{type(exc).__name__}: {exc}") from None
    return built[ckey]


def _check_timing(scn: Scenario, ctrl: str, Ts: float, plants: Sequence[str], src: str, where: str) -> None:
    """The run's duration is a whole number of samples Ts, s; on a MuJoCo plant the physics step divides Ts."""
    dur = scn.run.duration_s
    if not whole_multiple(dur, Ts):
        raise _err(src, where, f"run.duration_s: expected a whole number of the {ctrl} controller's "
                               f"samples Ts = {Ts} s, got {dur} s")
    if any(p in MUJOCO_STEPPED_PLANTS for p in plants):
        dt = scn.run.physics_dt_s or default_physics_dt_s()
        if not whole_multiple(Ts, dt):
            raise _err(src, where, f"run.physics_dt_s: expected a MuJoCo physics step that divides the "
                                   f"{ctrl} controller's Ts = {Ts} s, got {dt} s")


# --------------------------------------------------------------------------- expansion
def run_id(base_digest: str, plant: str, controller: str, overrides: Sequence[Override], seed: int) -> str:
    """Stable id of a run: 16 hex digits of SHA-256 over its canonical JSON."""
    doc = {"base": base_digest, "plant": plant, "controller": controller,
           "overrides": [[k, v] for k, v in sorted(overrides)], "seed": int(seed)}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:16]


#: Latin hypercubes up to this size are shuffled for low discrepancy (seconds of work; above
#: it the chance correlations of a plain hypercube, ~1/sqrt(n), are already small).
LHS_OPTIMIZE_MAX = 2048


@lru_cache(maxsize=4)
def unit_points(mc: MonteCarloSpec) -> np.ndarray:
    """(n_draws, d) points in [0, 1)^d the draws are the inverse CDFs of (see module docstring).

    ``saltelli``: rows ``[A; B; AB_1; ...; AB_d]``, each block N rows.
    """

    d, n = len(mc.parameters), mc.samples
    if mc.method == "random":
        streams = np.random.default_rng(mc.seed).spawn(d)
        return _frozen(np.column_stack([rng.random(n) for rng in streams]))
    if mc.method == "lhs":
        opt = "random-cd" if n <= LHS_OPTIMIZE_MAX else None
        return _frozen(qmc.LatinHypercube(d=d, optimization=opt, seed=np.random.default_rng(mc.seed)).random(n))
    if mc.method == "sobol":
        return _frozen(qmc.Sobol(d=d, scramble=True, seed=np.random.default_rng(mc.seed)).random(n))
    base = qmc.Sobol(d=2 * d, scramble=True, seed=np.random.default_rng(mc.seed)).random(n)
    A, B = base[:, :d], base[:, d:]
    blocks = [A, B]
    for i in range(d):
        ab = A.copy()
        ab[:, i] = B[:, i]
        blocks.append(ab)
    return _frozen(np.vstack(blocks))


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)  # shared by the cache
    return a


def monte_carlo_draws(mc: MonteCarloSpec) -> list[dict[str, Any]]:
    """The ``mc.n_draws`` override sets, in a fixed order (rows of :func:`unit_points`)."""
    u = unit_points(mc)
    cols = [d.ppf(u[:, j]) for j, d in enumerate(mc.parameters)]
    return [{d.key: cols[j][i] for j, d in enumerate(mc.parameters)} for i in range(u.shape[0])]


#: kept for callers of the first version
monte_carlo_samples = monte_carlo_draws


def noise_seed(mc_seed: int, draw: int, repeat: int) -> int:
    """The noise seed of Monte Carlo draw ``draw``, repeat ``repeat`` (32 bits)."""
    return int(np.random.SeedSequence([mc_seed, draw, repeat]).generate_state(1)[0])


def saltelli_roles(mc: MonteCarloSpec) -> list[tuple[str, int]]:
    """(block, row) of each draw: ``("A", j)``, ``("B", j)`` or ``("AB<i>", j)``; for the
    other methods every draw is ``("A", j)``."""
    if mc.method != "saltelli":
        return [("A", j) for j in range(mc.samples)]
    n, d = mc.samples, len(mc.parameters)
    return [(b, j) for b in ["A", "B"] + [f"AB{i}" for i in range(d)] for j in range(n)]


def random_elements(scenario: Scenario) -> list[str]:
    """What in a run draws random numbers (empty: the run is deterministic)."""
    out = []
    for ch in ("depth", "pitch", "pitch_rate", "heave"):
        c = getattr(scenario.sensors, ch)
        if c.noise_std > 0:
            out.append(f"sensors.{ch}.noise_std")
        if c.dropout_probability > 0:
            out.append(f"sensors.{ch}.dropout_probability")
    if scenario.disturbance.gauss_markov_sigma_mps > 0:
        out.append("disturbance.gauss_markov_sigma_mps")
    return out


def plan_size(study: Study) -> int:
    """An upper bound of the number of runs, computed without expanding (shared runs and
    deterministic configurations flown once make the plan smaller)."""
    n = 0
    grid = dict(study.grid)
    if study.grid:
        npts = math.prod(len(v) for k, v in study.grid if k not in _KIND_KEYS)
        n += (npts * len(grid.get("plant.kind", study.plants)) * len(grid.get("controller.kind", study.controllers))
              * len(study.seeds))
    if study.monte_carlo is not None:
        n += study.monte_carlo.n_draws * study.monte_carlo.repeats * len(study.plants) * len(study.controllers)
    a = study.attribution
    if a is not None:
        n += ((len(a.sources) + 1 + a.include_all) * len(a.plants) * len(a.controllers or study.controllers)
              * len(a.seeds or study.seeds))
    if study.ladder is not None:
        lad = study.ladder
        n += (len(lad.cases) * len(lad.plants) * len(lad.controllers or study.controllers)
              * len(lad.seeds or study.seeds))
    if not (study.grid or study.monte_carlo or a or study.ladder):
        n += len(study.plants) * len(study.controllers) * len(study.seeds)
    return n


def expand_study(study: Study, max_runs: int | None = DEFAULT_MAX_RUNS) -> list[PlannedRun]:
    """Every run of ``study`` in a deterministic order, duplicates merged (tags joined).

    Order: grid points (row-major over the grid keys as written), Monte Carlo draws,
    attribution (per plant: nominal, each source, all), ladder (per case, per plant); inside
    each, controllers then seeds. Values were validated at load, so this only combines
    them (about 20 us a run). Raises :class:`PlanTooLarge` when :func:`plan_size` exceeds
    ``max_runs`` (None: no guard).
    """
    bound = plan_size(study)
    if max_runs is not None and bound > max_runs:
        raise PlanTooLarge(f"{study.source}: the plan has up to {bound:,} runs, more than the size guard of "
                           f"{max_runs:,}; check the grid, or allow it explicitly (--max-plan {bound})")
    plan = _Expansion(study)
    plan.add_grid()
    plan.add_monte_carlo()
    plan.add_attribution()
    plan.add_ladder()
    if not (study.grid or study.monte_carlo or study.attribution or study.ladder):
        plan.add(study.plants, study.controllers, (), "base", study.seeds)
    return list(plan.runs.values())


class _Expansion:
    """The runs of one study as its sections add them (see :func:`expand_study`): ``runs``
    by id, a run asked for twice flown once with both tags."""

    def __init__(self, study: Study) -> None:
        self.study = study
        self.runs: dict[str, PlannedRun] = {}
        self._det_memo: dict[str, bool] = {}
        self._digest_json = json.dumps(study.base_digest)

    def deterministic(self, overrides: Sequence[Override]) -> bool:
        """Nothing in the run with ``overrides`` draws random numbers (memoised by the keys
        its randomness depends on)."""
        rel = [(k, v) for k, v in overrides if k.startswith(_RANDOM_PREFIXES)]
        key = json.dumps(rel, sort_keys=True)
        hit = self._det_memo.get(key)
        if hit is None:
            base = self.study.base
            hit = self._det_memo[key] = not random_elements(base.with_values(dict(rel)) if rel else base)
        return hit

    def canonical(self, overrides: Mapping[str, Any], key: str) -> tuple[Override, ...]:
        """``overrides`` validated on the base scenario, as sorted canonical pairs."""
        return _apply(self.study.base, overrides, self.study.source, key)[1]

    def add(self, plants: Sequence[str], ctrls: Sequence[str], canon: tuple[Override, ...], tag: str,
            seeds: Sequence[int]) -> None:
        """Every plant x controller x seed run with overrides ``canon``, tagged ``tag``
        (``{plant}`` filled in); a deterministic run is flown with its first seed only."""
        if len(seeds) > 1 and self.deterministic(canon):
            seeds = seeds[:1]  # nothing random in the run: every seed would fly the same run
        # run_id's canonical JSON, built once per override set (the same bytes as run_id)
        ov_json = json.dumps([[k, v] for k, v in sorted(canon)], sort_keys=True, separators=(",", ":"))
        for plant in plants:
            t = tag.format(plant=plant)
            for ctrl in ctrls:
                head = (f'{{"base":{self._digest_json},"controller":{json.dumps(ctrl)},"overrides":{ov_json},'
                        f'"plant":{json.dumps(plant)},"seed":')
                self._add_seeds(head, plant, ctrl, canon, t, seeds)

    def _add_seeds(self, head: str, plant: str, ctrl: str, canon: tuple[Override, ...], tag: str,
                   seeds: Sequence[int]) -> None:
        """One run per seed; ``head`` is the run id's canonical JSON up to the seed."""
        runs, sha256 = self.runs, hashlib.sha256
        for seed in seeds:
            rid = sha256(f"{head}{int(seed)}}}".encode()).hexdigest()[:16]
            old = runs.get(rid)
            if old is None:
                runs[rid] = PlannedRun(rid, plant, ctrl, canon, seed, (tag,))
            elif tag not in old.tags:
                runs[rid] = PlannedRun(rid, plant, ctrl, canon, seed, old.tags + (tag,))

    def add_grid(self) -> None:
        """Every grid point (row-major over the keys as written), on the study's seeds."""
        study = self.study
        if not study.grid:
            return
        order = sorted(range(len(study.grid)), key=lambda i: study.grid[i][0])
        keys = [study.grid[i][0] for i in order]
        kp = keys.index("plant.kind") if "plant.kind" in keys else None
        kc = keys.index("controller.kind") if "controller.kind" in keys else None
        for combo in itertools.product(*(vals for _, vals in study.grid)):
            canon = tuple((keys[n], combo[i]) for n, i in enumerate(order))
            plants = (canon[kp][1],) if kp is not None else study.plants
            ctrls = (canon[kc][1],) if kc is not None else study.controllers
            self.add(plants, ctrls, canon, "grid", study.seeds)

    def add_monte_carlo(self) -> None:
        """Every Monte Carlo draw, each on its own noise seeds (``repeats`` of them)."""
        study, mc = self.study, self.study.monte_carlo
        if mc is None:
            return
        roles = saltelli_roles(mc)
        for i, (draw, (block, row)) in enumerate(zip(monte_carlo_draws(mc), roles, strict=False)):
            canon = tuple(sorted(draw.items()))
            # an AB_i row keeps its A row's noise (the noise is not one of the swapped columns)
            seed_draw = row if block.startswith("AB") else i
            mc_seeds = [noise_seed(mc.seed, seed_draw, r) for r in range(mc.repeats)]
            tag = f"monte_carlo/{i}" if block in ("A", "B") else f"saltelli/{block}/{row}"
            if mc.method == "saltelli" and block in ("A", "B"):
                self.add(study.plants, study.controllers, canon, f"saltelli/{block}/{row}", mc_seeds)
            self.add(study.plants, study.controllers, canon, tag, mc_seeds)

    def add_attribution(self) -> None:
        """The attribution's nominal, each source on it and all sources together, per plant."""
        study, a = self.study, self.study.attribution
        if a is None:
            return
        ctrls = a.controllers or study.controllers
        seeds = a.seeds or study.seeds
        nominal = dict(a.nominal)
        self.add(a.plants, ctrls, self.canonical(nominal, "attribution.nominal"), "attribution/{plant}/nominal",
                 seeds)
        for sname, so in a.sources:
            self.add(a.plants, ctrls, self.canonical({**nominal, **dict(so)}, f"attribution.sources.{sname}"),
                     f"attribution/{{plant}}/source/{sname}", seeds)
        if a.include_all:
            merged = {**nominal, **{k: v for _, so in a.sources for k, v in so}}
            self.add(a.plants, ctrls, self.canonical(merged, "attribution.sources"), "attribution/{plant}/all",
                     seeds)

    def add_ladder(self) -> None:
        """Each case of the ladder on each of its plants."""
        study, lad = self.study, self.study.ladder
        if lad is None:
            return
        for cname, co in lad.cases:
            self.add(lad.plants, lad.controllers or study.controllers,
                     self.canonical(dict(co), f"ladder.cases.{cname}"), f"ladder/{cname}", lad.seeds or study.seeds)
