"""Physics checks of a shipped vehicle against closed forms: the free surface, water-motion
inertia and propulsion (issue #8; ``auvsim.plant.checks.validation_report`` gathers them with the
derivative and step-response checks of ``auvsim.plant.checks.validation``):

* ``surface`` (:func:`surface_check`): the vehicle made light floats at rest; its draft and
  pitch stiffness against ``rho g V`` and ``rho g I_L`` of its hull (an independent
  quadrature of the continuous hull profile, not the kernel's sections), and the
  acceleration of the vehicle fully in air against g;
* ``wave_following_ratio`` (:func:`wave_following`): the neutrally buoyant vehicle at rest
  in an oscillating uniform vertical flow; the amplitude of its heave displacement over the
  water particle's (1 from Froude-Krylov plus added mass);
* ``propulsion`` (:func:`propulsion_check`): open-water points of the propeller and the
  speed hold recovering its set point.

Every measured number comes from the MuJoCo vehicle (``Vehicle.step`` / ``mj_forward`` with
the project hydrodynamics); the expected numbers are computed here from the vehicle's
geometry and mass by other means.  Frames: NED / FRD at this boundary (``auvsim.plant.frames``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import mujoco
import numpy as np
from scipy.optimize import brentq

from mpc.schema import whole_multiple
import tomllib
from auvsim.plant import vehicles


__all__ = ["SurfaceCheck", "WaveFollowing", "PropulsionCheck", "surface_check", "wave_following",
           "propulsion_check", "hull_expected_floating"]


@dataclass(frozen=True)
class SurfaceCheck:
    """Floating at rest and falling in air (SI, FRD/NED).

    mass_fraction: the light vehicle's weight over its full buoyancy; draft_m: keel depth
    at the measured equilibrium (m); draft_expected_m: from rho g V_sub(draft) = W on the
    continuous hull profile; pitch_stiffness_*: -dM/dtheta of buoyancy + gravity at that
    equilibrium (N m/rad), expected rho g I_L + W (z_B - z_G) (the metacentric formula,
    I_L of the waterplane about its centre of flotation); waterplane_term_Nm_per_rad:
    rho g I_L alone; heave_stiffness_*: -dZ/dz (N/m) against rho g A_wp; equilibrium_pitch_rad;
    fall_acceleration_mps2: fitted acceleration of the vehicle released at rest fully in
    air (m/s^2, down +) and gravity_mps2.
    """

    mass_fraction: float
    draft_m: float
    draft_expected_m: float
    pitch_stiffness_Nm_per_rad: float
    pitch_stiffness_expected_Nm_per_rad: float
    waterplane_term_Nm_per_rad: float
    heave_stiffness_N_per_m: float
    heave_stiffness_expected_N_per_m: float
    equilibrium_pitch_rad: float
    fall_acceleration_mps2: float
    gravity_mps2: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def _profile(vehicle, n: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    """The vehicle's hull profile r(x) from its ``hydro.toml`` at ``n`` strips (x increasing,
    m): far finer than the kernel's sections, for the expected values."""


    hm = vehicle.hydro_model
    if hm is None:
        raise ValueError(f"vehicle {vehicle.name!r} has no hydro.toml: no hull profile")
    tab = dict(tomllib.loads(Path(hm.source).read_text())["hull"])
    build = {"myring": vehicles._myring, "spheroid": vehicles._spheroid}[tab["profile"]]
    prof = build(tab, Path(hm.source), n, {})
    order = np.argsort(prof.stations_x_m)
    x = np.asarray(prof.stations_x_m)[order]
    r = np.asarray(prof.radii_m)[order]
    # out to the hull's ends (the end strips' outer edges), radius held over the half strip
    lo = x[0] - 0.5 * prof.widths_m[order][0]
    hi = x[-1] + 0.5 * prof.widths_m[order][-1]
    return np.concatenate([[lo], x, [hi]]), np.concatenate([[r[0]], r, [r[-1]]])


def hull_expected_floating(x_m: np.ndarray, r_m: np.ndarray, volume_scale: float, rho: float,
                           g: float, weight_N: float, z_g_up_m: float, n_grid: int = 20001) -> dict[str, float]:
    """Floating state of a level hull of revolution with profile r(x) (piecewise linear
    through ``x_m``, ``r_m``; m, x from the body origin, axis through o), by fine quadrature
    (``n_grid`` points, trapezoidal; independent of the kernel's sections): the axis depth d
    with rho g s V_sub(d) = W, the keel draft d + r_max, I_L of the waterplane about its
    centre of flotation, A_wp, the centre of buoyancy height z_B above the axis, and the
    pitch stiffness rho g s (I_L + V_sub z_B) - W z_G (the metacentric formula
    rho g V GM_L).  ``volume_scale`` s = vehicle volume / hull volume (1 for a hull that is
    the displaced volume); z_g_up_m: CG height above the axis (m)."""
    x = np.linspace(float(x_m[0]), float(x_m[-1]), n_grid)
    r = np.interp(x, x_m, r_m)

    def seg(d: float) -> tuple[np.ndarray, np.ndarray]:
        c = np.clip(d / np.maximum(r, 1e-300), -1.0, 1.0)
        area = r * r * (np.arccos(-c) + c * np.sqrt(1.0 - c * c))
        q = np.clip(r * r - d * d, 0.0, None)
        return area, -(2.0 / 3.0) * q * np.sqrt(q)

    r_max = float(np.max(r_m))
    d = brentq(lambda d: rho * g * volume_scale * np.trapezoid(seg(d)[0], x) - weight_N,
               -r_max, r_max, xtol=1e-12)
    half = np.sqrt(np.clip(r * r - d * d, 0.0, None))
    A_wp = 2.0 * float(np.trapezoid(half, x))
    x_f = 2.0 * float(np.trapezoid(x * half, x)) / A_wp
    I_L = 2.0 * float(np.trapezoid((x - x_f) ** 2 * half, x))
    area, mom = seg(d)
    V = float(np.trapezoid(area, x))
    z_b = float(np.trapezoid(mom, x)) / V
    k_pitch = rho * g * volume_scale * (I_L + V * z_b) - weight_N * z_g_up_m
    return {"axis_depth_m": d, "draft_m": d + r_max, "I_L_m4": I_L, "A_wp_m2": A_wp,
            "z_b_m": z_b, "pitch_stiffness_Nm_per_rad": k_pitch,
            "waterplane_term_Nm_per_rad": rho * g * volume_scale * I_L,
            "heave_stiffness_N_per_m": rho * g * volume_scale * A_wp}


def _static_wrench(vehicle, depth_m: float, pitch_rad: float) -> tuple[float, float]:
    """(Z down, M nose-up) generalised force on the vehicle at rest (N, N m, NED/FRD)."""
    vehicle.set_state_frd(depth_m, pitch_rad, np.zeros(6))
    d = vehicle.data
    a = vehicle.ids["free_dof"]
    f = d.qfrc_passive + d.qfrc_actuator + d.qfrc_applied - d.qfrc_bias
    return -float(f[a + 2]), -float(f[a + 4])  # world z up -> down; B y (port) -> FRD y


def _lighten(vehicle, mass_fraction: float) -> None:
    """Scale every vehicle body's mass and inertia by ``mass_fraction`` in the compiled
    model (CG unchanged; the displaced volume, fixed at load, stays): the test condition of a
    vehicle that floats."""
    m = vehicle.model
    root = vehicle.ids["body"]
    for b in range(m.nbody):
        if int(m.body_rootid[b]) == root:
            m.body_mass[b] *= mass_fraction
            m.body_inertia[b] *= mass_fraction
    mujoco.mj_setConst(m, vehicle.data)


def surface_check(vehicle, mass_fraction: float = 0.5, fall_time_s: float = 0.3) -> SurfaceCheck:
    """Floating and falling (see :class:`SurfaceCheck`).  ``vehicle`` is modified (lightened,
    its state set): pass one made for the check."""
    if not (0.05 <= mass_fraction <= 0.95):
        raise ValueError(f"mass_fraction must be in [0.05, 0.95], got {mass_fraction}")
    m = vehicle.model
    g = float(np.linalg.norm(m.opt.gravity))
    W_full = vehicle.buoyancy_N
    rho = W_full / (g * vehicle.displaced_volume_m3)  # the water's (m.opt.density is 0 for
    # a manoeuvring vehicle, whose forces are the project's)
    _lighten(vehicle, mass_fraction)
    W = mass_fraction * vehicle.weight_N  # weight_N is cached from load
    r_bg = vehicle.r_bg_frd
    x, r = _profile(vehicle)
    hull_volume = float(np.trapezoid(math.pi * r ** 2, x))
    exp = hull_expected_floating(x, r, vehicle.displaced_volume_m3 / hull_volume, rho, g, W,
                                 z_g_up_m=-float(r_bg[2]))
    r_max = float(np.max(r))
    # measured equilibrium: Z = 0 and M = 0 at rest (depth of o, pitch), Newton with FD
    z, th = exp["axis_depth_m"], 0.0
    h = 1e-5
    for _ in range(30):
        Z, M = _static_wrench(vehicle, z, th)
        if abs(Z) < 1e-9 * W_full and abs(M) < 1e-9 * W_full:
            break
        Zz = (_static_wrench(vehicle, z + h, th)[0] - _static_wrench(vehicle, z - h, th)[0]) / (2 * h)
        Mz = (_static_wrench(vehicle, z + h, th)[1] - _static_wrench(vehicle, z - h, th)[1]) / (2 * h)
        Zt = (_static_wrench(vehicle, z, th + h)[0] - _static_wrench(vehicle, z, th - h)[0]) / (2 * h)
        Mt = (_static_wrench(vehicle, z, th + h)[1] - _static_wrench(vehicle, z, th - h)[1]) / (2 * h)
        dz, dth = np.linalg.solve([[Zz, Zt], [Mz, Mt]], [-Z, -M])
        z, th = z + float(dz), th + float(dth)
    e = 2e-3
    k_pitch = -(_static_wrench(vehicle, z, th + e)[1] - _static_wrench(vehicle, z, th - e)[1]) / (2 * e)
    k_heave = -(_static_wrench(vehicle, z + 1e-3, th)[0] - _static_wrench(vehicle, z - 1e-3, th)[0]) / 2e-3
    # fully in air: released at rest with the CB 1 m + a hull radius above the surface
    z0 = -(1.0 + r_max)
    vehicle.set_state_frd(z0, 0.0, np.zeros(6))
    n = max(1, int(round(fall_time_s / vehicle.dt)))
    ts, zs = [0.0], [z0]
    for _k in range(n):
        vehicle.step(1)
        s = vehicle.marine_state()
        ts.append(s.t)
        zs.append(float(s.position_ned_m[2]))
    coef = np.polyfit(np.array(ts), np.array(zs), 2)
    return SurfaceCheck(mass_fraction=mass_fraction, draft_m=z + r_max, draft_expected_m=exp["draft_m"],
                        pitch_stiffness_Nm_per_rad=k_pitch,
                        pitch_stiffness_expected_Nm_per_rad=exp["pitch_stiffness_Nm_per_rad"],
                        waterplane_term_Nm_per_rad=exp["waterplane_term_Nm_per_rad"],
                        heave_stiffness_N_per_m=k_heave,
                        heave_stiffness_expected_N_per_m=exp["heave_stiffness_N_per_m"],
                        equilibrium_pitch_rad=th, fall_acceleration_mps2=2.0 * float(coef[0]),
                        gravity_mps2=g)


@dataclass(frozen=True)
class WaveFollowing:
    """A neutral vehicle at rest in a uniform vertical flow w(t) = amplitude sin(omega t).

    ratio: amplitude of the vehicle's heave displacement over the water particle's (first
    harmonic over whole periods); t_s, vehicle_z_m, water_z_m: the traces (N,) (s, m down,
    displacements from the start); period_s, amplitude_mps, depth_m: the case.
    """

    ratio: float
    period_s: float
    amplitude_mps: float
    depth_m: float
    t_s: np.ndarray
    vehicle_z_m: np.ndarray
    water_z_m: np.ndarray


def wave_following(vehicle, period_s: float = 8.0, amplitude_mps: float = 0.3, depth_m: float = 5.0,
                   periods: int = 3, sample_s: float = 0.05) -> WaveFollowing:
    """Fly ``vehicle`` (neutrally buoyant, thrust off, plane at 0) through ``periods`` of a
    uniform vertical flow, the water velocity and acceleration set every ``sample_s``
    (a whole number of physics steps) through ``set_current`` and
    ``set_water_acceleration`` (both held over the sample).  The ratio compares the
    vehicle's heave displacement with the water particle's, U / omega (1 - cos omega t)."""
    if abs(vehicle.buoyancy_N - vehicle.weight_N) > 1e-9 * vehicle.weight_N:
        raise ValueError(f"wave_following needs a neutrally buoyant vehicle, got B - W = "
                         f"{vehicle.buoyancy_N - vehicle.weight_N:.4g} N (VehicleVariant(net_buoyancy_N=0))")
    n = whole_multiple(sample_s, vehicle.dt)
    if not n:  # None (not whole) or 0
        raise ValueError(f"sample_s = {sample_s} s is not a whole number of physics steps {vehicle.dt} s")
    om = 2.0 * math.pi / period_s
    vehicle.set_current(np.zeros(3))
    vehicle.set_water_acceleration(np.zeros(3))
    vehicle.reset_rest(depth_m=depth_m)
    # neutral: the run starts at the vehicle's own trim (no net weight); at rest in still water
    z0 = float(vehicle.marine_state().position_ned_m[2])
    N = int(round(periods * period_s / sample_s))
    ts = np.zeros(N + 1)
    zb = np.zeros(N + 1)
    zw = np.zeros(N + 1)
    for k in range(N):
        t = k * sample_s
        # water velocity at the sample, its acceleration at the middle of the interval (the
        # vehicle ramps the velocity at that rate: the particle's motion to second order)
        tm = t + 0.5 * sample_s
        vehicle.set_current(np.array([0.0, 0.0, amplitude_mps * math.sin(om * t)]))
        vehicle.set_water_acceleration(np.array([0.0, 0.0, amplitude_mps * om * math.cos(om * tm)]))
        vehicle.step(n)
        s = vehicle.marine_state()
        ts[k + 1] = s.t
        zb[k + 1] = float(s.position_ned_m[2]) - z0
        zw[k + 1] = amplitude_mps / om * (1.0 - math.cos(om * s.t))
    vehicle.set_current(np.zeros(3))
    vehicle.set_water_acceleration(np.zeros(3))
    # first harmonic (cos omega t) over whole periods
    c = np.cos(om * ts)
    sn = np.sin(om * ts)
    amp = lambda y: math.hypot(float(np.trapezoid(y * c, ts)), float(np.trapezoid(y * sn, ts)))  # noqa: E731
    return WaveFollowing(ratio=amp(zb) / amp(zw), period_s=period_s, amplitude_mps=amplitude_mps,
                         depth_m=depth_m, t_s=ts, vehicle_z_m=zb, water_z_m=zw)


@dataclass(frozen=True)
class PropulsionCheck:
    """Propeller open-water points and the speed hold on the vehicle.

    open_water: [{J, K_T, K_Q}] evaluated from the vehicle's propeller; trim_rpm at the
    nominal speed; speed_set_mps; speed_start_mps (the run starts this slow);
    speed_final_mps (mean of the last 5 s); speed_error_final: relative; t_s, speed_mps,
    rpm, thrust_N: traces.
    """

    open_water: list[dict[str, float]]
    trim_rpm: float
    speed_set_mps: float
    speed_start_mps: float
    speed_final_mps: float
    speed_error_final: float
    t_s: np.ndarray
    speed_mps: np.ndarray
    rpm: np.ndarray
    thrust_N: np.ndarray


def propulsion_check(vehicle, speed_mps: float, depth_m: float = 20.0, slow_fraction: float = 0.8,
                     duration_s: float = 40.0, sample_s: float = 0.1) -> PropulsionCheck:
    """The vehicle trimmed at ``speed_mps`` but started ``slow_fraction`` of it, speed hold
    on at the set point, plane at trim: the speed must come back.  Pass a neutrally buoyant
    vehicle (its trim plane angle and pitch do not change with speed, so the depth plane,
    left open loop, stays near its trim)."""
    prop = vehicle.propeller
    D = prop.params.diameter_m
    ow = []
    for J in np.linspace(0.0, 1.0, 11):
        n = 20.0
        u = J * n * D / (1.0 - prop.params.wake_fraction)
        ow.append({"J": float(J), "K_T": prop.thrust_N(n, u) / (prop.rho * n * n * D ** 4),
                   "K_Q": prop.torque_Nm(n, u) / (prop.rho * n * n * D ** 5)})
    vehicle.set_current(np.zeros(3))
    vehicle.reset(depth_m=depth_m, speed_mps=speed_mps)
    trim_rpm = vehicle.propeller_rpm
    s0 = vehicle.marine_state()
    nu = [slow_fraction * s0.u, 0.0, slow_fraction * s0.w, 0.0, 0.0, 0.0]
    vehicle.set_state_frd(depth_m, s0.theta, nu, delta_rad=s0.delta, thrust_N=s0.thrust_N)
    vehicle.set_plane_command(s0.delta_cmd)
    vehicle.set_speed_hold(True, set_point_mps=speed_mps)
    n = int(round(sample_s / vehicle.dt))
    N = int(round(duration_s / sample_s))
    ts, us, rpm, thr = (np.zeros(N + 1) for _ in range(4))
    s = vehicle.marine_state()
    ts[0], us[0], rpm[0], thr[0] = s.t, s.u, vehicle.propeller_rpm, s.thrust_N
    for k in range(N):
        vehicle.step(n)
        s = vehicle.marine_state()
        ts[k + 1], us[k + 1], rpm[k + 1], thr[k + 1] = s.t, s.u, vehicle.propeller_rpm, s.thrust_N
    last = ts >= ts[-1] - 5.0
    u_final = float(np.mean(us[last]))
    return PropulsionCheck(open_water=ow, trim_rpm=trim_rpm, speed_set_mps=speed_mps,
                           speed_start_mps=float(us[0]), speed_final_mps=u_final,
                           speed_error_final=(u_final - speed_mps) / speed_mps,
                           t_s=ts, speed_mps=us, rpm=rpm, thrust_N=thr)
