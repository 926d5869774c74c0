"""The one validation engine (mpc/schema.py): every configuration kind (scenario, study, controller
file, PID gains, VehicleVariant, vehicle hydro.toml) reports a bad key, value
or type as ``SOURCE: dotted.key: expected ..., got ...`` before any work is done, and the one
"whole number of steps" test agrees with exact rational arithmetic."""

from __future__ import annotations

import re
from fractions import Fraction
from pathlib import Path

import pytest

from auvsim.config.scenario import ScenarioError, load_scenario
from auvsim.study import StudyError, load_study
from auvsim.plant.vehicle import Vehicle, VehicleVariant
from mpc.config import MPCConfig, load_controller_configs
from mpc.pid import PIDConfig
from mpc.schema import ConfigError, whole_multiple
from auvsim.plant.vehicles import VehicleFileError, load_hydro_model, vehicle_dir

from study_files import STUDY, write_study

REPO = Path(__file__).resolve().parents[1]
#: The one format: SOURCE: key: expected WHAT, got VALUE (or "unknown ...; allowed: ...").
ONE_FORMAT = re.compile(r"^(?P<source>.+?): (?P<key>[A-Za-z_][\w.\[\]]*): (?P<msg>expected .+, got .+|unknown .+)$")


def _check(exc: BaseException, source: str, key: str) -> re.Match:
    m = ONE_FORMAT.match(str(exc))
    assert m is not None, str(exc)
    assert m["source"] == source and m["key"] == key, (str(exc), source, key)
    return m


@pytest.mark.parametrize("text, key, words", [
    ("[plant]\nspeed_mps = 'fast'\n", "plant.speed_mps", "expected a number, got 'fast' (str)"),
    ("[plant]\nspeed_mps = 99.0\n", "plant.speed_mps", "expected a number in [0.5, 15], got 99.0"),
    ("[sensors.depth]\nnoise = 0.1\n", "sensors.depth.noise", "unknown key"),
    ("[disturbance]\ncurrent_ned_mps = [0.0, 'x', 0.0]\n", "disturbance.current_ned_mps[1]", "expected a number"),
    ("[controller.pid]\nkp_dpeth = 1.0\n", "controller.pid.kp_dpeth", "unknown key"),
    ("[run]\nduration_s = true\n", "run.duration_s", "expected a number, got True (bool)"),
])
def test_scenario_errors_in_the_one_format(tmp_path: Path, text: str, key: str, words: str) -> None:
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert words in _check(err.value, str(path), key)["msg"]


@pytest.mark.parametrize("old, new, key, words", [
    ("seeds = [0, 1]", "seeds = [0, -1]", "seeds[1]", "expected an integer in [0, 4.29497e+09], got -1"),
    ("record_runs = 0", "record = 0", "output.record", "unknown key"),
    ("record_runs = 0", "record_runs = 1.5", "output.record_runs", "expected an integer, got 1.5"),
    ("[output]", "[monte_carlo]\nsamples = 'x'\n[output]", "monte_carlo.samples", "expected an integer, got 'x' (str)"),
    ('plants = ["paper"]', 'plants = ["paper", "sub"]', "plants[1]", "expected one of paper, linearized, mujoco"),
])
def test_study_errors_in_the_one_format(tmp_path: Path, old: str, new: str, key: str, words: str) -> None:
    assert old in STUDY
    path = write_study(tmp_path, STUDY.replace(old, new))
    with pytest.raises(StudyError) as err:
        load_study(path)
    assert words in _check(err.value, str(path), key)["msg"]


def test_controller_file_errors_in_the_one_format(tmp_path: Path) -> None:
    text = (REPO / "experiments" / "configs" / "controller.toml").read_text()
    bad = tmp_path / "c.toml"
    bad.write_text(text.replace("\n[constraints]\n", "\n[constraints]\nqp_eps_infeasible = 'tiny'\n"))
    with pytest.raises(ConfigError) as err:
        load_controller_configs(str(bad))
    _check(err.value, f"{bad} [mpc]+[constraints]", "qp_eps_infeasible")
    with pytest.raises(ConfigError) as err:
        MPCConfig.from_mapping({"Ts": 0.2, "p": 2.5}, source="x.toml [mpc]")
    assert _check(err.value, "x.toml [mpc]", "p")["msg"] == "expected an integer, got 2.5"
    with pytest.raises(ConfigError) as err:
        MPCConfig(Ts=0.2, y_weights=[1.0, -1.0])
    _check(err.value, "MPCConfig", "y_weights")


def test_pid_errors_in_the_one_format() -> None:
    with pytest.raises(ConfigError) as err:
        PIDConfig.from_mapping({"kp_depth": -0.1}, source="s.toml [controller.pid]")
    assert _check(err.value, "s.toml [controller.pid]", "kp_depth")["msg"] == "expected a number >= 0, got -0.1"
    with pytest.raises(ConfigError) as err:
        PIDConfig.from_mapping({"kp_dpeth": 0.1}, source="s.toml [controller.pid]")
    _check(err.value, "s.toml [controller.pid]", "kp_dpeth")
    with pytest.raises(ConfigError) as err:
        PIDConfig(p=2)
    assert _check(err.value, "PIDConfig", "p")["msg"] == "expected one of 1, got 2"


def test_vehicle_variant_errors_in_the_one_format(monkeypatch) -> None:
    built = []
    monkeypatch.setattr(Vehicle, "__init__", lambda self, *a, **k: built.append(a))
    with pytest.raises(ConfigError) as err:
        Vehicle(VehicleVariant(drag_scale="x"))
    assert _check(err.value, "VehicleVariant", "drag_scale")["msg"] == "expected a number, got 'x' (str)"
    assert isinstance(err.value, TypeError)  # as the variant's type errors always were
    with pytest.raises(ConfigError) as err:
        VehicleVariant(coefficients=(("damping.Zuw", float("nan")),))
    _check(err.value, "VehicleVariant", "coefficients[0][1]")
    with pytest.raises(ConfigError) as err:
        VehicleVariant(integrator="rk4")
    _check(err.value, "VehicleVariant", "integrator")
    assert built == []  # nothing was built: the error came first


def test_whole_multiple_against_exact_arithmetic() -> None:
    for step in (0.2, 0.005, 0.1, 1e-3, 0.25, 3.0):
        s = Fraction(step)
        for n in (0, 1, 2, 3, 7, 40, 600, 12_000, 10**6):
            value = n * step  # rounding of the product: still n whole steps
            assert whole_multiple(value, step) == n, (value, step)
            off = float(Fraction(value) + s / 100)  # a hundredth of a step off: not whole
            assert whole_multiple(off, step) is None, (off, step)
    assert whole_multiple(0.3, 0.1) == 3 and whole_multiple(8.1, 0.2) is None


@pytest.mark.parametrize("old, new, key, words", [
    ("strips = ", "strips = 2 #", "hull.strips", "expected an integer in [4, 400], got 2"),
    ('kind = "maneuvering"', 'kind = "potential"', "model.kind", "expected one of 'maneuvering', 'ellipsoid'"),
    ('Zwdot = { value = -35.5,', 'Zwdot = { value = "big",', "added_mass.Zwdot.value", "expected a number"),
    ("[hull]", "[hul]\n[hull]", "hul", "unknown table"),
])
def test_vehicle_file_errors_in_the_one_format(tmp_path: Path, old: str, new: str, key: str, words: str) -> None:
    path = tmp_path / "hydro.toml"
    text = (vehicle_dir("remus100") / "hydro.toml").read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(VehicleFileError) as err:
        load_hydro_model(path)
    assert words in _check(err.value, str(path), key)["msg"]
