"""The experiment scripts end to end (short runs): files, recording, provenance, errors."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from auvsim.paths import CONFIG_DIR
PAPER_SCENARIO = CONFIG_DIR / "paper_reproduction.toml"


def _entities(path: Path) -> set[str]:
    return {str(c.entity_path) for c in RrdReader(path).stream()}


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory: pytest.TempPathFactory, experiment_script) -> Path:
    out = tmp_path_factory.mktemp("paper") / "run"
    assert experiment_script("paper_reproduction").main(["--out", str(out), "--duration", "40", "--seed", "3",
                                                         "--headless"]) == 0
    return out


def test_paper_reproduction_writes_everything(paper_run: Path) -> None:
    for name in ("fig05_noise", "fig06_depth", "fig07_delta", "fig08_pitch_rate", "fig09_heave", "fig10_pitch"):
        assert (paper_run / f"{name}.png").stat().st_size > 5000
    metrics = json.loads((paper_run / "metrics.json").read_text())
    for variant in ("unconstrained", "constrained"):
        m = metrics[variant]
        for key in ("iae_depth", "ise_depth", "overshoot_m", "settling_time_s", "max_abs_delta_rad",
                    "max_abs_delta_rate_rad_s", "max_abs_theta_rad", "active_constraint_fraction", "max_epsilon",
                    "qp_status_counts", "solve_time_ms_median", "solve_time_ms_p99"):
            assert key in m, (variant, key)
        assert m["n_samples"] * 1 > 0
    # the constrained variant respects its hard bounds
    assert metrics["constrained"]["max_abs_delta_rad"] <= 0.4 + 1e-9
    assert metrics["constrained"]["max_abs_delta_rate_rad_s"] <= 0.5 + 1e-9
    prov = json.loads((paper_run / "provenance.json").read_text())
    assert prov["seed"] == 3 and "commit" in prov["git"] and prov["packages"]["osqp"]
    cfg = tomllib.loads((paper_run / "config.toml").read_text())
    assert cfg["scenario"]["plant"]["kind"] == "paper"
    assert cfg["controllers"]["constrained"]["u_max"] == pytest.approx(0.4)


def test_paper_reproduction_recording_has_both_variants(paper_run: Path) -> None:
    ents = _entities(paper_run / "recording.rrd")
    for variant in ("unconstrained", "constrained"):
        for e in ("plots/depth/actual", "plots/delta/command", "plots/pitch_rate/q", "plots/heave/w",
                  "plots/pitch/theta"):
            assert f"/{variant}/{e}" in ents
    # the main run (constrained, first in every legend) alone carries the common reference,
    # its measurements and the bounds; the comparison does not repeat them
    for e in ("plots/depth/reference", "plots/depth/measured", "plots/pitch/max"):
        assert f"/constrained/{e}" in ents and f"/unconstrained/{e}" not in ents
    assert "/config" in ents


def test_depth_change_on_eq13_reproduces_paper_reproduction(paper_run: Path, tmp_path: Path, experiment_script) -> None:
    """The main job's runner on the eq. 13 plant gives the paper reproduction's trajectories."""
    out = tmp_path / "dc"
    rc = experiment_script("depth_change").main(["--out", str(out), "--plant", "paper", "--scenario",
                                                 str(PAPER_SCENARIO),
                                     "--duration", "40", "--seed", "3", "--headless"])
    assert rc == 0
    a = np.load(out / "arrays.npz")
    b = np.load(paper_run / "arrays_constrained.npz")
    for key in ("signal_depth_m", "signal_delta_cmd_rad", "signal_pitch_rad", "signal_depth_meas_m", "y_pred"):
        assert np.array_equal(a[key], b[key]), key


def test_depth_change_mujoco_short_run(tmp_path: Path, experiment_script) -> None:
    out = tmp_path / "mj"
    rc = experiment_script("depth_change").main(["--out", str(out), "--duration", "20", "--seed", "1", "--headless"])
    assert rc == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["plant"] == "mujoco"
    mm = metrics["mismatch"]
    for j in (1, 10):
        assert mm[f"prediction_rms_depth_{j}_step_m"] >= 0
        assert f"paper_prediction_rms_depth_{j}_step_m" in mm
    assert "paper_plant_metrics" in metrics
    ents = _entities(out / "recording.rrd")
    for e in ("/world/vehicle", "/world/vehicle/body", "/world/vehicle/body/hull",
              "/world/vehicle/body/stern_plane/deflection",
              "/world/vehicle/body/stern_plane/deflection/plane_port", "/world/prediction", "/world/reference",
              "/world/track", "/plots/depth/actual", "/vs_eq13/plots/depth/actual", "/plots/depth/reference",
              "/plots/qp_solve_time/solve_time_ms",
              "/plots/innovation/depth", "/track_view/main/path", "/track_view/vs_eq13/path"):
        assert e in ents, e
    # the stern plane drawn at the actual deflection: rotation about the hinge by delta

    arrays = np.load(out / "arrays.npz")
    for chunk in RrdReader(out / "recording.rrd").stream():
        if str(chunk.entity_path) == "/world/vehicle/body/stern_plane/deflection" and not chunk.is_static:
            batch = chunk.to_record_batch()
            col = next(n for n in batch.schema.names if n.endswith("quaternion"))
            q = np.array([v[0] for v in batch.column(col).to_pylist()])
            angle = 2 * np.arctan2(-q[:, 1], q[:, 3])  # hinge axis is -y in FRD
            assert np.allclose(angle, arrays["signal_delta_rad"][: len(angle)], atol=1e-6)
            break
    else:
        raise AssertionError("no deflection column")


def test_diverged_plant_writes_what_it_recorded(tmp_path: Path, diverging_vehicle: float, experiment_script) -> None:
    """A plant that diverges mid-run: the run ends with a clear error and keeps what it recorded."""
    scenario = tmp_path / "diverging.toml"
    scenario.write_text(PAPER_SCENARIO.read_text().replace('kind = "paper"', 'kind = "mujoco"'))
    out = tmp_path / "light"
    rc = experiment_script("depth_change").main(["--out", str(out), "--scenario", str(scenario), "--duration", "60",
                                     "--no-comparison", "--headless"])
    assert rc == 3  # ExitCode.DIVERGED
    metrics = json.loads((out / "metrics.json").read_text())
    err = metrics["metrics"]["error"]
    assert "mujoco" in err and "surface" in err
    n = metrics["metrics"]["n_samples"]
    assert n == pytest.approx(diverging_vehicle / 0.2, abs=1)
    assert (out / "recording.rrd").stat().st_size > 0 and (out / "fig06_depth.png").exists()


def test_depth_change_with_the_pid_baseline_records_the_pid(tmp_path: Path, experiment_script) -> None:
    out = tmp_path / "pid"
    rc = experiment_script("depth_change").main(["--out", str(out), "--controller", "pid", "--duration", "20",
                                                 "--headless"])
    assert rc == 0
    cfg = tomllib.loads((out / "config.toml").read_text())
    assert cfg["scenario"]["controller"]["kind"] == "pid"
    pid = cfg["controllers"]["pid"]
    metrics = json.loads((out / "metrics.json").read_text())["metrics"]
    assert metrics["max_abs_delta_rad"] <= pid["delta_limit_rad"] + 1e-12
    assert metrics["constraint_violations"]["delta"] == 0  # counted against the PID's own limit
