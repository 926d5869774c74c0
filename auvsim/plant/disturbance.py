"""Water motion seen by the vehicle: currents and near-surface waves, NED, m/s.

The water velocity at a control sample is::

    c(t, p) = c_0 + c_GM(t) + c_wave(t, p)

* ``c_0``: constant current (``disturbance.current_ned_mps``).
* ``c_GM``: a first-order Gauss-Markov process per axis, ``dc/dt = -c/tau + w(t)``, with
  stationary standard deviation sigma; sampled exactly at Ts,
  ``c[k+1] = a c[k] + sigma sqrt(1 - a^2) n[k]``, ``a = exp(-Ts/tau)``, starting from its
  stationary distribution.
* ``c_wave``: linear (Airy) deep-water wave of height H and period T travelling along
  heading chi: ``omega = 2 pi / T``, ``k = omega^2 / g``, ``a = H/2``; at depth d and
  horizontal distance s along chi the orbital velocity is
  ``u_h = a omega e^{-k d} cos(k s - omega t)`` along chi and
  ``w_up = a omega e^{-k d} sin(k s - omega t)`` upward, i.e. ``-w_up`` in NED down.

The velocity is held over a control interval (zero-order hold), which resolves waves of
period T when Ts << T.

The water's acceleration (for the Froude-Krylov and added-mass forces, auvsim.plant.water_inertia)
is held over the same interval, :meth:`WaterMotion.acceleration`; the vehicle ramps the
water velocity at that rate over the interval (``Vehicle.set_water_acceleration``), so the
velocity seen by the fluid forces runs from the sample to (close to) the next one:

* waves: the material derivative ``Du/Dt = du/dt + (u . grad) u`` of the Airy velocity at the
  interval's midpoint ``t_k + Ts/2`` at the sample's position (the mean over the interval to
  second order): the local part ``d u_h/dt = a omega^2 e^{-k d} sin(k s - omega t)`` along
  chi and ``d w_down/dt = a omega^2 e^{-k d} cos(k s - omega t)``, and the convective part
  ``grad(|u|^2 / 2) = -k (a omega e^{-k d})^2`` down (a constant pull toward the surface, of
  second order in the amplitude).  The convective part matters: the velocity the vehicle
  sees is sampled where it is, so its change along a particle path is Du/Dt, and a
  water-inertia force from du/dt alone lets the relative velocity drift (measured: a
  neutral vehicle in a 1 m, 8 s wave sank 0.05 m/s relative to the water in 15 s).  A
  vehicle that moves through the wave also sees the change ``((v - u) . grad) u`` of the
  velocity along its path (encounter); that part is not ramped: the sampled velocity steps
  by it at each sample, as every part of it did under the plain zero-order hold;
* Gauss-Markov: the derivative of the process *as discretised*, the step it takes over the
  interval divided by Ts, ``(c_GM[k+1] - c_GM[k]) / Ts``, so that the acceleration integrated
  over the interval is exactly the velocity change the next sample shows;
* the constant current: 0.
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from auvsim.config.scenario import DisturbanceSpec
from auvsim.paths import MODELS_SCENE



@functools.lru_cache(maxsize=1)
def scene_gravity_mps2(scene: Path = MODELS_SCENE) -> float:
    """|g| of the scene's ``<option gravity>``, m/s^2: one value for the vehicle and the waves."""
    option = ET.parse(scene).getroot().find("option")
    if option is None or "gravity" not in option.attrib:
        return 9.81  # MuJoCo's own default, used when the scene does not set it
    return float(np.linalg.norm([float(v) for v in option.attrib["gravity"].split()]))


class WaterMotion:
    """Seeded water-velocity field for one run."""

    def __init__(self, spec: DisturbanceSpec, Ts: float, rng: np.random.Generator) -> None:
        self.spec = spec
        self.Ts = Ts
        self._rng = rng
        self._a = math.exp(-Ts / spec.gauss_markov_tau_s)
        self._c0 = np.asarray(spec.current_ned_mps, dtype=float)
        self._gm = np.zeros(3)
        self._gm_rate = np.zeros(3)
        self._omega = 2.0 * math.pi / spec.wave_period_s
        self._k = self._omega**2 / scene_gravity_mps2()  # deep-water dispersion omega^2 = g k
        self._amp = 0.5 * spec.wave_height_m
        self.reset()

    def reset(self) -> None:
        """Restart the Gauss-Markov process from a stationary draw."""
        sigma = self.spec.gauss_markov_sigma_mps
        self._gm = self._rng.standard_normal(3) * sigma if sigma > 0 else np.zeros(3)
        self._gm_rate = np.zeros(3)
        # Water that neither wanders nor waves is one velocity and no acceleration for the
        # whole run: made once, read-only, and handed out at every sample.
        self._steady: tuple[np.ndarray, np.ndarray] | None = None
        if not sigma > 0 and not self._amp > 0:
            steady = (self._c0 + self._gm, np.zeros(3))
            for a in steady:
                a.setflags(write=False)
            self._steady = steady

    def peek(self, t: float, position_ned_m: np.ndarray) -> np.ndarray:
        """Water velocity (3,) NED m/s at ``t`` and ``position_ned_m`` without advancing GM."""
        return self._velocity(t, position_ned_m)

    def sample(self, t: float, position_ned_m: np.ndarray) -> np.ndarray:
        """Water velocity (3,) NED m/s at time ``t`` s and position (3,) NED m; advances GM."""
        if self._steady is not None:
            return self._steady[0]
        c = self._velocity(t, position_ned_m)
        sigma = self.spec.gauss_markov_sigma_mps
        if sigma > 0:
            new = self._a * self._gm + sigma * math.sqrt(1.0 - self._a**2) * self._rng.standard_normal(3)
            self._gm_rate = (new - self._gm) / self.Ts
            self._gm = new
        return c

    def acceleration(self, t: float, position_ned_m: np.ndarray) -> np.ndarray:
        """Water acceleration (3,) NED m/s^2 held over the control interval that starts at
        ``t`` (s) and ``position_ned_m`` (3,) m: call it after :meth:`sample` for the same
        sample (the Gauss-Markov part is the step that ``sample`` just drew, divided by Ts;
        the wave part is the material derivative at ``t + Ts/2``; see the module docstring).  Does not advance
        the process."""
        if self._steady is not None:
            return self._steady[1]
        acc = self._gm_rate.copy()
        t = t + 0.5 * self.Ts
        if self._amp > 0:
            depth = max(float(position_ned_m[2]), 0.0)
            chi = self.spec.wave_heading_rad
            s = math.cos(chi) * position_ned_m[0] + math.sin(chi) * position_ned_m[1]
            phase = self._k * s - self._omega * t
            scale = self._amp * self._omega * self._omega * math.exp(-self._k * depth)
            a_h = scale * math.sin(phase)
            E = self._amp * self._omega * math.exp(-self._k * depth)  # orbital speed, m/s
            acc = acc + np.array([a_h * math.cos(chi), a_h * math.sin(chi),
                                  scale * math.cos(phase) - self._k * E * E])
        return acc

    def _velocity(self, t: float, position_ned_m: np.ndarray) -> np.ndarray:
        if self._steady is not None:
            return self._steady[0]
        c = self._c0 + self._gm
        if self._amp > 0:
            depth = max(float(position_ned_m[2]), 0.0)
            chi = self.spec.wave_heading_rad
            s = math.cos(chi) * position_ned_m[0] + math.sin(chi) * position_ned_m[1]
            phase = self._k * s - self._omega * t
            scale = self._amp * self._omega * math.exp(-self._k * depth)
            u_h = scale * math.cos(phase)
            c = c + np.array([u_h * math.cos(chi), u_h * math.sin(chi), -scale * math.sin(phase)])
        return c
