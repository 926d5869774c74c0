"""Propeller and surge-speed hold: thrust and torque from shaft speed and advance speed, and
the rpm loop on a speed set point that a real AUV flies.

Open-water propeller (Fossen 2021, *Handbook of Marine Craft Hydrodynamics and Motion
Control*, 2nd ed., sec. 9.1, eqs. 9.4-9.7 and 9.10)::

    J   = V_a / (n D)                  advance ratio, V_a = (1 - w) u_r (wake fraction w)
    T   = rho D^4 K_T(J) n |n|          propeller thrust, N
    Q   = rho D^5 K_Q(J) n |n|          shaft torque, N m
    X   = (1 - t) T                     surge force on the hull (thrust deduction t)

with K_T and K_Q polynomials in J, ``K(J) = sum_i c_i J^i``.  Written in n and V_a (so the
formula stays finite at n -> 0), ``K_T(J) n |n| = sum_i c_i (V_a / D)^i n^(2-i)`` for the
linear and quadratic terms used here (degree <= 2, forward shaft speed n >= 0): at n = 0 a
moving vehicle's propeller gives ``c_2 rho D^2 V_a^2`` (windmilling), 0 for the linear fits of
Fossen's REMUS 100 model.  Every coefficient comes from the vehicle's own data file (with its
source), never from this module.

Motor: first-order shaft-speed lag ``dn/dt = (n_cmd - n) / T_m`` (Fossen 2021 sec. 9.1's
propeller time constant), integrated exactly per physics step with the command held;
``n_cmd`` is clamped to [rpm_min, rpm_max].

Speed hold (:class:`SpeedHold`): once per control sample a PI on the surge speed through
the water sets the rpm command about its trim value, anti-windup by conditional
integration.  Gains from the linearised surge dynamics at the set point (motor lag taken as
fast): ``(m + m_A) du/dt = b_n dn - d_u du`` with ``b_n = dX/dn`` and
``d_u = d(drag)/du - dX/du``; with ``dn = kp e + ki int e`` the closed loop
``(m + m_A) s^2 + (d_u + b_n kp) s + b_n ki`` is critically damped at the bandwidth omega:
``kp = (2 omega (m + m_A) - d_u) / b_n``, ``ki = omega^2 (m + m_A) / b_n``.

Frames: thrust acts along the body x axis (forward) through the propeller hub; the torque
reaction on the hull is a roll moment about body x.  Units SI; shaft speed in rps inside,
rpm at the public boundary where named ``*_rpm``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["PROPULSION_KEYS", "PropellerParams", "Propeller", "PropulsionUnit", "SpeedHold", "SpeedHoldGains",
           "speed_hold_gains"]


#: Keys of a ``[propulsion]`` table: name -> (unit, required).  Each entry is an inline table
#: ``{value = ..., unit = "...", source = "..."}`` like every coefficient of a vehicle file.
PROPULSION_KEYS: dict[str, tuple[str, bool]] = {
    "diameter": ("m", True),
    "kt_0": ("1", True), "kt_1": ("1", True), "kt_2": ("1", False),
    "kq_0": ("1", True), "kq_1": ("1", True), "kq_2": ("1", False),
    "wake_fraction": ("1", True),
    "thrust_deduction": ("1", True),
    "rpm_min": ("rpm", True),
    "rpm_max": ("rpm", True),
    "motor_timeconst": ("s", True),
    "x": ("m", False),
    "torque_sign": ("1", False),
    "nominal_speed": ("m/s", True),
    "speed_hold_bandwidth": ("rad/s", True),
}


def _entry(table: Mapping[str, Any], key: str, source: str) -> float | None:
    unit, required = PROPULSION_KEYS[key]
    if key not in table:
        if required:
            raise ValueError(f"{source}: missing key 'propulsion.{key}'")
        return None
    ent = table[key]
    if not isinstance(ent, Mapping) or "value" not in ent or set(ent) - {"value", "unit", "source"}:
        raise ValueError(f"{source}: key 'propulsion.{key}' must be an inline table "
                         "{value = ..., unit = \"...\", source = \"...\"}")
    if ent.get("unit") != unit:
        raise ValueError(f"{source}: key 'propulsion.{key}' must be in {unit!r}, got {ent.get('unit')!r}")
    if not isinstance(ent.get("source"), str) or not ent["source"].strip():
        raise ValueError(f"{source}: key 'propulsion.{key}' needs a non-empty 'source'")
    val = ent["value"]
    if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
        raise ValueError(f"{source}: key 'propulsion.{key}.value' must be a finite number, got {val!r}")
    return float(val)


@dataclass(frozen=True)
class PropellerParams:
    """One propeller and its motor (every number from the vehicle's data file).

    diameter_m: D, m.  kt, kq: open-water coefficients (c_0, c_1[, c_2]) of K_T(J), K_Q(J),
    dimensionless.  wake_fraction: w, V_a = (1 - w) u.  thrust_deduction: t, X = (1 - t) T.
    rpm_min, rpm_max: shaft-speed command limits, rev/min (rpm_min >= 0: forward only).
    motor_timeconst_s: T_m, s.  x_m: propeller hub station along body x from the body origin
    (m, FRD x = MuJoCo B x).  torque_sign: +1 for a right-handed propeller (turning clockwise
    seen from astern, roll reaction on the hull -Q about body x FRD), -1 for left-handed, 0
    for a contra-rotating pair (the shaft torques cancel on the hull).
    nominal_speed_mps: the vehicle's cruise speed through the water (m/s), the speed hold's
    default set point; speed_hold_bandwidth_rad_s: the speed loop's closed-loop bandwidth
    (rad/s, well below 1 / motor_timeconst_s).
    source: where the numbers come from (file and citation).
    """

    diameter_m: float
    kt: tuple[float, ...]
    kq: tuple[float, ...]
    wake_fraction: float
    thrust_deduction: float
    rpm_min: float
    rpm_max: float
    motor_timeconst_s: float
    x_m: float = 0.0
    torque_sign: float = 1.0
    nominal_speed_mps: float = 1.0
    speed_hold_bandwidth_rad_s: float = 1.0
    source: str = "<unspecified>"

    def __post_init__(self) -> None:
        self._check_propeller()
        self._check_motor_and_speed_hold()
        if self.torque_sign not in (1.0, -1.0, 0.0):
            raise ValueError(f"{self.source}: propulsion.torque_sign must be +1, -1 or 0, got {self.torque_sign}")

    def _check_propeller(self) -> None:
        """The open-water propeller: D > 0, K_T and K_Q polynomials, 0 <= w < 1, 0 <= t < 1."""
        src = self.source
        if not (self.diameter_m > 0.0):
            raise ValueError(f"{src}: propulsion.diameter_m must be > 0, got {self.diameter_m}")
        for name in ("kt", "kq"):
            c = getattr(self, name)
            if not (1 <= len(c) <= 3) or not all(math.isfinite(x) for x in c):
                raise ValueError(f"{src}: propulsion.{name} must be 1 to 3 finite polynomial "
                                 f"coefficients (c0, c1, c2) of J, got {c!r}")
        if not (0.0 <= self.wake_fraction < 1.0):
            raise ValueError(f"{src}: propulsion.wake_fraction must be in [0, 1), got {self.wake_fraction}")
        if not (0.0 <= self.thrust_deduction < 1.0):
            raise ValueError(f"{src}: propulsion.thrust_deduction must be in [0, 1), got "
                             f"{self.thrust_deduction}")

    def _check_motor_and_speed_hold(self) -> None:
        """The motor and the speed loop: 0 <= rpm_min < rpm_max, T_m > 0, a cruise speed > 0
        and a speed-hold bandwidth in (0, 1 / T_m)."""
        src = self.source
        if not (0.0 <= self.rpm_min < self.rpm_max):
            raise ValueError(f"{src}: propulsion needs 0 <= rpm_min < rpm_max, got "
                             f"{self.rpm_min}, {self.rpm_max}")
        if not (self.motor_timeconst_s > 0.0):
            raise ValueError(f"{src}: propulsion.motor_timeconst_s must be > 0, got "
                             f"{self.motor_timeconst_s}")
        if not (self.nominal_speed_mps > 0.0):
            raise ValueError(f"{src}: propulsion.nominal_speed must be > 0, got {self.nominal_speed_mps}")
        if not (0.0 < self.speed_hold_bandwidth_rad_s < 1.0 / self.motor_timeconst_s):
            raise ValueError(f"{src}: propulsion.speed_hold_bandwidth must be in (0, 1 / motor_timeconst) "
                             f"rad/s, got {self.speed_hold_bandwidth_rad_s}")

    @classmethod
    def from_table(cls, table: Mapping[str, Any], source: str) -> "PropellerParams":
        """From the ``[propulsion]`` table of a vehicle's coefficient file (keys and units in
        :data:`PROPULSION_KEYS`, each ``{value, unit, source}``); an unknown key, a wrong unit
        or a bad value is a ValueError naming ``source`` and the key."""
        extra = sorted(set(table) - set(PROPULSION_KEYS))
        if extra:
            raise ValueError(f"{source}: unknown key(s) in [propulsion]: {', '.join(extra)} "
                             f"(known: {', '.join(PROPULSION_KEYS)})")
        v = {k: _entry(table, k, source) for k in PROPULSION_KEYS}

        def req(key: str) -> float:  # a required key: _entry raised if it is missing
            value = v[key]
            assert value is not None
            return value

        def poly(name: str) -> tuple[float, ...]:
            c = [req(f"{name}_0"), req(f"{name}_1")]
            c2 = v[f"{name}_2"]
            if c2 is not None:
                c.append(c2)
            return tuple(float(x) for x in c)

        return cls(diameter_m=req("diameter"), kt=poly("kt"), kq=poly("kq"),
                   wake_fraction=req("wake_fraction"), thrust_deduction=req("thrust_deduction"),
                   rpm_min=req("rpm_min"), rpm_max=req("rpm_max"),
                   motor_timeconst_s=req("motor_timeconst"),
                   x_m=0.0 if v["x"] is None else v["x"],
                   torque_sign=1.0 if v["torque_sign"] is None else v["torque_sign"],
                   nominal_speed_mps=req("nominal_speed"),
                   speed_hold_bandwidth_rad_s=req("speed_hold_bandwidth"), source=source)


class Propeller:
    """The open-water propeller of :class:`PropellerParams` in water of density ``rho``.

    The thrust and torque laws are written once, as the coefficients ``(A2, A1, A0)`` of
    ``X = A2 n^2 + A1 n u + A0 u^2`` (hull force, N, n in rps, u surge speed through the water
    in m/s) and ``Q = B2 n^2 + B1 n u + B0 u^2`` (shaft torque, N m), which the kernels and the
    trim use alike.
    """

    def __init__(self, params: PropellerParams, rho_kg_m3: float) -> None:
        if not (rho_kg_m3 > 0.0):
            raise ValueError(f"rho_kg_m3 must be > 0, got {rho_kg_m3}")
        self.params = params
        self.rho = float(rho_kg_m3)
        p = params
        D = p.diameter_m
        va = 1.0 - p.wake_fraction  # V_a per unit u

        def expand(c: tuple[float, ...], scale: float) -> tuple[float, float, float]:
            c0, c1, c2 = (tuple(c) + (0.0, 0.0))[:3]
            return (scale * c0, scale * c1 * va / D, scale * c2 * (va / D) ** 2)

        self.thrust_coefs = expand(p.kt, (1.0 - p.thrust_deduction) * self.rho * D ** 4)
        self.open_water_thrust_coefs = expand(p.kt, self.rho * D ** 4)
        self.torque_coefs = expand(p.kq, self.rho * D ** 5)

    # -- open-water quantities -------------------------------------------------------------
    def advance_ratio(self, n_rps: float, u_mps: float) -> float:
        """J = V_a / (n D); inf at n = 0."""
        va = (1.0 - self.params.wake_fraction) * u_mps
        return math.inf if n_rps == 0.0 else va / (n_rps * self.params.diameter_m)

    @staticmethod
    def _poly(c: tuple[float, float, float], n: float, u: float) -> float:
        return c[0] * n * n + c[1] * n * u + c[2] * u * u

    def thrust_N(self, n_rps: float, u_mps: float) -> float:
        """Open-water propeller thrust T (N) at shaft speed ``n_rps`` >= 0 and surge speed
        ``u_mps`` through the water."""
        return self._poly(self.open_water_thrust_coefs, n_rps, u_mps)

    def hull_force_N(self, n_rps: float, u_mps: float) -> float:
        """Surge force on the hull X = (1 - t) T, N (body x forward)."""
        return self._poly(self.thrust_coefs, n_rps, u_mps)

    def torque_Nm(self, n_rps: float, u_mps: float) -> float:
        """Shaft torque Q, N m (>= 0 while the propeller absorbs power)."""
        return self._poly(self.torque_coefs, n_rps, u_mps)

    def roll_moment_frd_Nm(self, n_rps: float, u_mps: float) -> float:
        """Torque reaction on the hull about body x, FRD (N m): -torque_sign Q."""
        return -self.params.torque_sign * self.torque_Nm(n_rps, u_mps)

    def rps_for_hull_force(self, force_N: float, u_mps: float) -> float:
        """Shaft speed n >= 0 (rps) giving hull force ``force_N`` at ``u_mps``: the positive
        root of A2 n^2 + A1 u n + A0 u^2 = X (the trim rpm).  Raises ValueError when no
        forward shaft speed gives it (X below the windmilling force)."""
        A2, A1, A0 = self.thrust_coefs
        b, c = A1 * u_mps, A0 * u_mps * u_mps - force_N
        if A2 <= 0.0:
            raise ValueError(f"{self.params.source}: K_T(0) must be > 0 for a forward propeller")
        disc = b * b - 4.0 * A2 * c
        if disc < 0.0:
            raise ValueError(f"no shaft speed gives {force_N} N at {u_mps} m/s")
        n = (-b + math.sqrt(disc)) / (2.0 * A2)
        if n < 0.0:
            raise ValueError(f"hull force {force_N} N at {u_mps} m/s needs a reversed propeller")
        return n

    def dforce_dn(self, n_rps: float, u_mps: float) -> float:
        """dX/dn, N s (per rps)."""
        A2, A1, _ = self.thrust_coefs
        return 2.0 * A2 * n_rps + A1 * u_mps

    def dforce_du(self, n_rps: float, u_mps: float) -> float:
        """dX/du, N s/m."""
        _, A1, A0 = self.thrust_coefs
        return A1 * n_rps + 2.0 * A0 * u_mps

    def motor_step(self, n_rps: float, n_cmd_rps: float, dt_s: float) -> float:
        """Shaft speed after ``dt_s`` of the first-order motor with the command held (exact)."""
        a = math.exp(-dt_s / self.params.motor_timeconst_s)
        return n_cmd_rps + (n_rps - n_cmd_rps) * a


@dataclass(frozen=True)
class SpeedHoldGains:
    """PI gains of the rpm loop: rpm command = rpm_trim + kp e + ki int e, e = U_set - u
    (m/s); kp in rps per m/s, ki in rps per m; u_set_mps and n_trim_rps the operating point."""

    u_set_mps: float
    n_trim_rps: float
    kp: float
    ki: float


def speed_hold_gains(prop: Propeller, u_set_mps: float, drag_N: float, ddrag_du: float,
                     surge_mass_kg: float, bandwidth_rad_s: float) -> SpeedHoldGains:
    """Gains of a critically damped speed loop (module docstring) at the set point.

    drag_N: surge resistance at ``u_set_mps`` (N, what the hull force must balance, the trim
    thrust); ddrag_du: its slope (N s/m); surge_mass_kg: m + m_A,xx (kg);
    bandwidth_rad_s: closed-loop bandwidth (rad/s), well below 1 / motor_timeconst_s.
    """
    if not (bandwidth_rad_s > 0.0):
        raise ValueError(f"bandwidth_rad_s must be > 0, got {bandwidth_rad_s}")
    n0 = prop.rps_for_hull_force(drag_N, u_set_mps)
    b_n = prop.dforce_dn(n0, u_set_mps)
    if b_n <= 0.0:
        raise ValueError(f"dX/dn = {b_n} <= 0 at the set point: the propeller cannot hold "
                         f"{u_set_mps} m/s")
    d_u = ddrag_du - prop.dforce_du(n0, u_set_mps)
    kp = max(0.0, (2.0 * bandwidth_rad_s * surge_mass_kg - d_u) / b_n)
    ki = bandwidth_rad_s ** 2 * surge_mass_kg / b_n
    return SpeedHoldGains(u_set_mps=float(u_set_mps), n_trim_rps=n0, kp=kp, ki=ki)


class SpeedHold:
    """The surge-speed autopilot: a PI on speed through the water giving the shaft-speed
    command (rps), clamped to the propeller's rpm range, integrating only while not
    saturated.  ``update(u_mps, dt_s)`` once per control sample returns the command held
    over the next sample."""

    def __init__(self, prop: Propeller, gains: SpeedHoldGains) -> None:
        self.prop = prop
        self.gains = gains
        self._lo = prop.params.rpm_min / 60.0
        self._hi = prop.params.rpm_max / 60.0
        self.integral = 0.0

    def reset(self) -> None:
        self.integral = 0.0

    def update(self, u_mps: float, dt_s: float) -> float:
        g = self.gains
        err = g.u_set_mps - u_mps
        trial = self.integral + err * dt_s
        raw = g.n_trim_rps + g.kp * err + g.ki * trial
        if self._lo <= raw <= self._hi:
            self.integral = trial
        return min(self._hi, max(self._lo, raw))


class PropulsionUnit:
    """The propeller, its motor and (optionally) the speed hold of one vehicle, advanced once
    per control interval.

    ``interval(u_mps, duration_s)`` is called at the start of each interval with the surge
    speed through the water: the speed hold (when on) sets the shaft-speed command held over
    the interval, the motor is integrated exactly over it, and the returned hull force X (N,
    body x) and roll moment K (N m, FRD) are the interval means of the thrust and torque laws
    with u held (X is quadratic in n: the means of n and n^2 of the exponential approach are
    exact).  Over a 0.1 s interval u changes by far less than 1 %: the surge time constant of
    an AUV is ~10 s.
    """

    def __init__(self, prop: Propeller) -> None:
        self.prop = prop
        self.n_rps = 0.0
        self.n_cmd_rps = 0.0
        self.hold: SpeedHold | None = None
        self.force_N = 0.0
        self.roll_Nm = 0.0

    def reset(self, n_rps: float) -> None:
        """Shaft speed and command ``n_rps`` (rps), speed hold off."""
        self.n_rps = self.n_cmd_rps = float(n_rps)
        self.hold = None

    def set_rpm_command(self, rpm: float) -> None:
        """Shaft-speed command (rpm), clamped to the propeller's range; speed hold off."""
        p = self.prop.params
        self.hold = None
        self.n_cmd_rps = min(p.rpm_max, max(p.rpm_min, float(rpm))) / 60.0

    def interval(self, u_mps: float, duration_s: float) -> tuple[float, float]:
        if self.hold is not None:
            self.n_cmd_rps = self.hold.update(u_mps, duration_s)
        T = self.prop.params.motor_timeconst_s
        n0, nc = self.n_rps, self.n_cmd_rps
        if duration_s <= 0.0:
            return self.force_N, self.roll_Nm
        r = duration_s / T
        e1 = math.exp(-r)
        m1 = (1.0 - e1) / r                  # mean of e^{-t/T} over the interval
        m2 = (1.0 - e1 * e1) / (2.0 * r)     # mean of e^{-2t/T}
        dn = n0 - nc
        n_mean = nc + dn * m1
        n2_mean = nc * nc + 2.0 * nc * dn * m1 + dn * dn * m2
        A2, A1, A0 = self.prop.thrust_coefs
        B2, B1, B0 = self.prop.torque_coefs
        u = u_mps
        self.force_N = A2 * n2_mean + A1 * n_mean * u + A0 * u * u
        self.roll_Nm = -self.prop.params.torque_sign * (B2 * n2_mean + B1 * n_mean * u + B0 * u * u)
        self.n_rps = nc + dn * e1
        return self.force_N, self.roll_Nm
