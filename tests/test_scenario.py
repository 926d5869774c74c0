"""Scenario files: validation names the file and key; values round-trip."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from auvsim.config.scenario import PLANT_KINDS, PlantSpec, Scenario, ScenarioError, load_scenario, scenario_from_mapping
from auvsim.paths import CONFIG_DIR
from auvsim.results.provenance import dumps_toml
from auvsim.plant.mujoco_plant import vehicle_variant
from auvsim.plant.vehicle import Vehicle
from auvsim.sim.closed_loop import run_closed_loop
from auvsim.sim.factories import build_controller, paper_plant


@pytest.mark.parametrize(
    "text, key",
    [
        ("[plant]\nspeeed_mps = 5.0\n", "speeed_mps"),  # unknown key
        ("[plant]\nspeed_mps = 'fast'\n", "plant.speed_mps"),  # wrong type
        ("[plant]\nspeed_mps = 100.0\n", "plant.speed_mps"),  # out of range
        ("[plant]\nkind = 'submarine'\n", "plant.kind"),  # not an allowed value
        ("[sensors.depth]\ndropout_probability = 1.5\n", "sensors.depth.dropout_probability"),
        ("[disturbance]\ncurrent_ned_mps = [0.0, 0.1]\n", "disturbance.current_ned_mps"),
        ("[run]\nduration_s = 0.0\n", "run.duration_s"),  # open lower bound
        ("[reference]\nsteps = [[20.0, 5.0], [10.0, 6.0]]\n", "reference.steps"),  # times decrease
        ("[weather]\nrain = true\n", "weather"),  # unknown table
        ("[sensors]\ndepth = 3\n", "sensors.depth"),  # a table expected
        ("[disturbance]\nmeasured = 1\n", "disturbance.measured"),  # bool, not int
    ],
)
def test_bad_values_name_file_and_key(tmp_path: Path, text: str, key: str, scenario_file) -> None:
    path = scenario_file(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert str(path) in str(err.value)
    assert key in str(err.value)


def test_a_renamed_key_is_one_line_naming_its_new_name(scenario_file) -> None:
    path = scenario_file("[plant]\nbuoyancy_offset_N = 10.0\n")
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg
    assert "plant.buoyancy_offset_N: renamed" in msg and "'plant.excess_weight_N'" in msg
    with pytest.raises(ScenarioError, match="use 'plant.excess_weight_N'"):
        Scenario().with_values({"plant.buoyancy_offset_N": 10.0})


def test_excess_weight_is_weight_minus_buoyancy_on_the_vehicle() -> None:
    """The sign the name states: +10 N of excess weight makes W - B of the flown vehicle 10 N
    larger than the nominal vehicle's (VehicleVariant.net_buoyancy_N is B - W)."""
    nominal = Vehicle()
    heavy = Vehicle(vehicle_variant(PlantSpec(excess_weight_N=10.0)))
    assert heavy.weight_N - heavy.buoyancy_N == pytest.approx(nominal.weight_N - nominal.buoyancy_N + 10.0, abs=1e-6)
    assert PLANT_KINDS == ("paper", "linearized", "mujoco")


def test_invalid_toml_and_missing_file_are_reported(tmp_path: Path, scenario_file) -> None:
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(scenario_file("[plant\n"))
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "nope.toml")


def test_defaults_and_round_trip() -> None:
    s = Scenario()
    text = dumps_toml(s.to_dict())
    back = scenario_from_mapping(tomllib.loads(text))
    assert back.to_dict() == s.to_dict()
    assert back.sensors.depth.noise_std == s.sensors.depth.noise_std


def test_with_values_validates_and_replaces() -> None:
    s = Scenario()
    t = s.with_values({"plant.speed_mps": 4.0, "sensors.depth.bias": 0.3, "plant.cg_cb_distance_m": 0.02})
    assert t.plant.speed_mps == 4.0 and t.sensors.depth.bias == 0.3 and t.plant.cg_cb_distance_m == 0.02
    assert s.plant.speed_mps == 5.0  # frozen original unchanged
    with pytest.raises(ScenarioError, match="plant.speed_mps"):
        s.with_values({"plant.speed_mps": -1.0})
    with pytest.raises(ScenarioError, match="plant.nope"):
        s.with_values({"plant.nope": 1.0})


#: configurations of the analysis scripts (not scenarios; loaded by their scripts' tests)
SCRIPT_CONFIGS = {"calibrate_vehicle.toml", "compare_linearization.toml", "derive_default_vehicle.toml"}


@pytest.mark.parametrize("path", sorted(CONFIG_DIR.glob("*.toml")), ids=lambda p: p.name)
def test_shipped_scenarios_load(path: Path) -> None:
    if path.name.startswith("controller") or path.parent.name != "configs":
        pytest.skip("controller tuning, not a scenario")
    if path.name in SCRIPT_CONFIGS:
        pytest.skip("a script's own configuration (auvsim/config/script_config.py), not a scenario")
    text = tomllib.loads(path.read_text())
    if "sweep" in text or "study" in text:
        pytest.skip("study file, tested with the sweep")
    load_scenario(path)


@pytest.mark.parametrize(
    "text, key",
    [
        ("[reference]\nsteps = [[0.0, 30.0]]\n", "reference.steps"),  # a step at t = 0 would vanish
        ("[reference]\ninitial_depth_m = 2.0\n[plant]\ninitial_depth_offset_m = -3.0\n",
         "plant.initial_depth_offset_m"),
    ],
)
def test_inconsistent_values_name_the_key(tmp_path: Path, text: str, key: str, scenario_file) -> None:
    path = scenario_file(text)
    with pytest.raises(ScenarioError, match=key.replace(".", r"\.")):
        load_scenario(path)


def test_sensor_delay_must_be_whole_samples() -> None:
    s = Scenario().with_values({"plant.kind": "paper", "run.duration_s": 2.0, "sensors.depth.delay_s": 0.1})
    with pytest.raises(ScenarioError, match=r"sensors\.depth\.delay_s"):
        run_closed_loop(s, paper_plant(), build_controller(s), seed=0)  # Ts = 0.2 s


@pytest.mark.parametrize("text, key", [
    ("[controller.overrides]\nduweights = 1.0\n", "controller.overrides.duweights"),
    ("[controller.pid]\nkp_dpeth = 1.0\n", "controller.pid.kp_dpeth"),
])
def test_misspelt_controller_keys_are_errors_whatever_flies(tmp_path: Path, text: str, key: str, scenario_file) -> None:
    path = scenario_file(text)
    with pytest.raises(ScenarioError, match=key.replace(".", r"\.")):
        load_scenario(path)
