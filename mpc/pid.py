"""The baseline: a classic cascaded PID depth autopilot (depth outer loop, pitch inner loop).

This is the controller a marine engineer would fit to a torpedo-shaped AUV before trying MPC
(Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2011, sec. 12.5 and
16.3, "depth autopilot using successive loop closure"). It follows the controller interface
of ARCHITECTURE.md so that the closed-loop runner flies it exactly like the MPC.

Notation (SI units, radians; NED world, FRD body; depth positive down, pitch nose-up
positive, a positive stern-plane angle gives a nose-up moment, B[2] > 0 in eq. 13)::

    z, z_r        measured depth and its reference, m
    e_z = z_r - z depth error, m (positive: the vehicle must go deeper)
    theta, theta_c  measured and commanded pitch, rad
    q_hat         pitch rate estimated from the measured pitch, rad/s
    zdot_hat      depth rate estimated from the measured depth, m/s
    delta         stern-plane command, rad

Outer loop (depth -> commanded pitch). With ``dz/dt = -U theta + w`` the vehicle goes deeper
with the nose DOWN (theta < 0), hence the minus sign::

    theta_c = sat_theta( -(kp_depth e_z + ki_depth I_z) + kd_depth zdot_hat )

Inner loop (pitch -> stern plane)::

    delta_c = kp_pitch (theta_c - theta) + ki_pitch I_theta - kd_pitch q_hat
    delta   = rate_limit( sat_delta(delta_c), delta_prev )

``sat_theta`` clips to +-``pitch_limit_rad``, ``sat_delta`` to +-``delta_limit_rad``, and the
rate limit keeps ``|delta - delta_prev| <= delta_rate_limit_rad_s * Ts``.

Derivatives act on the measurement, not on the error, so a reference step gives no
derivative kick; both are first-order filtered ("dirty") differences of the measured signal
with time constants ``depth_rate_filter_s`` and ``pitch_rate_filter_s`` (the sensor suite
delivers depth and pitch, not pitch rate).

Anti-windup (both integrators) is conditional integration ("clamping"): an integrator does
not integrate while its loop's output is limited AND the error pushes further into the
limit, and its contribution is clipped to the loop's output limit. The depth integrator is
moreover frozen while ``|e_z| > integrator_band_m``: on an integrating plant (depth is the
integral of -U theta) every PI step response must overshoot by as much error area as the
integrator collected on the way, so integrating only near the target keeps the overshoot of a
large depth change small while still removing the steady offset of a buoyancy or current
disturbance.

The measured disturbance ``v_preview`` is ignored: the baseline has no feed-forward.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from .config import MPCConfig
from .model import LinearModel
from .schema import INTERNAL, ConfigError, check_keys, check_table, fail, label, rule, settings, validate
from .types import ControlStep, QPStatus

__all__ = ["PIDConfig", "CascadedPID"]

_GAIN = rule(0.0)  # a gain or filter time constant: finite, >= 0
_LIMIT = rule(0.0, lo_open=True)  # a limit: finite, > 0


@dataclass(frozen=True)
class PIDConfig:
    """Gains and limits of :class:`CascadedPID` (see the module docstring for the law).

    The defaults are tuned on eq. 13 (U = 5 m/s) at ``Ts = 0.2`` s, the MPC's sample time in
    experiments/configs/controller.toml (so both controllers see the same sensor samples),
    by a grid search over the four main gains, then backed off for margin. A 10 m depth
    step with 0.05 m depth noise settles (2 %) in about 8.5 s with under 0.1 m (1 %)
    overshoot, |delta| <= 0.1 rad and |theta| <= 0.3 rad (checked by tests/test_pid.py).
    Reasoning: eq. 13 turns a plane angle into pitch rate with a static gain of about
    21.79 / 2.661 = 8.2 (rad/s)/rad, so the inner loop needs small gains; kp_pitch = 0.3
    rad/rad and kd_pitch = 0.1 s keep the loop well behaved up to 3x these gains (at 4x it
    limit-cycles against the 0.5 rad/s rate limit): an inner-loop gain margin of about
    10 dB, which covers a plane effectiveness off by a factor 3. With a fast inner loop the
    outer plant is ``z(s) ~ -U/s theta_c(s)``, so kp_depth = 0.1 rad/m gives a depth time
    constant ``1 / (U kp_depth) = 2`` s for small errors; a 10 m step saturates the pitch
    command and the vehicle descends at about ``U pitch_limit_rad = 1.5`` m/s. ki_depth =
    0.004 rad/(m s) inside a 1 m band removes the steady offset of a constant vertical
    current or buoyancy offset (time constant of the order of a minute). The limits are
    those of the constrained MPC, read from its configuration (:meth:`with_plane_limits`;
    |delta| <= 0.4 rad, 0.5 rad/s in controller.toml when this was tuned); the pitch command limit
    0.3 rad leaves room under the MPC's soft 0.35 rad pitch bound for the inner loop's
    overshoot.

    Attributes:
        Ts: sample time, s.
        p: preview length the runner passes (always 1: the PID looks one sample ahead).
        kp_depth: depth proportional gain, rad of pitch per m of depth error.
        ki_depth: depth integral gain, rad per (m s).
        kd_depth: depth-rate gain, rad per (m/s).
        depth_rate_filter_s: time constant of the depth-rate filter, s.
        integrator_band_m: the depth integrator runs only while |e_z| <= this, m
            (``inf`` integrates always).
        pitch_limit_rad: limit of the commanded pitch, rad.
        kp_pitch: pitch proportional gain, rad of plane per rad of pitch error.
        ki_pitch: pitch integral gain, rad of plane per (rad s).
        kd_pitch: pitch-rate gain, rad of plane per (rad/s).
        pitch_rate_filter_s: time constant of the pitch-rate filter, s.
        delta_limit_rad: stern-plane angle limit, rad (None: the MPC's, see with_plane_limits).
        delta_rate_limit_rad_s: stern-plane rate limit, rad/s (``inf``: none; None: the MPC's).
        source: where the values came from (error messages only; not a setting).
    """

    Ts: float = field(default=0.2, metadata=rule(0.0, 10.0, lo_open=True))
    p: int = field(default=1, metadata=rule(choices=(1,)))  # the PID uses one sample of preview
    kp_depth: float = field(default=0.1, metadata=_GAIN)
    ki_depth: float = field(default=0.004, metadata=_GAIN)
    kd_depth: float = field(default=0.0, metadata=_GAIN)
    depth_rate_filter_s: float = field(default=1.0, metadata=_GAIN)
    integrator_band_m: float = field(default=1.0, metadata=rule(0.0, lo_open=True, finite=False))
    pitch_limit_rad: float = field(default=0.3, metadata=_LIMIT)
    kp_pitch: float = field(default=0.3, metadata=_GAIN)
    ki_pitch: float = field(default=0.0, metadata=_GAIN)
    kd_pitch: float = field(default=0.1, metadata=_GAIN)
    pitch_rate_filter_s: float = field(default=0.1, metadata=_GAIN)
    # The plane's limits are the constrained MPC's (controller.toml [constraints]): None here
    # means "those of the MPC configuration the PID flies beside" (with_plane_limits).
    delta_limit_rad: float | None = field(default=None, metadata=_LIMIT)
    delta_rate_limit_rad_s: float | None = field(default=None, metadata=rule(0.0, lo_open=True, finite=False))
    source: str = field(default="<code>", compare=False, repr=False, metadata=INTERNAL)

    def __post_init__(self) -> None:
        validate(self, label(self.source, PIDConfig))

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], source: str = "<mapping>") -> "PIDConfig":
        """A validated config from a TOML table; unknown keys and bad values name key and source."""
        check_table(mapping, "", source)
        check_keys(mapping, settings(cls), source)
        return cls(**dict(mapping), source=source)

    def to_mapping(self) -> dict[str, Any]:
        """Plain dict of every setting (round-trips with :meth:`from_mapping`; a plane limit of
        None means "from the MPC configuration" and is left out of TOML)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "source"}

    def with_plane_limits(self, mpc: MPCConfig) -> "PIDConfig":
        """This config with the plane limits it leaves unset (None) taken from ``mpc``'s input
        bounds, the one place they are written (controller.toml [constraints]): |delta| <=
        min(|u_min|, |u_max|), rate min(|rate_min|, |rate_max|) (first sample, first input)."""
        if self.delta_limit_rad is not None and self.delta_rate_limit_rad_s is not None:
            return self
        return dataclasses.replace(
            self,
            delta_limit_rad=_plane_limit(mpc, "u_min", "u_max", finite=True) if self.delta_limit_rad is None
            else self.delta_limit_rad,
            delta_rate_limit_rad_s=_plane_limit(mpc, "rate_min", "rate_max", finite=False)
            if self.delta_rate_limit_rad_s is None else self.delta_rate_limit_rad_s)


def _plane_limit(mpc: MPCConfig, lo: str, hi: str, finite: bool) -> float:
    """The PID's plane limit from the MPC's bound pair (:meth:`MPCConfig.symmetric_bound`);
    a ConfigError naming the MPC's file and keys when it gives none the PID can use."""
    bound = mpc.symmetric_bound(lo, hi)
    if bound is None:
        if not finite:
            return math.inf
        raise fail(ConfigError, label(mpc.source, MPCConfig), f"{lo}/{hi}",
                   "the PID takes its plane limit from these bounds: expected a finite bound, got none")
    if bound <= 0.0:
        raise fail(ConfigError, label(mpc.source, MPCConfig), f"{lo}/{hi}",
                   f"the PID takes its plane limit min(|{lo}|, |{hi}|) from these bounds: expected > 0, got {bound:g}")
    return bound


def _clip(value: float, limit: float) -> float:
    """``value`` clipped to [-limit, limit] (plain floats: np.clip costs microseconds)."""
    return -limit if value < -limit else (limit if value > limit else value)


class CascadedPID:
    """Cascaded PID depth autopilot with the controller interface of ARCHITECTURE.md.

    Args:
        model: the eq. 13 :class:`~mpc.model.LinearModel` (``mpc.paper_model()``); only its
            output order (``output_names`` must contain ``"z"`` and ``"theta"``) and sizes are
            used - the PID has no internal model.
        config: gains and limits.
        plane_limits: the MPC configuration whose plane bounds fill the limits ``config``
            leaves unset (:meth:`PIDConfig.with_plane_limits`); needed unless it sets them.

    ``step`` returns a :class:`~mpc.types.ControlStep` with ``status =
    QPStatus.UNCONSTRAINED`` meaning "no QP was solved" (the law is explicit), ``epsilon = 0``,
    ``y_pred`` a (1, ny) array of NaN (no prediction), ``x_est`` NaN (nx,), ``d_est`` empty
    and ``innovation`` zeros (these four read-only, shared by every record of the controller;
    the record is a lean ControlStep subclass that compares and pickles as one). ``n_active``
    counts the limits in force at that sample (pitch command, plane angle, plane rate). A
    non-finite measurement holds the last input and
    reports ``QPStatus.FALLBACK_HOLD``.
    """

    def __init__(self, model: LinearModel, config: PIDConfig | None = None,
                 plane_limits: MPCConfig | None = None) -> None:
        if not isinstance(model, LinearModel):
            raise TypeError("model: expected a LinearModel")
        config = PIDConfig() if config is None else config
        if not isinstance(config, PIDConfig):
            raise TypeError("config: expected a PIDConfig")
        for name in ("z", "theta"):
            if name not in model.output_names:
                raise ValueError(f"model: output {name!r} is needed by the PID, outputs are {model.output_names}")
        if model.nu != 1:
            raise ValueError(f"model: the PID drives one stern plane (nu = 1), got nu = {model.nu}")
        if plane_limits is not None:
            config = config.with_plane_limits(plane_limits)
        if config.delta_limit_rad is None or config.delta_rate_limit_rad_s is None:
            raise ValueError("delta_limit_rad/delta_rate_limit_rad_s: not set; give them in the PID's table or "
                             "pass plane_limits = the MPC configuration whose plane bounds the PID shares "
                             "(experiments/configs/controller.toml [constraints])")
        self._lim_d: float = config.delta_limit_rad
        self._rate_d: float = config.delta_rate_limit_rad_s
        self.config = config
        self.Ts: float = config.Ts
        if model.Ts is None or abs(model.Ts - config.Ts) > 1e-12:
            model = model.discretize(config.Ts)
        self.model: LinearModel = model
        self._iz = model.output_names.index("z")
        self._itheta = model.output_names.index("theta")
        self._ny, self._nx = model.ny, model.nx
        # Filter coefficients of the dirty derivatives: y_f[k] = a y_f[k-1] + (1 - a) raw[k].
        self._a_z = math.exp(-config.Ts / config.depth_rate_filter_s) if config.depth_rate_filter_s > 0 else 0.0
        self._a_q = math.exp(-config.Ts / config.pitch_rate_filter_s) if config.pitch_rate_filter_s > 0 else 0.0
        self._const = self._constants()
        self.reset()

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], model: LinearModel, source: str = "<mapping>",
                     plane_limits: MPCConfig | None = None) -> "CascadedPID":
        """Build from the scenario's ``[controller.pid]`` table (keys of :class:`PIDConfig`);
        the limits it leaves unset from ``plane_limits`` (see :meth:`PIDConfig.with_plane_limits`)."""
        return cls(model, PIDConfig.from_mapping(mapping, source=source), plane_limits)

    # ------------------------------------------------------------------ protocol
    def reset(self, u_prev: np.ndarray | None = None, x0: np.ndarray | None = None) -> None:
        """Start a run: integrators and filters cleared, last plane angle ``u_prev`` (1,) rad.

        ``x0`` is accepted for interface compatibility and ignored (no model state).
        """
        self._u_prev = 0.0 if u_prev is None else float(np.asarray(u_prev, dtype=float).reshape(-1)[0])
        self._int_z = 0.0  # integral of e_z, m s
        self._int_theta = 0.0  # integral of the pitch error, rad s
        self._z_last: float | None = None
        self._theta_last: float | None = None
        self._zdot = 0.0
        self._q = 0.0
        self._theta_c = 0.0

    @property
    def integrator_states(self) -> tuple[float, float]:
        """(I_z in m s, I_theta in rad s): the integrators' present values."""
        return self._int_z, self._int_theta

    @property
    def pitch_command(self) -> float:
        """Commanded pitch of the last step, rad."""
        return self._theta_c

    def step(self, y_meas: np.ndarray, r_preview: np.ndarray, v_preview: np.ndarray | None = None,
             x_meas: np.ndarray | None = None) -> ControlStep:
        """One sample: measured (ny,) outputs and the (p, ny) reference for k+1 -> plane command.

        ``v_preview`` and ``x_meas`` are accepted and ignored (no feed-forward, output feedback).
        """
        t0 = time.perf_counter()
        cfg = self.config
        Ts = cfg.Ts
        y = np.asarray(y_meas, dtype=float).reshape(-1)
        r_z = float(np.asarray(r_preview, dtype=float).reshape(-1)[self._iz])  # r(k+1), first row
        z, theta = float(y[self._iz]), float(y[self._itheta])
        if not (math.isfinite(z) and math.isfinite(theta) and math.isfinite(r_z)):
            return self._record(self._u_prev, 0.0, QPStatus.FALLBACK_HOLD, 0, t0, held=True)

        # Filtered derivatives of the measurements (zero on the first sample).
        if self._z_last is not None and self._theta_last is not None:  # set together
            self._zdot = self._a_z * self._zdot + (1 - self._a_z) * (z - self._z_last) / Ts
            self._q = self._a_q * self._q + (1 - self._a_q) * (theta - self._theta_last) / Ts
        self._z_last, self._theta_last = z, theta

        # Outer loop: depth error -> pitch command (nose down to go deeper).
        e_z = r_z - z
        lim_t = cfg.pitch_limit_rad
        n_active = 0
        pre = -(cfg.kp_depth * e_z + cfg.ki_depth * self._int_z) + cfg.kd_depth * self._zdot
        if cfg.ki_depth > 0 and abs(e_z) <= cfg.integrator_band_m:
            # Integrate unless the command is limited and the error would push it further.
            pushes_out = (pre <= -lim_t and e_z > 0) or (pre >= lim_t and e_z < 0)
            if not pushes_out:
                self._int_z += e_z * Ts
            # The integral term alone never exceeds the pitch limit.
            self._int_z = _clip(self._int_z, lim_t / cfg.ki_depth)
        theta_c_raw = -(cfg.kp_depth * e_z + cfg.ki_depth * self._int_z) + cfg.kd_depth * self._zdot
        theta_c = _clip(theta_c_raw, lim_t)
        n_active += theta_c != theta_c_raw
        self._theta_c = theta_c

        # Inner loop: pitch error and pitch rate -> plane angle.
        e_t = theta_c - theta
        lim_d = self._lim_d
        d_rate = self._rate_d * Ts
        lo = max(-lim_d, self._u_prev - d_rate)
        hi = min(lim_d, self._u_prev + d_rate)
        pre_d = cfg.kp_pitch * e_t + cfg.ki_pitch * self._int_theta - cfg.kd_pitch * self._q
        if cfg.ki_pitch > 0:
            pushes_out = (pre_d >= hi and e_t > 0) or (pre_d <= lo and e_t < 0)
            if not pushes_out:
                self._int_theta += e_t * Ts
            self._int_theta = _clip(self._int_theta, lim_d / cfg.ki_pitch)
        delta_raw = cfg.kp_pitch * e_t + cfg.ki_pitch * self._int_theta - cfg.kd_pitch * self._q
        delta = min(max(delta_raw, lo), hi)
        if delta != delta_raw:
            n_active += 1
        du = delta - self._u_prev
        self._u_prev = delta
        return self._record(delta, du, QPStatus.UNCONSTRAINED, n_active, t0)

    # ------------------------------------------------------------------ helpers
    def _record(self, u: float, du: float, status: QPStatus, n_active: int, t0: float,
                held: bool = False) -> ControlStep:
        rec = _new(_PIDStep)
        _set(rec, "_m", (u, du, status, held, int(n_active), time.perf_counter() - t0))
        _set(rec, "_c", self._const)
        _set(rec, "_up", None)
        return rec

    def _constants(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """The record's arrays that never change (read-only, shared by every record):
        y_pred NaN (p, ny), x_est NaN (nx,), d_est (0,), innovation zeros (ny,); and p."""
        p = self.config.p
        arrays = (np.full((p, self._ny), np.nan), np.full(self._nx, np.nan), np.zeros(0), np.zeros(self._ny))
        for a in arrays:
            a.flags.writeable = False
        return (*arrays, p)


_new = object.__new__
_set = object.__setattr__  # ControlStep is frozen: records are filled once, in _record


class _PIDStep(ControlStep):
    """The PID's ControlStep: the same fields, its scalars kept as numbers and its arrays made
    on read (u, du, u_pred: fresh each read; u_pred kept after the first) or shared read-only
    constants (y_pred, x_est, d_est, innovation never change). Immutable like ControlStep;
    pickles as a ControlStep."""

    __slots__ = ("_m", "_c", "_up")
    _m: tuple[Any, ...]  # (u, du, status, held, n_active, step_time_s)
    _c: tuple[Any, ...]  # CascadedPID._constants()
    _up: np.ndarray | None  # u_pred once read

    epsilon = property(lambda s: 0.0)
    status = property(lambda s: s._m[2])
    iterations = property(lambda s: 0)
    solve_time_s = property(lambda s: 0.0)
    held = property(lambda s: s._m[3])
    n_active = property(lambda s: s._m[4])
    step_time_s = property(lambda s: s._m[5])
    solver_status = property(lambda s: 0)
    polish_status = property(lambda s: 0)
    kkt_residual = property(lambda s: 0.0)

    u = property(lambda s: np.array((s._m[0],)))
    du = property(lambda s: np.array((s._m[1],)))
    y_pred = property(lambda s: s._c[0])
    x_est = property(lambda s: s._c[1])
    d_est = property(lambda s: s._c[2])
    innovation = property(lambda s: s._c[3])

    @property
    def u_pred(self) -> np.ndarray:
        up = self._up
        if up is None:
            up = np.full((self._c[4], 1), self._m[0])
            _set(self, "_up", up)
        return up

    def __reduce__(self):
        return ControlStep, tuple(getattr(self, f.name) for f in dataclasses.fields(ControlStep))
