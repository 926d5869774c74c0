"""Measurement models: depth and pitch sensors with noise, bias, quantisation, delay, dropout.

MuJoCo stores an MJCF sensor's ``noise=`` but never applies it, so every measurement error
is made here, at the control rate, from a seeded :class:`numpy.random.Generator`.

For one channel sampled at ``t_k = k Ts`` (eq. numbers refer to nothing; this is the usual
sensor chain)::

    y_meas[k] = Q( y[k - n_d] + bias + n[k] ),   n[k] ~ N(0, noise_std^2) i.i.d.
    Q(a) = quantization * round(a / quantization)        (identity when quantization = 0)
    n_d = round(delay_s / Ts)                            (whole samples of transport delay)

and with probability ``dropout_probability`` a sample is lost and the last delivered value
is repeated (the very first sample is always delivered, with its noise). The delay must be a
whole number of control samples (an error otherwise).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from auvsim.config.scenario import ChannelSpec, SensorSpec
from mpc.schema import whole_multiple


class Channel:
    """One scalar measurement channel (see module docstring)."""

    def __init__(self, spec: ChannelSpec, Ts: float, rng: np.random.Generator, name: str) -> None:
        if not Ts > 0:
            raise ValueError(f"sensor {name!r}: sample time Ts must be > 0, got {Ts!r}")
        self.spec = spec
        self.name = name
        self._rng = rng
        delay_samples = whole_multiple(spec.delay_s, Ts)
        if delay_samples is None:
            raise ValueError(f"key 'sensors.{name}.delay_s' = {spec.delay_s} s is not a whole number of "
                             f"control samples Ts = {Ts} s")
        self.delay_samples = delay_samples
        self._buffer: deque[float] = deque(maxlen=self.delay_samples + 1)
        self._last: float | None = None
        # the spec's numbers and the generator's draws, looked up once (the per-sample path)
        self._noise_std, self._bias, self._quantization = spec.noise_std, spec.bias, spec.quantization
        self._dropout = spec.dropout_probability
        self._normal, self._uniform = rng.standard_normal, rng.random

    def reset(self) -> None:
        """Forget the delay line and the last delivered value."""
        self._buffer.clear()
        self._last = None

    def measure(self, true_value: float) -> float:
        """The measurement delivered at this sample, given this sample's true value."""
        if self.delay_samples:
            buf = self._buffer
            if buf:
                buf.append(true_value)
            else:  # a sensor that has just started reports the present value through its delay line
                buf.extend([true_value] * (self.delay_samples + 1))
            delayed = buf[0]
        else:  # no delay line: the present value
            delayed = true_value
        # Draw noise and dropout every sample so the random stream does not depend on values.
        noise = self._normal() * self._noise_std if self._noise_std > 0 else 0.0
        dropped = self._dropout > 0 and self._uniform() < self._dropout
        value = delayed + self._bias + noise
        if self._quantization > 0:
            value = self._quantization * round(value / self._quantization)
        if dropped and self._last is not None:
            return self._last
        self._last = value
        return value


class SensorSuite:
    """Depth (m, down positive), pitch (rad, nose-up positive), pitch rate (rad/s, FRD) and
    heave velocity (m/s, FRD, relative to water) sensors sampled at Ts.

    The channels draw from independent streams spawned from ``rng``, so adding noise to one
    channel leaves the others' realisations unchanged.
    """

    def __init__(self, spec: SensorSpec, Ts: float, rng: np.random.Generator) -> None:
        depth_rng, pitch_rng, rate_rng, heave_rng = rng.spawn(4)
        self.depth = Channel(spec.depth, Ts, depth_rng, "depth")
        self.pitch = Channel(spec.pitch, Ts, pitch_rng, "pitch")
        self.pitch_rate = Channel(spec.pitch_rate, Ts, rate_rng, "pitch_rate")
        self.heave = Channel(spec.heave, Ts, heave_rng, "heave")
        self._channels = (self.depth, self.pitch, self.pitch_rate, self.heave)
        self._measure = tuple(ch.measure for ch in self._channels)

    def reset(self) -> None:
        for ch in self._channels:
            ch.reset()

    def measure(self, depth_m: float, pitch_rad: float, pitch_rate_rad_s: float = 0.0,
                heave_mps: float = 0.0) -> tuple[float, float, float, float]:
        """Measured ``(depth_m, pitch_rad, pitch_rate_rad_s, heave_mps)`` for this sample."""
        depth, pitch, rate, heave = self._measure
        return depth(depth_m), pitch(pitch_rad), rate(pitch_rate_rad_s), heave(heave_mps)
