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

from auvsim.plant.timing import whole_multiple
from auvsim.scenario import ChannelSpec, SensorSpec


class Channel:
    """One scalar measurement channel (see module docstring)."""

    def __init__(self, spec: ChannelSpec, Ts: float, rng: np.random.Generator, name: str) -> None:
        if not Ts > 0:
            raise ValueError(f"sensor {name!r}: sample time Ts must be > 0, got {Ts!r}")
        self.spec = spec
        self.name = name
        self._rng = rng
        n_delay = whole_multiple(spec.delay_s, Ts)
        if n_delay is None:
            raise ValueError(f"key 'sensors.{name}.delay_s' = {spec.delay_s} s is not a whole number of "
                             f"control samples Ts = {Ts} s")
        self.delay_samples = n_delay
        self._buffer: deque[float] = deque(maxlen=self.delay_samples + 1)
        self._last: float | None = None

    def reset(self) -> None:
        """Forget the delay line and the last delivered value."""
        self._buffer.clear()
        self._last = None

    def measure(self, true_value: float) -> float:
        """The measurement delivered at this sample, given this sample's true value."""
        s = self.spec
        if not self._buffer:
            # A sensor that has just started reports the present value through its delay line.
            self._buffer.extend([true_value] * (self.delay_samples + 1))
        else:
            self._buffer.append(true_value)
        delayed = self._buffer[0]
        # Draw noise and dropout every sample so the random stream does not depend on values.
        noise = self._rng.standard_normal() * s.noise_std if s.noise_std > 0 else 0.0
        dropped = s.dropout_probability > 0 and self._rng.random() < s.dropout_probability
        value = delayed + s.bias + noise
        if s.quantization > 0:
            value = s.quantization * round(value / s.quantization)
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

    def reset(self) -> None:
        for ch in self._channels:
            ch.reset()

    def measure(self, depth_m: float, pitch_rad: float, pitch_rate_rad_s: float = 0.0,
                heave_mps: float = 0.0) -> tuple[float, float, float, float]:
        """Measured ``(depth_m, pitch_rad, pitch_rate_rad_s, heave_mps)`` for this sample."""
        return (self.depth.measure(depth_m), self.pitch.measure(pitch_rad),
                self.pitch_rate.measure(pitch_rate_rad_s), self.heave.measure(heave_mps))
