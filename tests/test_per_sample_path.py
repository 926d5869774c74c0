"""The lean per-sample path against plain reference implementations written here: the fast
record maker, the pitch quaternion, the sensor chain, steady water, the linear plant over
changing intervals, and observations that stay as they were made."""

from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np
import pytest
from scipy.linalg import expm

from auvsim.config.scenario import ChannelSpec, DisturbanceSpec
from auvsim.plant.disturbance import WaterMotion
from auvsim.plant.frames import euler_zyx_to_quat_ned
from auvsim.plant.plants import LinearPlant, pitch_quaternion_wxyz
from auvsim.plant.sensors import Channel
from auvsim.plant.state import MarineState, make_state, positional_maker
from auvsim.sim.factories import paper_plant
from auvsim import suite

TS = 0.2


def test_positional_maker_gives_the_record_the_constructor_gives() -> None:
    values = [float(i) + 0.5 for i in range(len(dataclasses.fields(MarineState)))]
    values[7], values[8] = np.array([1.0, 2.0, 3.0]), np.array([1.0, 0.0, 0.0, 0.0])
    made, built = make_state(*values), MarineState(*values)
    for f in dataclasses.fields(MarineState):
        assert getattr(made, f.name) is getattr(built, f.name)
    with pytest.raises(dataclasses.FrozenInstanceError):
        made.z = 1.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        make_state(*values[:-1])
    with pytest.raises(TypeError):
        make_state(*values, 0.0)


def test_positional_maker_of_another_record() -> None:
    @dataclasses.dataclass(frozen=True, slots=True)
    class Pair:
        rec: int  # the generated function's own local names must not clash with fields
        make: str

    pair = positional_maker(Pair)(3, "x")
    assert pair == Pair(3, "x") and type(pair) is Pair


@pytest.mark.parametrize("theta", [0.0, -0.0, 0.3, -0.3, 1e-300, -5e-324, math.pi, -math.pi, 4.0, -7.5, 2 * math.pi])
def test_pitch_quaternion_is_frames_formula_bit_for_bit(theta: float) -> None:
    assert pitch_quaternion_wxyz(theta).tobytes() == euler_zyx_to_quat_ned(0.0, theta, 0.0).tobytes()


@pytest.mark.parametrize("theta", [math.nan, math.inf, -math.inf])
def test_pitch_quaternion_rejects_what_frames_rejects(theta: float) -> None:
    with pytest.raises(ValueError) as ours:
        pitch_quaternion_wxyz(theta)
    with pytest.raises(ValueError) as general:
        euler_zyx_to_quat_ned(0.0, theta, 0.0)
    assert str(ours.value) == str(general.value)


def _reference_channel(spec: ChannelSpec, n_delay: int, rng: np.random.Generator, truth: list[float]) -> list[float]:
    """The sensor chain of auvsim.plant.sensors' docstring, written plainly."""
    out: list[float] = []
    line: deque[float] = deque()
    last = None
    for k, v in enumerate(truth):
        line.append(v)
        delayed = truth[max(k - n_delay, 0)]
        noise = rng.standard_normal() * spec.noise_std if spec.noise_std > 0 else 0.0
        dropped = spec.dropout_probability > 0 and rng.random() < spec.dropout_probability
        value = delayed + spec.bias + noise
        if spec.quantization > 0:
            value = spec.quantization * round(value / spec.quantization)
        if dropped and last is not None:
            out.append(last)
            continue
        last = value
        out.append(value)
    return out


@pytest.mark.parametrize("spec", [
    ChannelSpec(),
    ChannelSpec(noise_std=0.1, bias=-0.2),
    ChannelSpec(delay_s=0.6, noise_std=0.05),
    ChannelSpec(quantization=0.05, dropout_probability=0.3, noise_std=0.02),
    ChannelSpec(delay_s=0.4, dropout_probability=0.5, bias=0.1, quantization=0.01),
])
def test_channel_is_the_plain_sensor_chain(spec: ChannelSpec) -> None:
    truth = [float(x) for x in np.sin(np.arange(400) * 0.05) * 3.0] + [-0.0, 0.0, -0.0]
    ch = Channel(spec, TS, np.random.default_rng(5), "depth")
    got = [ch.measure(v) for v in truth]
    want = _reference_channel(spec, round(spec.delay_s / TS), np.random.default_rng(5), truth)
    assert np.array(got).tobytes() == np.array(want).tobytes()
    ch.reset()  # a reset channel starts again: same chain, the generator going on
    assert len([ch.measure(v) for v in truth[:5]]) == 5


def test_steady_water_is_the_constant_current_read_only_and_draws_nothing() -> None:
    spec = DisturbanceSpec(current_ned_mps=(-0.0, 0.3, -0.1))
    rng = np.random.default_rng(9)
    water = WaterMotion(spec, TS, rng)
    pos = np.array([3.0, 1.0, 20.0])
    for k in range(3):
        c = water.sample(k * TS, pos)
        a = water.acceleration(k * TS, pos)
        # c0 + 0 (the general formula's Gauss-Markov part is zero): -0.0 becomes +0.0
        assert c.tolist() == [0.0, 0.3, -0.1] and not np.signbit(c[0])
        assert a.tolist() == [0.0, 0.0, 0.0]
        assert np.array_equal(water.peek(k * TS, pos), c)
        for arr in (c, a):
            with pytest.raises(ValueError):
                arr[0] = 1.0
    assert rng.random() == np.random.default_rng(9).random()  # nothing drawn


def _zoh_reference(plant: LinearPlant, xi: np.ndarray, delta_cmd: float, v_down: float, dt: float) -> np.ndarray:
    """One exact interval of [x - x_op] (eq. 13, no servo lag) by the augmented matrix exponential."""
    M = np.zeros((6, 6))
    M[:4, :4], M[:4, 4], M[3, 5] = plant.A, plant.B[:, 0], 1.0
    E = expm(M * dt)
    return E[:4, :4] @ xi + E[:4, 4] * delta_cmd + E[:4, 5] * v_down


def test_linear_plant_over_changing_intervals() -> None:
    plant = paper_plant()
    x = np.array([0.02, -0.1, 0.01, 20.0])
    plant.reset(x, 0.0)
    rng = np.random.default_rng(2)
    for dt in (0.2, 0.2, 0.1, 0.05, 0.2, 0.1, 0.1):
        delta, v = float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.1, 0.1))
        plant.advance(delta, dt, np.array([0.0, 0.0, v]))
        x = _zoh_reference(plant, x, delta, v, dt)
        assert np.allclose(plant.state().x(), x, rtol=1e-12, atol=1e-12)
        assert plant.state().delta == delta


def test_observations_stay_as_they_were_made() -> None:
    env = suite.load("depth_change", plant="paper", overrides={"run.duration_s": 4.0})
    kept = [env.reset()]
    made = [{k: v.copy() for k, v in kept[0].observation.items()}]  # copies as the steps made them
    while not kept[-1].last():
        kept.append(env.step(np.array([0.05])))
        made.append({k: v.copy() for k, v in kept[-1].observation.items()})
    task = env.task
    for k, (ts, copy) in enumerate(zip(kept, made, strict=True)):
        o = ts.observation
        # each observation is its own: the later steps changed none of the earlier ones
        assert {n: v.tolist() for n, v in o.items()} == {n: v.tolist() for n, v in copy.items()}
        assert all(v.shape == (1,) for n, v in o.items() if n != "reference_m")
        assert o["reference_m"].tolist() == task.reference_depth_m[k + 1: k + 1 + task.preview].tolist()
        with pytest.raises(ValueError):  # a view of the read-only schedule: the agent cannot change it
            o["reference_m"][0] = 0.0
    assert len({ts.observation["depth_m"][0] for ts in kept}) > 1
