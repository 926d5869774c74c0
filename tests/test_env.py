"""The dm_control environment: against the runner, its own specification and dm_env's
conformance tests; the MuJoCo physics' named accessors; the suite loader; pictures."""

from __future__ import annotations

import subprocess
import sys

import dm_env
import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils

from auvsim import suite
from auvsim.plant import frames, physics as physics_module
from auvsim.sim.closed_loop import run_closed_loop
from auvsim.sim.env import make_env
from auvsim.sim.factories import build_controller, build_plant
from auvsim.results.metrics import run_metrics
from auvsim.plant.physics import VehiclePhysics, render_or_none
from auvsim.config.scenario import Scenario, ScenarioError


def _scenario(kind: str) -> Scenario:
    return Scenario().with_values({
        "plant.kind": kind, "run.duration_s": 12.0, "reference.steps": [[2.0, 24.0]],
        "sensors.depth.noise_std": 0.05, "sensors.pitch.noise_std": 0.003,
        "disturbance.gauss_markov_sigma_mps": 0.05,
    })


@pytest.mark.parametrize("kind", ["paper", "mujoco"])
def test_mpc_through_the_env_reproduces_the_runner(kind: str) -> None:
    """An outside controller loop written here against the public dm_env interface only
    (observations, no runner code) flies the same trajectory as the runner, and the return
    is the ISE the runner's metrics compute independently."""
    scenario = _scenario(kind)
    reference = run_closed_loop(scenario, build_plant(scenario), build_controller(scenario), seed=4)

    env = make_env(scenario, seed=4)
    ctrl = build_controller(scenario)
    ts = env.reset()
    ctrl.reset(u_prev=np.array([env.physics.marine_state().delta]))
    depth, ret = [], 0.0
    r_now = scenario.reference.initial_depth_m     # r(k): the MPC without look-ahead holds it
    while True:
        depth.append(env.physics.marine_state().z)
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
    assert env.physics.marine_state().delta == pytest.approx(0.4)


def test_episode_terminates_at_the_stated_limits_with_discount_zero() -> None:
    """Full nose-up plane on the eq. 13 plant: the vehicle pitches up and climbs until a
    limit ends the episode; the terminal step has discount 0 and the rest of the episode
    is charged at the worst cost, so the return is the same as for staying at the limit."""
    scenario = _scenario("paper").with_values({"run.duration_s": 300.0})
    env = make_env(scenario)
    task = env.task
    ts, ret, k = env.reset(), 0.0, 0
    while not ts.last():
        ts = env.step(np.array([task.delta_limit_rad]))
        ret += ts.reward
        k += 1
    assert ts.step_type == dm_env.StepType.LAST and ts.discount == 0.0
    assert k < task.n_samples
    s = env.physics.marine_state()
    assert ("surface" in task.termination and s.z < 0) or ("pitch" in task.termination
                                                             and abs(s.theta) > task.limits.pitch_limit_rad)
    assert -1.0 <= ret < -(task.n_samples - k) / task.n_samples + 1e-12


def test_actions_must_have_shape_one() -> None:
    env = make_env(_scenario("paper"))
    env.reset()
    for bad in (np.array([[0.1]]), np.array(0.1), np.array([0.1, 0.2]), 0.1):
        with pytest.raises(ValueError, match="shape"):
            env.step(bad)
    env.step(np.array([0.1]))


def test_a_diverged_vehicle_ends_the_episode_as_a_terminal_state(diverging_vehicle: float) -> None:
    env = make_env(_scenario("mujoco").with_values({"run.duration_s": 20.0}))
    ts, k = env.reset(), 0
    while not ts.last():
        ts = env.step(np.zeros(1))
        k += 1
    assert ts.discount == 0.0 and "diverged" in env.task.termination
    assert k == round(diverging_vehicle / env.task.Ts)  # the interval that reached the injected time


class _Conformance(test_utils.EnvironmentTestMixin):
    """dm_env's own conformance tests (reset, step after reset, FIRST after LAST ...) with
    random actions from the action spec over episodes short enough to end several times."""

    kind = "paper"

    def make_object_under_test(self):
        return make_env(_scenario(self.kind).with_values({"run.duration_s": 2.0}), seed=1)

    def make_action_sequence(self):
        for _ in range(45):  # 20 samples an episode: two ends and a restart
            yield self.make_action()


class TestConformancePaper(_Conformance, absltest.TestCase):
    kind = "paper"


class TestConformanceMujoco(_Conformance, absltest.TestCase):
    kind = "mujoco"


def test_vehicle_physics_state_against_dm_control_named_bindings() -> None:
    """The physics' state record and accessors (the vehicle's one reading: MuJoCo's named
    joint views through frames.marine_state_from_mj) against an independent reading written
    here: dm_control's named bindings converted by the composed frames functions, in a
    moving, pitched, current-swept state; and at a known pose (the start: depth and pitch
    as set)."""
    current = np.array([0.2, -0.1, 0.05])
    plant = build_plant(_scenario("mujoco").with_values({"disturbance.current_ned_mps": current.tolist()}))
    physics = plant.physics
    assert isinstance(physics, VehiclePhysics)
    plant.reset(np.array([0.05, 0.0, 0.0, 20.0]), 0.0)
    start = physics.marine_state()
    trim = plant.vehicle.trim(physics.speed_mps, 20.0)
    assert start.z == pytest.approx(20.0, abs=1e-12)
    assert start.theta == pytest.approx(trim.pitch_rad + 0.05, abs=1e-12)
    assert start.delta == trim.delta_rad and start.t == 0.0
    plant.advance(0.2, 1.0, current)
    s = physics.marine_state()
    qpos, qvel = physics.named.data.qpos["auv_root"], physics.named.data.qvel["auv_root"]
    q_nb = frames.quat_mj_to_ned(qpos[3:7])
    R_nb = frames.rotmat_from_quat_wxyz(q_nb)
    uvw = R_nb.T @ (frames.vec_mj_to_ned(qvel[:3]) - current)
    pqr = frames.body_rates_mj_to_frd(qvel[3:6])
    euler = frames.quat_ned_to_euler_zyx(q_nb)
    np.testing.assert_allclose(s.position_ned_m, frames.pos_mj_to_ned(qpos[:3]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(s.quat_nb_wxyz, q_nb, rtol=0, atol=1e-15)
    np.testing.assert_allclose([s.u, s.v, s.w], uvw, rtol=0, atol=1e-12)
    np.testing.assert_allclose([s.p, s.q, s.r], pqr, rtol=0, atol=1e-12)
    np.testing.assert_allclose([s.phi, s.theta, s.psi], euler, rtol=0, atol=1e-12)
    assert s.z == -qpos[2]
    assert s.delta == physics.named.data.qpos["stern_plane"][0]
    assert s.t == physics.data.time == pytest.approx(1.0)
    assert s.delta_cmd == 0.2
    # the accessors are the record's fields
    assert (physics.depth_m(), physics.pitch_rad(), physics.heave_mps(), physics.surge_mps(),
            physics.pitch_rate_rad_s(), physics.plane_angle_rad()) == (s.z, s.theta, s.w, s.u, s.q, s.delta)
    np.testing.assert_array_equal(physics.position_ned_m(), s.position_ned_m)
    np.testing.assert_array_equal(physics.quat_nb_wxyz(), s.quat_nb_wxyz)
    assert physics.timestep() == plant.vehicle.dt


def test_environment_steps_whole_physics_steps_and_refuses_others() -> None:
    env = make_env(_scenario("mujoco"))
    assert env.control_timestep() == pytest.approx(env.task.Ts)
    assert env.physics.timestep() * round(env.task.Ts / env.physics.timestep()) == pytest.approx(env.task.Ts)
    with pytest.raises(ValueError, match="whole number of physics steps"):
        make_env(_scenario("mujoco").with_values({"run.physics_dt_s": 0.003}))


def test_suite_loads_shipped_and_given_scenarios() -> None:
    env = suite.load("depth_change", plant="paper", seed=2, overrides={"run.duration_s": 3.0})
    ts = env.reset()
    assert ts.first() and set(ts.observation) == {"depth_m", "pitch_rad", "pitch_rate_rad_s", "heave_mps",
                                                  "reference_m"}
    n = 0
    while not ts.last():
        ts = env.step(np.zeros(1))
        n += 1
    assert n == round(3.0 / env.task.Ts) and ts.discount == 1.0
    with pytest.raises(ScenarioError, match="depth_change"):
        suite.load("no_such_scenario")


def test_render_gives_a_picture_of_the_vehicle_or_a_warning(monkeypatch: pytest.MonkeyPatch,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    plant = build_plant(_scenario("mujoco"))
    plant.reset(np.array([0.0, 0.0, 0.0, 20.0]), 0.0)
    monkeypatch.setattr(physics_module, "_warned_no_picture", False)
    with monkeypatch.context() as m:
        m.setenv("MUJOCO_GL", "disable")
        assert render_or_none(plant.physics) is None
        assert render_or_none(plant.physics) is None
    err = capsys.readouterr().err
    assert err.count("warning: no picture of the vehicle") == 1 and err.count("\n") == 1  # one line, once
    monkeypatch.setattr(physics_module, "_warned_no_picture", False)
    img = render_or_none(plant.physics, height=120, width=160)
    if img is None:  # no off-screen OpenGL on this machine: the one-line warning says so
        err = capsys.readouterr().err
        assert err.startswith("warning: no picture of the vehicle")
        pytest.skip(err.strip())
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    # the hull (ellipsoid along the picture's horizontal, at its centre) stands out from the
    # water above and below it
    centre, corner = img[55:65, 60:100].astype(float), img[:15, :15].astype(float)
    assert np.abs(centre.mean(axis=(0, 1)) - corner.mean(axis=(0, 1))).max() > 30.0


def test_the_plant_side_does_not_import_rerun() -> None:
    code = ("import sys; import auvsim.plant.mujoco_plant, auvsim.plant.plants, auvsim.plant.physics, auvsim.sim.task, "
            "auvsim.sim.closed_loop, auvsim.sim.env; print('rerun' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    assert out.stdout.strip() == "False", out.stderr
