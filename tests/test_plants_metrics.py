"""The linear plant against an ODE solver; metrics against closed-form step responses;
the provenance TOML writer as a round trip."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auvsim.sim.factories import paper_plant
from auvsim.results.metrics import step_response_metrics
from auvsim.plant.plants import pitch_quaternion_wxyz
from auvsim.results.provenance import dumps_toml, write_provenance
from auvsim.plant.state import Q, STATE_NAMES, THETA, W, Z
from mpc.model import PAPER_STATE_NAMES


def test_linear_plant_matches_ode_solution_with_vertical_current() -> None:
    plant = paper_plant()
    x0 = np.array([0.05, 0.1, -0.02, 20.0])
    plant.reset(x0, 0.0)
    delta, v_down, T = 0.07, 0.2, 0.1
    for _ in range(30):
        plant.advance(delta, T, np.array([0.0, 0.0, v_down]))
    E = np.array([0.0, 0.0, 0.0, 1.0])
    sol = solve_ivp(lambda t, x: plant.A @ x + plant.B[:, 0] * delta + E * v_down, (0, 3.0), x0,
                    rtol=1e-11, atol=1e-12)
    assert np.allclose(plant.state().x(), sol.y[:, -1], atol=1e-8)
    assert plant.state().t == pytest.approx(3.0)
    assert plant.state().position_ned_m[0] == pytest.approx(5.0 * 3.0)  # track at U = 5 m/s


def test_paper_plant_is_eq13() -> None:
    plant = paper_plant()
    assert plant.speed_mps == 5.0
    assert plant.A[3, 0] == -5.0 and plant.B[2, 0] == 21.79


def test_pitch_quaternion_is_nose_up_rotation_about_starboard() -> None:
    q = pitch_quaternion_wxyz(0.3)
    w, x, y, z = q
    # rotate body x (forward) into NED: nose-up pitch gives a negative down component
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    fwd = R @ np.array([1.0, 0.0, 0.0])
    assert fwd == pytest.approx([math.cos(0.3), 0.0, -math.sin(0.3)])


def test_first_order_settling_time_and_no_overshoot() -> None:
    tau, t = 4.0, np.arange(0, 100, 0.01)
    r = np.where(t >= 10, 30.0, 20.0)
    z = np.where(t >= 10, 30.0 - 10.0 * np.exp(-(t - 10) / tau), 20.0)
    (m,) = step_response_metrics(t, z, r)
    assert m["overshoot_m"] == pytest.approx(0.0, abs=1e-12)
    assert m["settling_time_s"] == pytest.approx(tau * math.log(50), abs=0.011)


def test_second_order_overshoot() -> None:
    zeta, wn, t = 0.3, 0.5, np.arange(0, 200, 0.005)
    wd = wn * math.sqrt(1 - zeta**2)
    s = t - 20
    unit = 1 - np.exp(-zeta * wn * s) * (np.cos(wd * s) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * s))
    r = np.where(t >= 20, 15.0, 25.0)  # an ascent: step of -10 m
    z = np.where(t >= 20, 25.0 - 10.0 * unit, 25.0)
    (m,) = step_response_metrics(t, z, r)
    assert m["overshoot_m"] == pytest.approx(10.0 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), rel=1e-3)


def test_never_settling_is_reported_as_none() -> None:
    t = np.arange(0, 10, 0.1)
    r = np.where(t >= 1, 5.0, 0.0)
    z = np.zeros_like(t)
    (m,) = step_response_metrics(t, z, r)
    assert m["settling_time_s"] is None


def test_toml_writer_round_trip(tmp_path: Path) -> None:
    cfg = {"a": 1, "b": {"c": [1.0, 2.5], "d": "x\"y", "e": {"f": True, "g": float("inf")}}, "h": None,
           "weird key": 3}
    back = tomllib.loads(dumps_toml(cfg))
    assert back == {"a": 1, "b": {"c": [1.0, 2.5], "d": "x\"y", "e": {"f": True, "g": float("inf")}},
                    "weird key": 3}
    rec = write_provenance(tmp_path, cfg | {"h": 1}, seed=7, argv=["x"])
    assert json.loads((tmp_path / "provenance.json").read_text())["seed"] == 7
    assert rec["packages"]["numpy"] == np.__version__
    assert "commit" in rec["git"]


def test_plant_and_controller_agree_on_the_state_order() -> None:
    """The plant side's one state order is the controller library's (which cannot import it)."""
    assert STATE_NAMES == PAPER_STATE_NAMES
    assert [STATE_NAMES[i] for i in (THETA, W, Q, Z)] == ["theta", "w", "q", "z"]
