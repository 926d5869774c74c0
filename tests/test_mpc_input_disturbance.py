"""The optional integrated input disturbance of the Kalman estimator (toolbox ``setindist``).

Reference: a plant that needs a plane angle of 0.01 rad to fly level (a trim offset the
eq. 13 model does not know). Offset-free theory (Pannocchia & Rawlings 2003): with the
input disturbance the estimator carries the offset exactly and depth settles at the
reference; with the toolbox's output integrators alone (pitch only on eq. 13) it cannot.
"""

from __future__ import annotations

import numpy as np
import pytest

from auvsim.sim.closed_loop import run_closed_loop
from auvsim.plant.plants import LinearPlant
from auvsim.config.scenario import Scenario
from mpc import MPC, MPCConfig, paper_model

TRIM_OFFSET_RAD = 0.01


def _run(input_disturbance_std: float, trim_offset: float) -> tuple[np.ndarray, np.ndarray]:
    scenario = Scenario().with_values({
        "plant.kind": "paper", "run.duration_s": 120.0, "reference.initial_depth_m": 20.0,
        "reference.steps": [[2.0, 25.0]], "sensors.depth.noise_std": 0.0,
    })
    model = paper_model(outputs=("z", "theta"))
    cfg = MPCConfig(Ts=0.2, p=50, m=2, y_weights=(1.0, 12.0), du_weights=200.0,
                    kalman_measurement_std=(0.05, 0.01), kalman_disturbance_std=(0.01, 0.001),
                    kalman_input_noise_std=0.01, kalman_input_disturbance_std=input_disturbance_std)
    plant = LinearPlant(np.asarray(model.A), np.asarray(model.B)[:, 0], 5.0, name="offset", delta_op=trim_offset)
    result = run_closed_loop(scenario, plant, MPC(model, cfg), seed=0)
    return result.signals["depth_m"], result.d_est


def test_input_disturbance_makes_depth_offset_free_under_trim_offset() -> None:
    z, d = _run(0.001, TRIM_OFFSET_RAD)
    assert abs(z[-1] - 25.0) < 1e-3
    assert d[-1, 0] == pytest.approx(-TRIM_OFFSET_RAD, abs=1e-5)  # the offset, estimated as such


def test_toolbox_default_leaves_a_depth_offset_under_trim_offset() -> None:
    z, _ = _run(0.0, TRIM_OFFSET_RAD)
    assert abs(z[-1] - 25.0) > 0.5  # the documented limitation the option removes


def test_input_disturbance_changes_nothing_on_the_exact_plant() -> None:
    z0, _ = _run(0.0, 0.0)
    z1, _ = _run(0.001, 0.0)
    assert np.max(np.abs(z1 - z0)) < 0.05 and abs(z1[-1] - 25.0) < 1e-6


@pytest.mark.parametrize("bad", [-0.1, float("nan"), [0.1, 0.2, 0.3]])
def test_bad_input_disturbance_std_names_the_key(bad: object) -> None:
    with pytest.raises(ValueError, match="kalman_input_disturbance_std"):
        cfg = MPCConfig(Ts=0.2, p=10, m=2, kalman_input_disturbance_std=bad)
        MPC(paper_model(outputs=("z", "theta")), cfg)
