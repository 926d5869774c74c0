"""Sensor chain and water motion against their definitions and statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
import mujoco

from auvsim.plant.disturbance import WaterMotion, scene_gravity_mps2
from auvsim.config.scenario import ChannelSpec, DisturbanceSpec, SensorSpec
from auvsim.plant.sensors import Channel, SensorSuite
from auvsim.paths import MODELS_SCENE as SCENE

TS = 0.1


def _channel(**kw: float) -> Channel:
    return Channel(ChannelSpec(**kw), TS, np.random.default_rng(1), "depth")


def test_noise_statistics_and_bias() -> None:
    ch = _channel(noise_std=0.2, bias=0.5)
    y = np.array([ch.measure(10.0) for _ in range(20000)])
    n = y - 10.0
    assert abs(n.mean() - 0.5) < 4 * 0.2 / math.sqrt(len(n))
    assert n.std() == pytest.approx(0.2, rel=0.03)
    # white: lag-1 autocorrelation near zero
    c = np.corrcoef(n[:-1], n[1:])[0, 1]
    assert abs(c) < 0.03


def test_delay_is_whole_samples() -> None:
    ch = _channel(delay_s=0.3)
    truth = np.arange(10, dtype=float)
    out = [ch.measure(v) for v in truth]
    assert out[:3] == [0.0, 0.0, 0.0]  # held first value through the delay line
    assert out[3:] == list(truth[:-3])


def test_quantisation() -> None:
    ch = _channel(quantization=0.25)
    assert ch.measure(1.13) == 1.25  # nearest multiple of 0.25
    assert ch.measure(1.12) == 1.0
    assert ch.measure(-0.3) == -0.25


def test_dropout_repeats_last_value() -> None:
    ch = _channel(dropout_probability=0.5)
    truth = np.arange(1, 2001, dtype=float)
    out = np.array([ch.measure(v) for v in truth])
    held = out != truth
    assert 0.45 < held.mean() < 0.55
    # a held value is the previous delivered one, never a future value
    assert np.all(out[held] < truth[held])
    assert np.all(np.diff(out) >= 0)


def test_same_seed_same_noise() -> None:
    a, b = _channel(noise_std=1.0), _channel(noise_std=1.0)
    assert [a.measure(0.0) for _ in range(50)] == [b.measure(0.0) for _ in range(50)]


def test_gauss_markov_stationary_variance_and_correlation_time() -> None:
    sigma, tau = 0.3, 5.0
    wm = WaterMotion(DisturbanceSpec(gauss_markov_sigma_mps=sigma, gauss_markov_tau_s=tau), TS,
                     np.random.default_rng(3))
    c = np.array([wm.sample(k * TS, np.zeros(3)) for k in range(100_000)])
    assert c.std(axis=0) == pytest.approx([sigma] * 3, rel=0.08)
    lag = int(round(tau / TS))
    rho = np.mean([np.corrcoef(c[:-lag, i], c[lag:, i])[0, 1] for i in range(3)])
    assert rho == pytest.approx(math.exp(-1.0), abs=0.05)


def test_wave_gravity_is_the_vehicle_scenes() -> None:
    m = mujoco.MjModel.from_xml_path(str(SCENE))
    assert scene_gravity_mps2() == pytest.approx(float(np.linalg.norm(m.opt.gravity)), rel=1e-12)


def test_airy_wave_orbital_velocity() -> None:
    H, T = 2.0, 8.0
    wm = WaterMotion(DisturbanceSpec(wave_height_m=H, wave_period_s=T), TS, np.random.default_rng(0))
    omega = 2 * math.pi / T
    k = omega**2 / scene_gravity_mps2()
    depth = 5.0
    speeds = np.array([wm.sample(t, np.array([0.0, 0.0, depth])) for t in np.arange(0, T, 0.01)])
    expected = 0.5 * H * omega * math.exp(-k * depth)
    assert np.max(np.hypot(speeds[:, 0], speeds[:, 2])) == pytest.approx(expected, rel=1e-9)
    # orbital motion: the speed is constant, only the direction turns
    assert np.ptp(np.hypot(speeds[:, 0], speeds[:, 2])) < 1e-12
    assert np.allclose(speeds[:, 1], 0.0)


def test_suite_channels_are_independent_streams() -> None:
    """Adding noise to the gyro leaves the depth noise realisation unchanged."""
    quiet = SensorSuite(SensorSpec(depth=ChannelSpec(noise_std=0.1)), TS, np.random.default_rng(7))
    noisy = SensorSuite(SensorSpec(depth=ChannelSpec(noise_std=0.1), pitch_rate=ChannelSpec(noise_std=0.02),
                                   heave=ChannelSpec(bias=0.05)), TS, np.random.default_rng(7))
    a = np.array([quiet.measure(10.0, 0.1, 0.01, 0.2) for _ in range(200)])
    b = np.array([noisy.measure(10.0, 0.1, 0.01, 0.2) for _ in range(200)])
    assert np.array_equal(a[:, 0], b[:, 0]) and np.array_equal(a[:, 1], b[:, 1])
    assert np.allclose(a[:, 2], 0.01) and np.allclose(a[:, 3], 0.2)  # perfect sensors by default
    assert b[:, 2].std() == pytest.approx(0.02, rel=0.2)
    assert np.allclose(b[:, 3], 0.25)
