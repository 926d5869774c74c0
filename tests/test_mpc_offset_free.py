"""The named offset-free configuration (experiments/configs/controller_offset_free.toml):
toolbox defaults plus an integrated input disturbance; depth offset-free under a plane-trim
offset the model does not know, where the toolbox default is not."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from auvsim.sim.closed_loop import run_closed_loop
from auvsim.plant.plants import LinearPlant
from auvsim.config.scenario import Scenario
from mpc import MPC, load_controller_configs, paper_model

from auvsim.paths import CONFIG_DIR


def _final_depth_error(cfg, trim_rad: float) -> float:
    scenario = Scenario().with_values({
        "plant.kind": "paper", "run.duration_s": 120.0, "reference.initial_depth_m": 20.0,
        "reference.steps": [[2.0, 25.0]], "sensors.depth.noise_std": 0.0,
    })
    model = paper_model(outputs=("z", "theta"))
    plant = LinearPlant(np.asarray(model.A), np.asarray(model.B)[:, 0], 5.0, name="trim", delta_op=trim_rad)
    res = run_closed_loop(scenario, plant, MPC(model, cfg), seed=0)
    assert res.error is None
    return float(np.mean(res.signals["depth_m"][-100:]) - 25.0)


def test_offset_free_file_is_the_default_tuning_plus_the_input_disturbance() -> None:
    default = load_controller_configs(str(CONFIG_DIR / "controller.toml"))
    free = load_controller_configs(str(CONFIG_DIR / "controller_offset_free.toml"))
    for variant in ("unconstrained", "constrained"):
        assert free[variant].kalman_input_disturbance_std > 0
        assert free[variant].replace(kalman_input_disturbance_std=0.0) == default[variant]


def test_offset_free_configuration_removes_the_trim_offset() -> None:
    default = load_controller_configs(str(CONFIG_DIR / "controller.toml"))["constrained"]
    free = load_controller_configs(str(CONFIG_DIR / "controller_offset_free.toml"))["constrained"]
    assert abs(_final_depth_error(default, 0.01)) > 1.0          # the toolbox default: ~1.8 m off
    assert abs(_final_depth_error(free, 0.01)) < 0.02
    assert abs(_final_depth_error(free, 0.0)) < 0.02             # and nothing lost without offset


def test_base_file_errors_name_the_key(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text('base = "missing.toml"\n')
    with pytest.raises(ValueError, match="base: no file"):
        load_controller_configs(str(f))
    f.write_text('base = "c.toml"\n')
    with pytest.raises(ValueError, match="base: .*cycle"):
        load_controller_configs(str(f))
    f.write_text(f'base = "{CONFIG_DIR / "controller.toml"}"\n[mpc]\nnot_a_key = 1\n')
    with pytest.raises(ValueError, match="not_a_key: unknown MPC setting"):
        load_controller_configs(str(f))
