"""experiments/validate_vehicle.py: the written outputs and their figures against the issue's checks."""

from __future__ import annotations


import json

import pytest

from auvsim.plant.vehicles import vehicle_names


@pytest.mark.parametrize("name", ["remus100"])
def test_validate_vehicle_writes_the_issue_keys(name: str, tmp_path, experiment_script) -> None:
    mod = experiment_script("validate_vehicle")
    assert mod.main(["--vehicle", name, "--out", str(tmp_path)]) == 0
    j = json.loads((tmp_path / "validation.json").read_text())
    assert {d["name"] for d in j["derivatives"]} >= {"Z_w", "M_q", "Z_delta", "M_delta"}
    for d in j["derivatives"]:
        assert set(d) >= {"name", "value", "reference", "source"}
        assert abs(d["value"] - d["reference"]) <= 0.02 * abs(d["reference"])  # Prestero's tables
    sr = j["step_response"]
    assert set(sr) >= {"depth_change_m", "pitch_max_rad", "speed_min_mps", "reference_depth_change_m"}
    assert sr["depth_change_m"] > 0.5 and sr["reference_depth_change_m"] > 0.5  # both dive (-5 deg)
    s = j["surface"]
    assert s["draft_m"] == pytest.approx(s["draft_expected_m"], rel=0.05)
    assert s["pitch_stiffness_Nm_per_rad"] == pytest.approx(s["pitch_stiffness_expected_Nm_per_rad"], rel=0.05)
    assert j["wave_following_ratio"] == pytest.approx(1.0, abs=0.05)
    for f in ("report.md", "surface.png", "wave_following.png", "propulsion.png", "derivatives.png",
              "step_response.png", "provenance.json", "config.toml"):
        assert (tmp_path / f).is_file(), f
    assert name in vehicle_names()
