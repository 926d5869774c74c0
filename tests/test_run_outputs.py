"""What a run folder holds and gives back: round trips, units, provenance, the printed
summary, load_run and compare_runs."""

from __future__ import annotations

import json
from pathlib import Path
import os

import numpy as np
import pytest
from rerun.chunk import RrdReader

from auvsim.paths import CONFIG_DIR
from auvsim.config.scenario import load_scenario
from auvsim.results.metrics import run_metrics
from auvsim.results.runs import load_run
from auvsim.sim.closed_loop import run_closed_loop
from auvsim.sim.factories import build_controller, build_plant
PAPER = CONFIG_DIR / "paper_reproduction.toml"


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory, experiment_script) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("outputs")
    dc = experiment_script("depth_change", "depth_change_outputs")
    out = {"mpc": base / "mpc", "pid": base / "pid"}
    assert dc.main(["--out", str(out["mpc"]), "--plant", "linearized", "--duration", "30", "--seed", "7",
                    "--headless"]) == 0
    assert dc.main(["--out", str(out["pid"]), "--plant", "linearized", "--controller", "pid", "--duration", "30",
                    "--seed", "7", "--headless"]) == 0
    return out


def test_config_toml_as_scenario_reproduces_the_run_bit_for_bit(runs: dict[str, Path], tmp_path: Path,
                                                                experiment_script) -> None:
    for name, run in runs.items():
        again = tmp_path / name
        assert experiment_script("depth_change", "depth_change_outputs").main(["--out", str(again), "--scenario",
                                                                               str(run / "config.toml"),
                                           "--headless"]) == 0  # seed and duration come from config.toml
        a, b = np.load(run / "arrays.npz"), np.load(again / "arrays.npz")
        for key in a.files:
            if key in ("signal_solve_time_s", "signal_step_wall_s"):  # wall-clock timings
                continue
            assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), (name, key)
        assert json.loads((again / "provenance.json").read_text())["seed"] == 7


def test_arrays_carry_sample_time_and_units(runs: dict[str, Path]) -> None:
    z = np.load(runs["mpc"] / "arrays.npz")
    assert float(z["Ts_s"]) == pytest.approx(0.2)
    assert np.allclose(np.diff(z["signal_t"]), float(z["Ts_s"]))
    units = json.loads(str(z["units"]))
    assert units["signal_depth_m"] == "m" and units["signal_t"] == "s" and units["signal_delta_rad"] == "rad"
    assert set(units) == set(z.files) - {"Ts_s", "units", "output_names", "status_names"}


def test_provenance_has_cwd_end_status_and_wall_time(runs: dict[str, Path]) -> None:
    prov = json.loads((runs["mpc"] / "provenance.json").read_text())
    assert prov["cwd"] == os.getcwd() and prov["status"] == "completed" and prov["seed"] == 7
    assert prov["wall_time_s"] > 0 and prov["ended_utc"] >= prov["created_utc"]


def test_max_abs_delta_is_the_planes_actual_angle(tmp_path: Path) -> None:
    """With a slow servo the plane lags its command: the metric is the plane's angle."""
    sc = load_scenario(PAPER).with_values({"plant.kind": "mujoco", "run.duration_s": 30.0,
                                           "plant.servo_time_constant_s": 1.5})
    res = run_closed_loop(sc, build_plant(sc), build_controller(sc), seed=0)
    m = run_metrics(res)
    assert m["max_abs_delta_rad"] == pytest.approx(np.max(np.abs(res.signals["delta_rad"])))
    assert m["max_abs_delta_cmd_rad"] == pytest.approx(np.max(np.abs(res.signals["delta_cmd_rad"])))
    assert m["max_abs_delta_rad"] < 0.95 * m["max_abs_delta_cmd_rad"]  # the lag shows


def test_the_summary_reads_as_a_table(runs: dict[str, Path], capsys: pytest.CaptureFixture, tmp_path: Path,
                                      experiment_script) -> None:
    assert experiment_script("depth_change", "depth_change_outputs").main(["--out", str(tmp_path / "p"), "--plant",
                                                                           "linearized", "--controller", "pid",
                                       "--duration", "12", "--headless"]) == 0
    text = capsys.readouterr().out
    assert "controller pid" in text and "plant linearized" in text
    assert "{" not in text and "[39" not in text and "nan" not in text.lower()  # no Python reprs, no NaN
    assert "MPC model error" not in text  # not for the PID
    assert "samples |theta| >" in text and "IAE depth [m s]" in text and "eq. 13 plant" in text
    assert "same window: 0 to 12.0 s" in text


def test_a_diverged_run_is_compared_on_its_own_window(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                      diverging_vehicle: float, experiment_script) -> None:
    scenario = tmp_path / "up.toml"
    scenario.write_text(PAPER.read_text().replace('kind = "paper"', 'kind = "mujoco"'))
    out = tmp_path / "up"
    assert experiment_script("depth_change", "depth_change_outputs").main(["--out", str(out), "--scenario",
                                                                           str(scenario), "--duration", "60",
                                       "--headless"]) == 3
    m = json.loads((out / "metrics.json").read_text())
    n = m["metrics"]["n_samples"]
    assert m["status"] == "diverged" and 0 < n < 300
    assert m["paper_plant_metrics"]["n_samples"] == n and m["comparison_window_s"] == pytest.approx(n * 0.2)
    assert json.loads((out / "provenance.json").read_text())["status"] == "diverged"
    assert f"same window: 0 to {n * 0.2:.1f} s" in capsys.readouterr().out


def test_load_run_and_compare_runs(runs: dict[str, Path], tmp_path: Path, experiment_script) -> None:
    loaded = load_run(runs["mpc"])
    assert loaded.status == "completed" and loaded.scenario.plant.kind == "linearized"
    res = loaded.results[""]
    assert np.array_equal(res.signals["depth_m"], np.load(runs["mpc"] / "arrays.npz")["signal_depth_m"])
    assert loaded.metrics["metrics"]["iae_depth"] > 0 and loaded.units["signal_depth_m"] == "m"

    out = tmp_path / "cmp"
    assert experiment_script("compare_runs", "compare_runs_outputs").main([str(runs["mpc"]), str(runs["pid"]), "--out",
                                                                           str(out)]) == 0
    for name in ("compare_depth.png", "compare_delta.png", "compare_pitch.png", "recording.rrd", "comparison.txt"):
        assert (out / name).stat().st_size > 0, name
    cmp = json.loads((out / "comparison.json").read_text())
    d = cmp["differences_mpc_minus"]["pid"]["iae_depth"]
    m_mpc = json.loads((runs["mpc"] / "metrics.json").read_text())["metrics"]["iae_depth"]
    m_pid = json.loads((runs["pid"] / "metrics.json").read_text())["metrics"]["iae_depth"]
    assert d == pytest.approx(m_mpc - m_pid)
    ents = {str(c.entity_path) for c in RrdReader(out / "recording.rrd").stream()}
    assert "/plots/depth/actual" in ents and "/run1_pid/plots/depth/actual" in ents
    with pytest.raises(Exception, match="not a run folder"):
        load_run(tmp_path / "nothing")
