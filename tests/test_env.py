"""The dm_env environment against the closed-loop runner and its own specification."""

from __future__ import annotations

import dm_env
import numpy as np
import pytest

from auvsim.sim.closed_loop import run_closed_loop
from auvsim.sim.env import make_env
from auvsim.sim.factories import build_controller, build_plant
from auvsim.results.metrics import run_metrics
from auvsim.config.scenario import Scenario


def _scenario(kind: str) -> Scenario:
    return Scenario().with_values({
        "plant.kind": kind, "run.duration_s": 12.0, "reference.steps": [[2.0, 24.0]],
        "sensors.depth.noise_std": 0.05, "sensors.pitch.noise_std": 0.003,
        "disturbance.gauss_markov_sigma_mps": 0.05,
    })


@pytest.mark.parametrize("kind", ["paper", "mujoco"])
def test_mpc_through_the_env_reproduces_the_runner(kind: str) -> None:
    scenario = _scenario(kind)
    reference = run_closed_loop(scenario, build_plant(scenario), build_controller(scenario), seed=4)

    env = make_env(scenario, seed=4)
    ctrl = build_controller(scenario)
    ts = env.reset()
    ctrl.reset(u_prev=np.array([env.plant.state().delta]))
    depth, ret = [], 0.0
    r_now = scenario.reference.initial_depth_m     # r(k): the MPC without look-ahead holds it
    while True:
        depth.append(env.plant.state().z)
        y = np.array([ts.observation["depth_m"][0], ts.observation["pitch_rad"][0]])
        r = np.array([r_now, 0.0])
        r_now = ts.observation["reference_m"][0]   # r(k+1), the next sample's r(k)
        ts = env.step(ctrl.step(y, r).u)
        ret += ts.reward
        if ts.last():
            break
    assert ts.step_type == dm_env.StepType.LAST and ts.discount == 1.0  # a time limit, not a terminal state
    assert np.array_equal(np.array(depth), reference.signals["depth_m"])
    # the return is minus the time-averaged clipped normalised squared error (scale 10 m);
    # no error reaches 10 m here, so it is -ISE / (100 m^2 * duration)
    e = reference.signals["depth_m"] - reference.signals["reference_depth_m"]
    assert np.max(np.abs(e)) < 10.0
    assert ret == pytest.approx(-run_metrics(reference)["ise_depth"] / (100.0 * 12.0), rel=1e-12)
    assert -1.0 <= ret <= 0.0


def test_specs_and_action_validation() -> None:
    env = make_env(_scenario("paper"))
    spec = env.action_spec()
    assert spec.shape == (1,) and spec.maximum == pytest.approx(0.4) and spec.minimum == pytest.approx(-0.4)
    ts = env.reset()
    for name, s in env.observation_spec().items():
        s.validate(ts.observation[name])
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([np.nan]))
    # a command beyond the bound is clipped to it, as the actuator would
    env.step(np.array([5.0]))
    assert env.plant.state().delta == pytest.approx(0.4)


def test_episode_terminates_at_the_stated_limits_with_discount_zero() -> None:
    """Full nose-up plane on the eq. 13 plant: the vehicle pitches up and climbs until a
    limit ends the episode; the terminal step has discount 0 and the rest of the episode
    is charged at the worst cost, so the return is the same as for staying at the limit."""
    scenario = _scenario("paper").with_values({"run.duration_s": 300.0})
    env = make_env(scenario)
    ts, ret, k = env.reset(), 0.0, 0
    while not ts.last():
        ts = env.step(np.array([env.delta_limit_rad]))
        ret += ts.reward
        k += 1
    assert ts.step_type == dm_env.StepType.LAST and ts.discount == 0.0
    assert k < env.n_samples
    s = env.plant.state()
    assert ("surface" in env.last_termination and s.z < 0) or ("pitch" in env.last_termination
                                                                  and abs(s.theta) > env.pitch_limit_rad)
    assert -1.0 <= ret < -(env.n_samples - k) / env.n_samples + 1e-12


def test_actions_must_have_shape_one() -> None:
    env = make_env(_scenario("paper"))
    env.reset()
    for bad in (np.array([[0.1]]), np.array(0.1), np.array([0.1, 0.2]), 0.1):
        with pytest.raises(ValueError, match="shape"):
            env.step(bad)
    env.step(np.array([0.1]))
