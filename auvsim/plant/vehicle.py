"""The MuJoCo AUV: model loading, variants, stepping, marine state.

Public API (ARCHITECTURE.md)::

    v = Vehicle(VehicleVariant(...))
    v.dt
    v.reset(depth_m=..., speed_mps=..., pitch_rad=None, delta_rad=None)   # None -> trim
    v.trim(speed_mps, depth_m) -> Trim
    v.set_plane_command(delta_rad); v.set_current(current_ned_mps)
    v.step(n)                       # raises VehicleDiverged(time_s, reason)
    v.marine_state() -> MarineState

Also: ``model``/``data`` (read-only use), ``physics()`` (context manager: direct MuJoCo calls
such as ``mj_forward`` or ``mjd_transitionFD`` include the project hydrodynamics only inside
it), ``reset_rest``/``set_state_frd`` (general initial states for tests), ``set_thrust``, and
named model quantities: ``mass_kg``, ``weight_N``, ``buoyancy_N``, ``displaced_volume_m3``,
``added_mass_frd``/``added_mass_mj``, ``rigid_mass_frd``, ``r_bg_frd``, ``hull_semi_axes_m``,
``plane_limit_rad``, ``plane_rate_limit_rad_s``, ``servo_timeconst_s``, ``thrust_limit_N``,
``ids`` (MuJoCo ids and addresses), ``variant``, ``hydro``.

The marine state is that of the body origin o = centre of buoyancy (CB): depth of the CB,
heave/surge velocity of the CB relative to the water in FRD axes, pitch rate in FRD.

Servo model (stern plane): the command ``delta_cmd`` is clamped to the plane limit
(actuator ctrlrange), rate limited, and low-pass filtered by MuJoCo (``<position
timeconst=...>``, filterexact: act' = (ctrl - act)/T).  The rate limit is enforced exactly
on the filtered setpoint ``act`` each physics step by clamping ``ctrl`` to
``act +- r dt / (1 - exp(-dt/T))``, so |d act/dt| <= r; a stiff, critically damped position
loop (kp, kv, armature in the MJCF) makes the hinge follow ``act``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from auvsim.plant import frames
from auvsim.plant.hydrodynamics import (FinParams, HydroParams, HydroTerms, ManeuveringParams, active,
                                  is_active, lumped_added_mass, native_stepper, register)
from auvsim.plant.hydrostatics import HullSections, surface_kernel
from auvsim.plant.state import MarineState, make_state
from auvsim.plant.propulsion import Propeller, PropulsionUnit, SpeedHold, speed_hold_gains
from auvsim.plant.trim import Trim, TrimProblem, solve_trim, write_state
from auvsim.plant.water_inertia import water_inertia_matrix
from auvsim.plant.vehicles import (DEFAULT_VEHICLE, HydroModel, HydroModelKind, VehicleFileError,
                             load_hydro_model, vehicle_dir)
from mpc.schema import ConfigError, rule, validate

__all__ = ["Vehicle", "VehicleVariant", "VehicleDiverged", "TimestepError", "MarineState", "Trim",
           "DEFAULT_SCENE", "MAX_TIMESTEP_S", "PLANE_HINGE"]

#: The default vehicle's scene (models/<DEFAULT_VEHICLE>/scene.xml).
DEFAULT_SCENE: Path = vehicle_dir(DEFAULT_VEHICLE) / "scene.xml"

_BODY = "auv"
_HULL = "hull"
#: Name of the stern-plane hinge joint in the vehicles' MJCF (models/<name>/model.xml).
PLANE_HINGE = "stern_plane"
_PLANE_BODY = "stern_plane"
_SERVO = "stern_plane_servo"
_THRUSTER = "thruster"

# Integrators verified with the in-mass-matrix added-mass scheme (tests/test_physics.py).
_INTEGRATORS = (int(mujoco.mjtIntegrator.mjINT_IMPLICIT), int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST),
                int(mujoco.mjtIntegrator.mjINT_EULER))

_INTEGRATOR_NAMES = {"Euler": mujoco.mjtIntegrator.mjINT_EULER,
                     "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                     "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT}

# Largest physics step allowed, for every scene and variant: Euler diverges from ~0.012 s (the
# servo position loop, omega_n ~ 70 rad/s, even at rest; models/auv_ellipsoid/README.md).
MAX_TIMESTEP_S = 0.01
_MAX_TIMESTEP_S = MAX_TIMESTEP_S

# Divergence thresholds ("absurd" states), SI.
_MAX_SPEED_MPS = 50.0
_MAX_RATE_RADPS = 50.0
_MAX_ALTITUDE_M = 2.0   # CB more than this above the surface: the vehicle has left the water
_MAX_DEPTH_M = 1.0e4
# Stern-plane hinge: a rate or an angle no servo of these vehicles can reach (the rate limit is
# ~1 rad/s, the plane limits below 0.6 rad) means the hinge loop diverged.
_MAX_HINGE_RATE_RADPS = 20.0
_MAX_HINGE_ANGLE_RAD = 1.5


class TimestepError(ValueError):
    """A scene (or variant) asks for a physics step above ``MAX_TIMESTEP_S``; the message
    names the file."""


class VehicleDiverged(RuntimeError):
    """The simulation diverged; ``time_s`` (s) and ``reason`` say when and why."""

    def __init__(self, time_s: float, reason: str) -> None:
        super().__init__(f"vehicle diverged at t = {time_s:.4f} s: {reason}")
        self.time_s = float(time_s)
        self.reason = reason


class VehicleVariantError(ConfigError, TypeError):
    """A bad :class:`VehicleVariant` value (``VehicleVariant: key: expected ..., got ...``).

    A ``ValueError`` like every configuration error, and a ``TypeError`` as the variant's
    type errors always were, so callers that catch either keep working."""


@dataclass(frozen=True)
class VehicleVariant:
    """Changes applied to the loaded model (via ``mujoco.MjSpec``); ``None`` keeps the model's.

    net_buoyancy_N: B - W in N (+ light, - heavy); the displaced volume is set to match.
    zgb_m: vertical distance CB -> whole-vehicle CG in m, FRD (z_G - z_B, + CG below CB).
    added_mass_scale: factor on every fluid geom's virtual mass/inertia (MuJoCo's velocity
        terms and the project's acceleration term alike), >= 0.
    drag_scale: factor on blunt, slender and angular drag coefficients of all fluid geoms and
        on the medium viscosity (MuJoCo's linear drag), >= 0.
    lift_scale: factor on Kutta (and Magnus) lift coefficients of all fluid geoms, >= 0.
    plane_effectiveness: extra factor on the stern plane's Kutta lift coefficient, >= 0.
    servo_timeconst_s: stern-plane servo first-order lag time constant, s, > 0.
    servo_rate_limit_rad_s: stern-plane rate limit, rad/s, > 0.
    timestep_s: physics step, s, in (0, 0.01] (stability of the explicit servo and drag terms).
    gravity_mps2: gravity magnitude, m/s^2, >= 0 (0 with drag_scale = lift_scale = 0 gives the
        ideal-fluid Kirchhoff test case; buoyancy scales with it).
    integrator: "Euler" (the scene's default), "implicitfast" or "implicit"; see
        models/auv_ellipsoid/README.md for why Euler is the default.
    mass_scale: factor on every body's mass and inertia (CG positions kept; with the MJCF's
        net buoyancy kept, the displaced volume follows), > 0.
    inertia_scale: factor on every body's rotational inertia, > 0.
    xg_m: longitudinal distance CB -> whole-vehicle CG in m, FRD (+ CG ahead of the CB),
        within +-0.5 m (moves the hull's inertial x, as zgb_m its z).
    plane_x_m: x of the stern-plane hinge in body axes (m, + forward; the MJCF body position);
        a manoeuvring model's hinged fin moves with it.
    coefficients: overrides of the vehicle's hydro.toml values by dotted key, e.g.
        (("damping.Zuw", -20.0), ("added_mass.Zwdot", -40.0), ("fin.stern_plane.lift_gain", 9.0),
        ("hull.cross_flow_drag_coefficient", 1.2)); SI, the file's units.
    The scale factors act on the manoeuvring model's terms as well: added_mass_scale on M_A;
    drag_scale on drag-type derivatives (any |.| factor, or no surge factor), the hull strips
    and fin profile drag; lift_scale on lift-type derivatives (u times a cross velocity) and
    every fin's lift; plane_effectiveness on hinged fins' lift.
    """

    net_buoyancy_N: float | None = None
    zgb_m: float | None = field(default=None, metadata=rule(-0.5, 0.5))
    added_mass_scale: float = field(default=1.0, metadata=rule(0.0))
    drag_scale: float = field(default=1.0, metadata=rule(0.0))
    lift_scale: float = field(default=1.0, metadata=rule(0.0))
    plane_effectiveness: float = field(default=1.0, metadata=rule(0.0))
    servo_timeconst_s: float | None = field(default=None, metadata=rule(0.0, lo_open=True))
    servo_rate_limit_rad_s: float | None = field(default=None, metadata=rule(0.0, lo_open=True))
    #: (0, MAX_TIMESTEP_S]: the servo position loop, omega_n ~ 70 rad/s, diverges beyond ~0.012 s
    #: (models/auv_ellipsoid/README.md).
    timestep_s: float | None = field(default=None, metadata=rule(0.0, _MAX_TIMESTEP_S, lo_open=True))
    gravity_mps2: float | None = field(default=None, metadata=rule(0.0))
    integrator: str | None = field(default=None, metadata=rule(choices=sorted(_INTEGRATOR_NAMES)))
    mass_scale: float = field(default=1.0, metadata=rule(0.0, lo_open=True))
    inertia_scale: float = field(default=1.0, metadata=rule(0.0, lo_open=True))
    xg_m: float | None = field(default=None, metadata=rule(-0.5, 0.5))
    plane_x_m: float | None = None
    coefficients: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        validate(self, "VehicleVariant", VehicleVariantError)


def _finite(name: str, val: float) -> float:
    try:
        f = float(val)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a real number, got {val!r}") from exc
    if not math.isfinite(f):
        raise ValueError(f"{name} must be finite, got {val}")
    return f


def _edit_options(spec: mujoco.MjSpec, var: VehicleVariant) -> None:
    """Timestep, integrator, gravity; the medium viscosity times ``drag_scale`` (MuJoCo's
    linear (Stokes) drag coefficient is the viscosity: part of "drag")."""
    if var.timestep_s is not None:
        spec.option.timestep = var.timestep_s
    if var.integrator is not None:
        spec.option.integrator = int(_INTEGRATOR_NAMES[var.integrator])
    if var.gravity_mps2 is not None:
        spec.option.gravity = [0.0, 0.0, -var.gravity_mps2]
    spec.option.viscosity = spec.option.viscosity * var.drag_scale


def _edit_numerics(spec: mujoco.MjSpec, var: VehicleVariant, scene: Path) -> None:
    """The scene's ``net_buoyancy`` (N) and ``plane_rate_limit`` (rad/s) numerics, both
    required, set from the variant."""
    numerics = {n.name: n for n in spec.numerics}
    for needed in ("net_buoyancy", "plane_rate_limit"):
        if needed not in numerics:
            raise ValueError(f"{scene}: missing <numeric name='{needed}'>")
    if var.net_buoyancy_N is not None:
        numerics["net_buoyancy"].data = [var.net_buoyancy_N]
    if var.servo_rate_limit_rad_s is not None:
        numerics["plane_rate_limit"].data = [var.servo_rate_limit_rad_s]


def _scale_fluid_coefficients(spec: mujoco.MjSpec, var: VehicleVariant) -> None:
    """Every fluid geom's blunt, slender and angular drag coefficients times ``drag_scale``,
    its Kutta and Magnus lift times ``lift_scale``, the stern plane's Kutta lift times
    ``plane_effectiveness`` as well."""
    plane_geoms = {g.name for g in spec.body(_PLANE_BODY).geoms}
    for g in spec.geoms:
        if g.fluid_ellipsoid == 0.0:
            continue
        c = np.array(g.fluid_coefs, dtype=float)
        c[0:3] *= var.drag_scale
        c[3:5] *= var.lift_scale
        if g.name in plane_geoms:
            c[3] *= var.plane_effectiveness
        g.fluid_coefs = c.tolist()


def _edit_servo(spec: mujoco.MjSpec, var: VehicleVariant) -> None:
    """The stern-plane servo's time constant (its first dynamics parameter), s."""
    if var.servo_timeconst_s is not None:
        act = spec.actuator(_SERVO)
        prm = list(act.dynprm)
        prm[0] = var.servo_timeconst_s
        act.dynprm = prm


def _scale_masses(spec: mujoco.MjSpec, var: VehicleVariant) -> None:
    """Every body's mass times ``mass_scale``, its inertia times ``mass_scale * inertia_scale``."""
    if var.mass_scale == 1.0 and var.inertia_scale == 1.0:
        return
    for b in spec.bodies:
        if b.name == "world":
            continue
        b.mass = b.mass * var.mass_scale
        b.inertia = [x * var.mass_scale * var.inertia_scale for x in b.inertia]


def _move_plane(spec: mujoco.MjSpec, var: VehicleVariant) -> None:
    """The stern-plane body (its hinge) at body x = ``plane_x_m``."""
    if var.plane_x_m is not None:
        pb = spec.body(_PLANE_BODY)
        pos = list(pb.pos)
        pos[0] = var.plane_x_m
        pb.pos = pos


def _place_cg_axis(spec: mujoco.MjSpec, axis: int, target: float) -> None:
    """Move the hull's inertial position along MuJoCo body ``axis`` so that the whole
    vehicle's CG is at ``target`` (m, relative to the CB), the other bodies' mass kept where
    it is: (m_hull + m_rest) target = m_hull x_hull + sum m_b x_b."""
    m0 = spec.compile()
    b_hull = m0.body(_BODY).id
    d0 = mujoco.MjData(m0)
    mujoco.mj_kinematics(m0, d0)
    mujoco.mj_comPos(m0, d0)
    sub = [b for b in range(m0.nbody) if int(m0.body_rootid[b]) == b_hull and b != b_hull]
    m_rest = sum(float(m0.body_mass[b]) for b in sub)
    c_rest = sum(float(m0.body_mass[b]) * (d0.xipos[b][axis] - d0.xpos[b_hull][axis]) for b in sub)
    m_hull = float(m0.body_mass[b_hull])
    hb = spec.body(_BODY)
    ipos = list(hb.ipos)
    ipos[axis] = ((m_hull + m_rest) * target - c_rest) / m_hull
    hb.ipos = ipos


def _place_cg(spec: mujoco.MjSpec, var: VehicleVariant) -> None:
    """Whole-vehicle CG (MuJoCo body axes, relative to the CB): x = xg_m, z = -zgb_m."""
    for axis, target in ((0, var.xg_m), (2, None if var.zgb_m is None else -var.zgb_m)):
        if target is not None:
            _place_cg_axis(spec, axis, target)


def _check_timestep(m: mujoco.MjModel, scene: Path) -> None:
    if not (0.0 < float(m.opt.timestep) <= MAX_TIMESTEP_S):
        raise TimestepError(f"{scene}: option timestep = {m.opt.timestep} s is outside (0, {MAX_TIMESTEP_S}] s "
                            "(the servo position loop diverges beyond ~0.012 s under Euler)")


def _scale_added_mass(m: mujoco.MjModel, var: VehicleVariant) -> None:
    """Every fluid geom's virtual mass and inertia times ``added_mass_scale``: MjSpec has no
    virtual-mass attribute (MuJoCo derives it from the shape at compile time), so the
    compiled values are scaled, used by both MuJoCo and HydroTerms."""
    if var.added_mass_scale == 1.0:
        return
    for g in range(m.ngeom):
        if m.geom_fluid[g, 0] != 0.0:
            m.geom_fluid[g, 6:12] *= var.added_mass_scale


def _build_model(scene: Path, var: VehicleVariant) -> mujoco.MjModel:
    """Load ``scene`` with MjSpec, apply ``var`` and compile."""
    spec = mujoco.MjSpec.from_file(str(scene))
    _edit_options(spec, var)
    _edit_numerics(spec, var, scene)
    _scale_fluid_coefficients(spec, var)
    _edit_servo(spec, var)
    _scale_masses(spec, var)
    _move_plane(spec, var)
    _place_cg(spec, var)
    m = spec.compile()
    _check_timestep(m, scene)
    _scale_added_mass(m, var)
    return m


def _split_step(kernel: Callable[[mujoco.MjModel, mujoco.MjData], None],
                ) -> Callable[[mujoco.MjModel, mujoco.MjData], None]:
    """One ``mj_step`` with the Python hydro ``kernel``: mj_step1 (position, velocity, passive)
    + the kernel + mj_step2 (actuation, acceleration, integration), exactly where the passive
    callback would run it, without the cost of a C -> Python callback per step."""
    s1, s2 = mujoco.mj_step1, mujoco.mj_step2

    def step(m: mujoco.MjModel, d: mujoco.MjData) -> None:
        s1(m, d)
        kernel(m, d)
        s2(m, d)

    return step


class Vehicle:
    """The simulated AUV (MuJoCo model + project hydrodynamics).  See module docstring."""

    @classmethod
    def load(cls, name: str, variant: VehicleVariant | None = None, native: bool = True) -> "Vehicle":
        """The shipped vehicle ``name`` (folder ``models/<name>/``: scene.xml, hydro.toml),
        with ``variant`` applied; ``VehicleFileError`` names the known vehicles if absent."""
        return cls(variant, scene=vehicle_dir(name) / "scene.xml", native=native)

    def __init__(self, variant: VehicleVariant | None = None, scene: str | Path | None = None,
                 native: bool = True) -> None:
        """Load ``scene`` (default: the default vehicle's, ``models/<DEFAULT_VEHICLE>``), apply
        ``variant``.  The hydrodynamics model comes from ``hydro.toml`` beside the scene
        (a scene without one uses MuJoCo's ellipsoid fluid model of its MJCF).  ``native``:
        step with the compiled batch stepper when available (same arithmetic as the Python
        kernel, bit-identical results; see auvsim.plant.hydrodynamics), else the Python kernel."""
        self._variant = variant if variant is not None else VehicleVariant()
        if not isinstance(self._variant, VehicleVariant):
            raise TypeError(f"variant must be a VehicleVariant, got {type(variant).__name__}")
        self._scene = Path(scene) if scene is not None else DEFAULT_SCENE
        if not self._scene.is_file():
            raise FileNotFoundError(f"scene file not found: {self._scene}")
        self._hydro_model = self._read_hydro_model()
        self._maneuvering = (self._hydro_model is not None
                             and self._hydro_model.kind is HydroModelKind.MANEUVERING)
        self._name = self._scene.parent.name
        m = _build_model(self._scene, self._variant)
        self._check_model(m)
        self._m = m
        self._d = mujoco.MjData(m)
        self._bind_names()
        self._init_servo()
        self._init_mass()
        self._init_hydro()
        self._init_state()
        self._init_propulsion()
        self._init_water_inertia()
        self._native = (native_stepper(self._hydro, self._d, self._servo, self._servo_act, self._band)
                        if native else None)
        self.reset_rest(depth_m=10.0)

    def _read_hydro_model(self) -> HydroModel | None:
        """The ``hydro.toml`` beside the scene with the variant's coefficient overrides (None
        without one: then the variant may override nothing)."""
        hydro_file = self._scene.parent / "hydro.toml"
        if not hydro_file.is_file():
            if self._variant.coefficients:
                raise VehicleFileError(f"{hydro_file}: not found, but VehicleVariant.coefficients overrides it")
            return None
        return load_hydro_model(hydro_file, dict(self._variant.coefficients))

    def _check_model(self, m: mujoco.MjModel) -> None:
        """A manoeuvring vehicle leaves MuJoCo's fluid model off (no fluid geoms, viscosity 0:
        its forces would count twice); the integrator is one verified with the added-mass
        scheme."""
        if self._maneuvering:
            fluid = [m.geom(g).name or str(g) for g in range(m.ngeom) if m.geom_fluid[g, 0] != 0.0]
            if m.opt.viscosity != 0.0:
                raise VehicleFileError(f"{self._scene}: option viscosity must be 0 for a 'maneuvering' "
                                       "vehicle (MuJoCo would add its inertia-box Stokes drag)")
            if fluid:
                raise VehicleFileError(f"{self._scene}: geoms {fluid} use MuJoCo's fluid model, but "
                                       f"{self._scene.parent / 'hydro.toml'} selects 'maneuvering' "
                                       "(forces would count twice)")
        if m.opt.integrator not in _INTEGRATORS:
            raise ValueError(f"{self._scene}: integrator {mujoco.mjtIntegrator(m.opt.integrator).name} "
                             "is not verified with the added-mass scheme; use implicit, "
                             "implicitfast or Euler")

    def _bind_names(self) -> None:
        """Ids of the named MJCF elements, and the state read through MuJoCo's named views of
        the MjData buffers (which never move): the vehicle body's free joint and the hinge."""
        m, d = self._m, self._d
        self._body = m.body(_BODY).id
        self._hull = m.geom(_HULL).id
        self._free_joint = int(m.body_jntadr[self._body])  # the vehicle body's own (free) joint
        free = d.joint(self._free_joint)
        hinge = d.joint(PLANE_HINGE)
        self._servo = m.actuator(_SERVO).id
        self._thruster = m.actuator(_THRUSTER).id
        self._servo_act = int(m.actuator_actadr[self._servo])
        # addresses for the trim problem, the compiled stepper and ``ids``
        self._qadr, self._vadr = int(m.jnt_qposadr[free.id]), int(m.jnt_dofadr[free.id])
        self._hinge_q, self._hinge_v = int(m.jnt_qposadr[hinge.id]), int(m.jnt_dofadr[hinge.id])
        # (7,) [position (MuJoCo world), quaternion wxyz], (6,) [world velocity, body rates]
        self._free_qpos: memoryview[float] = memoryview(free.qpos)
        self._free_qvel: memoryview[float] = memoryview(free.qvel)
        self._hinge_qpos: memoryview[float] = memoryview(hinge.qpos)
        self._hinge_qvel: memoryview[float] = memoryview(hinge.qvel)
        for view, buf in ((free.qpos, d.qpos), (free.qvel, d.qvel), (hinge.qpos, d.qpos), (hinge.qvel, d.qvel)):
            if not np.shares_memory(view, buf):  # pragma: no cover - the bindings' contract
                raise RuntimeError("named joint binding is not a view of MjData")

    def _init_servo(self) -> None:
        """The stern-plane servo: a first-order filtered position actuator, its range, rate
        limit and the band of the rate limiter (module docstring)."""
        m = self._m
        if self._servo_act < 0 or int(m.actuator_dyntype[self._servo]) not in (
                int(mujoco.mjtDyn.mjDYN_FILTEREXACT), int(mujoco.mjtDyn.mjDYN_FILTER)):
            raise ValueError(f"{_SERVO} must be a <position timeconst=...> actuator")
        self._tau = float(m.actuator_dynprm[self._servo, 0])
        self._rate = float(m.numeric("plane_rate_limit").data[0])
        lo, hi = (float(x) for x in m.actuator_ctrlrange[self._servo])
        self._plane_lo, self._plane_hi = lo, hi
        self._thrust_max = float(m.actuator_ctrlrange[self._thruster, 1])
        # Rate limit as a band around the filtered setpoint (see module doc): per step the act
        # moves by (ctrl - act)(1 - exp(-dt/T)) under filterexact, (ctrl - act) dt/T under filter.
        dt = float(m.opt.timestep)
        if int(m.actuator_dyntype[self._servo]) == int(mujoco.mjtDyn.mjDYN_FILTEREXACT):
            self._band = self._rate * dt / (1.0 - math.exp(-dt / self._tau))
        else:
            self._band = self._rate * self._tau

    def _init_mass(self) -> None:
        """Mass, gravity, water density and displaced volume V = (m g + (B - W)) / (rho g)
        (from the model's numbers); the hull's semi-axes."""
        m = self._m
        sub = [b for b in range(m.nbody) if int(m.body_rootid[b]) == self._body]
        self._mass = float(sum(m.body_mass[b] for b in sub))
        self._g0 = float(np.linalg.norm(m.opt.gravity))
        rho = float(m.opt.density)
        if rho <= 0.0:
            raise ValueError(f"{self._scene}: option density must be > 0")
        self._rho = rho
        net = float(m.numeric("net_buoyancy").data[0])
        g_ref = self._g0 if self._g0 > 0.0 else 9.81
        self._volume = (self._mass * g_ref + net) / (rho * g_ref)
        if self._volume <= 0.0:
            raise ValueError(f"net buoyancy {net} N gives a non-positive displaced volume")
        size = m.geom_size[self._hull]
        self._semi_axes = (float(size[0]), float(size[1]), float(size[2]))

    def _init_hydro(self) -> None:
        """The project's hydrodynamics (auvsim.plant.hydrodynamics): M_A (the manoeuvring
        model's, or lumped from MuJoCo's fluid geoms), the hull sections of the free surface,
        the kernel registered for this model."""
        m, hm, rho = self._m, self._hydro_model, self._rho
        if self._maneuvering:
            assert hm is not None and hm.added_mass_frd is not None  # a maneuvering model has M_A
            self._M_A_B = frames.mat6_mj_to_frd(hm.added_mass_frd * self._variant.added_mass_scale)
            mparams: ManeuveringParams | None = self._maneuvering_params(m, hm, rho)
            # MuJoCo's own fluid model off: with density > 0 it applies its inertia-box drag
            # to every body (geoms without fluidshape); the scene's density is the water's.
            m.opt.density = 0.0
        else:
            self._M_A_B = lumped_added_mass(m, self._body)
            mparams = None
        # the free surface integrates the hull profile of hydro.toml
        self._sections: HullSections | None = None if hm is None else HullSections(
            tuple(float(x) for x in hm.hull.stations_x_m), tuple(float(r) for r in hm.hull.radii_m),
            tuple(float(w) for w in hm.hull.widths_m))
        size = m.geom_size[self._hull]
        self._hydro_params = HydroParams(M_A=self._M_A_B, volume_m3=self._volume,
                                         hull_radius_m=float(max(size[1], size[2])), body_id=self._body,
                                         maneuvering=mparams,
                                         density_kg_m3=rho if self._maneuvering else None,
                                         sections=self._sections)
        self._hydro = HydroTerms(m, self._hydro_params)
        register(self._hydro)
        self._kernel = self._hydro.kernel(self._d)
        self._split_step = _split_step(self._kernel)

    def _init_state(self) -> None:
        """The trim problem, the held inputs and the cached buffer views."""
        self._trim_problem = TrimProblem(
            body_qpos_adr=self._qadr, body_dof_adr=self._vadr, hinge_qpos_adr=self._hinge_q,
            hinge_dof_adr=self._hinge_v, servo_actuator=self._servo,
            servo_act_adr=self._servo_act, thruster_actuator=self._thruster,
            thrust_max_N=self._thrust_max)
        self._trims: dict[tuple[float, float], Trim] = {}
        self._cmd = 0.0
        self._current_ned = np.zeros(3)
        self._current_tuple = (0.0, 0.0, 0.0)
        self._current_tuple_mj = (0.0, 0.0, 0.0)
        self._badqacc = 0
        self._reset_depth = 10.0
        # cached views (the MjData buffers never move)
        self._ctrl: memoryview[float] = memoryview(self._d.ctrl)
        self._actv: memoryview[float] = memoryview(self._d.act)
        self._qpos = self._d.qpos
        self._qvel = self._d.qvel

    def _init_propulsion(self) -> None:
        """Propulsion (auvsim/plant/propulsion.py): propeller + motor + speed hold, advanced
        once per step(n) call; its hull force and roll moment enter through the kernel's
        propulsion hook, the MJCF thruster's ctrl stays 0 while the propeller flies."""
        hm = self._hydro_model
        pp = hm.propulsion if hm is not None else None
        self._prop_unit = PropulsionUnit(Propeller(pp, self._rho)) if pp is not None else None
        self._prop_on = False  # False: the thruster ctrl is a direct force (set_thrust)
        self._hold_armed = False  # the speed hold stays on across resets
        self._speed_hold_bw = pp.speed_hold_bandwidth_rad_s if pp is not None else 1.0
        self._thrust_trim = 0.0
        self._reset_speed = 0.0

    def _init_water_inertia(self) -> None:
        """Water-motion inertia (auvsim/plant/water_inertia.py): (6, 3) map of the water's
        acceleration (body axes) to the Froude-Krylov + added-mass wrench, FRD at o."""
        self._wi_K = water_inertia_matrix(frames.mat6_mj_to_frd(self._M_A_B), self._rho, self._volume)
        self._a_water_ned = np.zeros(3)
        self._wi_active = False
        self._wind_ramp: tuple[float, float, float] | None = None
        self._surface = surface_kernel(self._sections) if self._sections is not None else None

    def _maneuvering_params(self, m: mujoco.MjModel, hm: HydroModel, rho: float) -> ManeuveringParams:
        """Kernel constants of the manoeuvring model with the variant's scale factors:
        ``drag_scale`` on drag-type terms (any |.| factor, or no surge factor), hull strips
        and fin profile drag; ``lift_scale`` on lift-type terms (u times a cross velocity)
        and every fin's lift; ``plane_effectiveness`` on hinged fins' lift."""
        var = self._variant
        terms = []
        for comp, i, j, val in hm.damping_terms:
            lift = 0 not in (i, j) and 1 in (i, j) and i != j and i < 7 and j < 7
            terms.append((comp, i, j, val * (var.lift_scale if lift else var.drag_scale)))
        xs, cs = hm.cross_flow_strips(rho)
        fins = []
        x_shift = 0.0
        if var.plane_x_m is not None:  # the MJCF's hinge moved by the variant: its fin with it
            x_shift = var.plane_x_m - float(mujoco.MjSpec.from_file(str(self._scene)).body(_PLANE_BODY).pos[0])
        for f in hm.fins:
            adr = -1
            gain = var.lift_scale
            if f.hinge:
                try:
                    jid = m.joint(f.hinge).id
                except KeyError as exc:
                    raise VehicleFileError(f"{hm.source}: fin {f.name!r} names hinge {f.hinge!r}, "
                                           f"which is not a joint of {self._scene}") from exc
                adr = int(m.jnt_qposadr[jid])
                gain *= var.plane_effectiveness
            fins.append(FinParams(x_m=f.x_m + (x_shift if f.hinge else 0.0), y_m=f.y_m, z_m=f.z_m,
                                  vertical=f.orientation == "vertical",
                                  half_rho_S_kg_per_m=f.half_rho_S_kg_per_m * gain,
                                  lift_slope_per_rad=f.lift_slope_per_rad, stall_rad=f.stall_rad,
                                  induced_drag_factor=f.induced_drag_factor,
                                  drag_coefficient=f.drag_coefficient * var.drag_scale / gain
                                  if gain > 0.0 else 0.0,
                                  hinge_qpos_adr=adr, hinge_gain=1.0))
        assert hm.added_mass_frd is not None  # a maneuvering model has M_A
        return ManeuveringParams(M_A_frd=hm.added_mass_frd * var.added_mass_scale,
                                 terms=tuple(terms), stations_x_m=xs,
                                 stations_c_kg_per_m2=tuple(c * var.drag_scale for c in cs),
                                 fins=tuple(fins))

    # -- read-only access --------------------------------------------------------------------
    @property
    def name(self) -> str:
        """The vehicle's name (its folder under models/)."""
        return self._name

    @property
    def scene_path(self) -> Path:
        """The scene file the vehicle was loaded from."""
        return self._scene

    @property
    def hydro_model(self) -> HydroModel | None:
        """The vehicle's hydrodynamics as read from its ``hydro.toml`` (kind, M_A, damping
        derivatives, hull profile, fins, every coefficient with unit and source); None for a
        scene without one (MuJoCo's ellipsoid model from the MJCF)."""
        return self._hydro_model

    @property
    def hydro_kind(self) -> HydroModelKind:
        """Which hydrodynamics model the vehicle uses."""
        return HydroModelKind.MANEUVERING if self._maneuvering else HydroModelKind.ELLIPSOID

    @property
    def model(self) -> mujoco.MjModel:
        """The compiled MuJoCo model (treat as read-only; edits bypass the variant checks)."""
        return self._m

    @property
    def data(self) -> mujoco.MjData:
        """The MuJoCo data.  Note ``data.M`` after a step includes the added mass."""
        return self._d

    @property
    def variant(self) -> VehicleVariant:
        return self._variant

    @property
    def dt(self) -> float:
        """Physics step, s."""
        return float(self._m.opt.timestep)

    @property
    def native(self) -> bool:
        """True when ``step`` uses the compiled batch stepper."""
        return self._native is not None

    @property
    def hydro(self) -> HydroTerms:
        """The project hydrodynamic terms (added-mass acceleration term, buoyancy)."""
        return self._hydro

    @property
    def mass_kg(self) -> float:
        """Total rigid-body mass of the vehicle (hull + stern plane), kg."""
        return self._mass

    @property
    def weight_N(self) -> float:
        return self._mass * float(np.linalg.norm(self._m.opt.gravity))

    @property
    def displaced_volume_m3(self) -> float:
        """Displaced volume when fully submerged, m^3."""
        return self._volume

    @property
    def buoyancy_N(self) -> float:
        """Buoyancy when fully submerged, N (rho g V)."""
        return self._rho * float(np.linalg.norm(self._m.opt.gravity)) * self._volume

    @property
    def hull_semi_axes_m(self) -> tuple[float, float, float]:
        """Hull ellipsoid semi-axes (a along x, b, c), m."""
        return self._semi_axes

    @property
    def added_mass_frd(self) -> np.ndarray:
        """Lumped added-mass matrix M_A (6, 6) about the CB in FRD axes (Fossen's M_A,
        positive definite: X_udot = -M_A[0, 0], Z_wdot = -M_A[2, 2], M_qdot = -M_A[4, 4],
        Z_qdot = -M_A[2, 4], M_wdot = -M_A[4, 2]).  kg, kg m, kg m^2."""
        return frames.mat6_mj_to_frd(self._M_A_B)

    @property
    def added_mass_mj(self) -> np.ndarray:
        """Same as ``added_mass_frd`` in MuJoCo body axes (x fwd, y port, z up)."""
        return self._M_A_B.copy()

    def _reference_data(self) -> mujoco.MjData:
        """Scratch data at the reference pose: ``qpos0`` with the CB at the origin, level,
        heading north, positions and CoM computed."""
        d = mujoco.MjData(self._m)
        d.qpos[:] = self._m.qpos0
        free = d.joint(self._free_joint)
        free.qpos[:3] = 0.0
        free.qpos[3:] = (1.0, 0.0, 0.0, 0.0)
        mujoco.mj_kinematics(self._m, d)
        mujoco.mj_comPos(self._m, d)
        return d

    @property
    def rigid_mass_frd(self) -> np.ndarray:
        """Rigid-body mass matrix M_RB (6, 6) about the CB in FRD axes with the stern plane held
        at delta = 0 (Fossen 2021 eq. 3.44 with r_bg below), kg, kg m, kg m^2."""
        d = self._reference_data()
        mujoco.mj_crb(self._m, d)
        Mf = np.zeros((self._m.nv, self._m.nv))
        mujoco.mj_fullM(self._m, d, Mf)
        v = self._vadr
        return frames.mat6_mj_to_frd(Mf[v:v + 6, v:v + 6])

    @property
    def r_bg_frd(self) -> np.ndarray:
        """Whole-vehicle CG relative to the CB (3,), FRD, m, plane at delta = 0."""
        d = self._reference_data()
        return frames.vec_mj_to_ned(d.subtree_com[self._body] - d.xpos[self._body])

    @property
    def plane_limit_rad(self) -> tuple[float, float]:
        """Stern-plane command range (rad)."""
        return (self._plane_lo, self._plane_hi)

    @property
    def plane_rate_limit_rad_s(self) -> float:
        return self._rate

    @property
    def servo_timeconst_s(self) -> float:
        return self._tau

    @property
    def thrust_limit_N(self) -> float:
        return self._thrust_max

    @property
    def ids(self) -> dict[str, int]:
        """MuJoCo ids/addresses: body, hull geom, free-joint qpos/dof, hinge qpos/dof, servo
        and thruster actuators, servo act address."""
        return {"body": self._body, "hull_geom": self._hull, "free_qpos": self._qadr,
                "free_dof": self._vadr, "hinge_qpos": self._hinge_q, "hinge_dof": self._hinge_v,
                "servo_actuator": self._servo, "thruster_actuator": self._thruster,
                "servo_act": self._servo_act}

    # -- setup -------------------------------------------------------------------------------
    def trim(self, speed_mps: float, depth_m: float) -> Trim:
        """Thrust, plane angle and pitch for steady level flight (cached per speed and depth)."""
        key = (_finite("speed_mps", speed_mps), _finite("depth_m", depth_m))
        t = self._trims.get(key)
        if t is None:
            # trim is for still water with the thruster force as the unknown: the propulsion
            # and water-inertia hooks are held at zero while it solves
            ext = self._hydro.ext.copy()
            self._hydro.ext[:] = 0.0
            try:
                with active():
                    t = solve_trim(self._m, self._trim_problem, key[0], key[1])
            finally:
                self._hydro.ext[:] = ext
            self._trims[key] = t
        return t

    def reset(self, depth_m: float, speed_mps: float, pitch_rad: float | None = None,
              delta_rad: float | None = None) -> None:
        """Start level, straight flight at ``depth_m`` (m, CB, + down) and ``speed_mps`` (m/s
        through the water), thrust trimmed for that speed.

        delta_rad None: plane angle, servo setpoint and pitch from ``trim`` (pitch_rad, when
        given, overrides the pitch).  delta_rad given: plane angle and command set to it,
        pitch = pitch_rad or 0.  The velocity is horizontal at ``speed_mps`` relative to the
        current set by ``set_current``.
        """
        depth = _finite("depth_m", depth_m)
        speed = _finite("speed_mps", speed_mps)
        if depth < 0.0:
            raise ValueError(f"depth_m must be >= 0, got {depth}")
        if speed < 0.0:
            raise ValueError(f"speed_mps must be >= 0, got {speed}")
        tr = self.trim(speed, depth)
        if delta_rad is None:
            delta, cmd = tr.delta_rad, tr.delta_cmd_rad
            theta = tr.pitch_rad if pitch_rad is None else _finite("pitch_rad", pitch_rad)
        else:
            delta = cmd = self._check_plane("delta_rad", delta_rad)
            theta = 0.0 if pitch_rad is None else _finite("pitch_rad", pitch_rad)
        hold = self._prop_unit is not None and (self._prop_unit.hold is not None or self._hold_armed)
        self._hydro.set_propulsion(0.0, 0.0)
        self._set_state(depth, theta, delta, cmd, tr.thrust_N,
                        np.array([speed, 0.0, 0.0]) + self._current_ned, np.zeros(3))
        self._thrust_trim = tr.thrust_N
        self._reset_speed, self._reset_depth = speed, depth
        if self._prop_unit is not None:
            # the propeller at the rpm that gives the trim thrust (the MJCF thruster off)
            self._engage_propeller(tr.thrust_N, speed)
            if hold:
                self.set_speed_hold(True, self._speed_hold_bw, speed)

    def reset_rest(self, depth_m: float, pitch_rad: float = 0.0, delta_rad: float = 0.0) -> None:
        """Start at rest relative to the water at ``depth_m`` (m, CB, + down), pitch
        ``pitch_rad``, plane angle and command ``delta_rad``; thrust 0, propeller stopped,
        speed hold off."""
        self._disengage_propeller()
        self._thrust_trim = 0.0
        depth = _finite("depth_m", depth_m)
        self._set_state(depth, _finite("pitch_rad", pitch_rad),
                        self._check_plane("delta_rad", delta_rad),
                        self._check_plane("delta_rad", delta_rad), 0.0,
                        self._current_ned.copy(), np.zeros(3))

    def set_state_frd(self, depth_m: float, pitch_rad: float, nu_frd: Sequence[float],
                      delta_rad: float = 0.0, thrust_N: float = 0.0) -> None:
        """Set a general initial state: CB at ``depth_m``, pitch ``pitch_rad``, body twist
        ``nu_frd`` (6,) = [u, v, w, p, q, r] relative to the water (m/s, rad/s, FRD), plane
        angle and command ``delta_rad``, thrust ``thrust_N`` (a direct force: propeller and
        speed hold off until ``set_speed_hold`` / ``set_rpm``)."""
        self._disengage_propeller()
        self._thrust_trim = float(thrust_N)
        self._reset_depth = float(depth_m)
        nu = np.asarray(nu_frd, dtype=float)
        if nu.shape != (6,) or not np.all(np.isfinite(nu)):
            raise ValueError(f"nu_frd must be a finite (6,) array, got {nu}")
        theta = _finite("pitch_rad", pitch_rad)
        R_nb = frames.rotmat_from_quat_wxyz(frames.euler_zyx_to_quat_ned(0.0, theta, 0.0))
        v_ned = R_nb @ nu[:3] + self._current_ned
        delta = self._check_plane("delta_rad", delta_rad)
        self._set_state(_finite("depth_m", depth_m), theta, delta, delta,
                        _finite("thrust_N", thrust_N), v_ned, nu[3:])

    def _check_plane(self, name: str, delta: float) -> float:
        x = _finite(name, delta)
        if not (self._plane_lo <= x <= self._plane_hi):
            raise ValueError(f"{name} = {x} rad outside the plane range "
                             f"[{self._plane_lo}, {self._plane_hi}] rad")
        return x

    def _set_state(self, depth: float, theta: float, delta: float, cmd: float, thrust: float,
                   v_ned: np.ndarray, pqr: np.ndarray) -> None:
        m, d = self._m, self._d
        write_state(m, d, self._trim_problem, depth, theta, delta, cmd, thrust,
                    frames.vec_ned_to_mj(v_ned), frames.body_rates_frd_to_mj(pqr))
        self._cmd = cmd
        with active():
            mujoco.mj_forward(m, d)
        self._badqacc = self._bad_count()

    # -- inputs ------------------------------------------------------------------------------
    def set_plane_command(self, delta_rad: float) -> None:
        """Stern-plane command, rad (paper's sign); clamped to the plane range."""
        x = _finite("delta_rad", delta_rad)
        self._cmd = min(self._plane_hi, max(self._plane_lo, x))

    def set_thrust(self, thrust_N: float) -> None:
        """Thruster force along body x, N, clamped to [0, thrust_limit_N]: a direct force that
        bypasses the propeller model (propeller and speed hold off)."""
        x = _finite("thrust_N", thrust_N)
        self._disengage_propeller()
        self._d.ctrl[self._thruster] = min(self._thrust_max, max(0.0, x))

    # -- propulsion ------------------------------------------------------------------------
    @property
    def propeller(self) -> Propeller | None:
        """The propeller model of ``hydro.toml``'s ``[propulsion]`` (None without one)."""
        return self._prop_unit.prop if self._prop_unit is not None else None

    @property
    def propeller_rpm(self) -> float:
        """Propeller shaft speed (rev/min); nan while the propeller is not flying."""
        if not self._prop_on:
            return float("nan")
        assert self._prop_unit is not None  # flying implies a unit
        return 60.0 * self._prop_unit.n_rps

    @property
    def nominal_speed_mps(self) -> float:
        """Cruise speed through the water (m/s, ``propulsion.nominal_speed``)."""
        if self._prop_unit is None:
            raise ValueError(f"{self._scene}: no [propulsion] table, so no nominal speed")
        return self._prop_unit.prop.params.nominal_speed_mps

    def _need_propeller(self) -> PropulsionUnit:
        if self._prop_unit is None:
            raise ValueError(f"vehicle {self._name!r} has no propeller: its hydro.toml has no "
                             "[propulsion] table")
        return self._prop_unit

    def _surge_rel(self) -> float:
        """Surge speed through the water, m/s (body x = FRD x)."""
        R = self._d.xmat[self._body]
        qv = self._free_qvel
        w = self._current_tuple_mj
        return float(R[0] * (qv[0] - w[0]) + R[3] * (qv[1] - w[1]) + R[6] * (qv[2] - w[2]))

    def _engage_propeller(self, thrust_N: float, u_mps: float) -> None:
        unit = self._need_propeller()
        n = unit.prop.rps_for_hull_force(max(0.0, thrust_N), max(0.0, u_mps))
        unit.reset(min(n, unit.prop.params.rpm_max / 60.0))
        self._prop_on = True
        self._d.ctrl[self._thruster] = 0.0
        unit.force_N = unit.prop.hull_force_N(unit.n_rps, u_mps)
        unit.roll_Nm = unit.prop.roll_moment_frd_Nm(unit.n_rps, u_mps)
        self._hydro.set_propulsion(unit.force_N, unit.roll_Nm)

    def _disengage_propeller(self) -> None:
        self._prop_on = False
        self._hold_armed = False
        if self._prop_unit is not None:
            self._prop_unit.hold = None
            self._prop_unit.reset(0.0)
        self._hydro.set_propulsion(0.0, 0.0)

    def set_rpm(self, rpm: float) -> None:
        """Propeller shaft-speed command (rev/min), clamped to the propeller's range; the motor
        follows with its time constant; speed hold off."""
        x = _finite("rpm", rpm)
        unit = self._need_propeller()
        if not self._prop_on:
            self._engage_propeller(float(self._ctrl[self._thruster]), self._surge_rel())
        unit.set_rpm_command(x)

    def set_speed_hold(self, enabled: bool, bandwidth_rad_s: float | None = None,
                       set_point_mps: float | None = None) -> None:
        """The surge-speed autopilot (auvsim.plant.propulsion.SpeedHold): a PI on the speed through
        the water sets the propeller's rpm command once per ``step(n)`` call (one control
        period), within the rpm limits, anti-windup by conditional integration; the motor
        lag and the propeller's thrust law do the rest.  Off: the rpm command stays.

        set_point_mps: default the speed of the last ``reset`` (else the present speed; with
        neither, the hold is armed and takes the speed of the next ``reset``: enable it before
        ``reset`` and it holds that speed, across later resets too);
        bandwidth_rad_s: default ``propulsion.speed_hold_bandwidth``.  Gains from the surge
        dynamics at the set point (``speed_hold_gains``): (m + m_A,xx) du/dt = X(n, u) - D(u)
        with D the trim thrust at the set point and dD/du = 2 D / U.
        """
        unit = self._need_propeller()
        bw = self._speed_hold_bw if bandwidth_rad_s is None else _finite("bandwidth_rad_s", bandwidth_rad_s)
        if bw <= 0.0:
            raise ValueError(f"bandwidth_rad_s must be > 0, got {bw}")
        if not enabled:
            unit.hold = None
            self._hold_armed = False
            return
        self._speed_hold_bw = bw
        u_now = self._surge_rel()
        if set_point_mps is not None:
            U = _finite("set_point_mps", set_point_mps)
        else:
            U = self._reset_speed if self._reset_speed > 0.0 else max(u_now, 0.0)
        if U <= 0.0:
            if set_point_mps is not None:
                raise ValueError(f"set_point_mps must be > 0, got {U}")
            self._hold_armed = True  # no speed to hold yet: the next reset's
            return
        self._hold_armed = True
        drag = (self._thrust_trim if U == self._reset_speed and self._thrust_trim > 0.0
                else self.trim(U, self._reset_depth).thrust_N)
        if not self._prop_on:
            self._engage_propeller(float(self._ctrl[self._thruster]), u_now)
        gains = speed_hold_gains(unit.prop, U, drag, 2.0 * drag / U,
                                 self._mass + float(self._M_A_B[0, 0]), bw)
        unit.hold = SpeedHold(unit.prop, gains)

    def set_water_acceleration(self, accel_ned_mps2: Sequence[float] | np.ndarray) -> None:
        """Acceleration of the water (3,) m/s^2, NED, at the vehicle, held until the next call
        (like ``set_current``): the Froude-Krylov + added-mass wrench of auvsim.plant.water_inertia
        is applied from it, recomputed in body axes at the start of every ``step(n)`` call and
        scaled by the submerged fraction, and the water velocity (``set_current``) ramps at
        this rate over the steps (first-order hold), so that the velocity relative to the
        water, which the fluid forces see, is consistent with it: a neutral vehicle carried
        by the water keeps its relative velocity."""
        a = np.asarray(accel_ned_mps2, dtype=float)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise ValueError(f"accel_ned_mps2 must be a finite (3,) array, got {accel_ned_mps2!r}")
        self._a_water_ned = a.copy()
        if not np.any(a):
            self._wi_active = False
            self._wind_ramp = None
            self._hydro.set_water_inertia_wrench(np.zeros(6))
        else:
            self._wi_active = True
            r = frames.vec_ned_to_mj(a)
            self._wind_ramp = (float(r[0]), float(r[1]), float(r[2]))
        if self._native is not None:
            self._native.set_wind_ramp(self._wind_ramp)

    def _apply_water_inertia(self) -> None:
        d = self._d
        R9 = d.xmat[self._body]
        a_B = R9.reshape(3, 3).T @ frames.vec_ned_to_mj(self._a_water_ned)
        f = 1.0
        if self._surface is not None:
            f = self._surface(R9.tolist(), self._free_qpos[2], 1.0)[0]
        self._hydro.set_water_inertia_wrench(f * (self._wi_K @ (frames.S @ a_B)))

    def set_current(self, current_ned_mps: Sequence[float] | np.ndarray) -> None:
        """Uniform ocean current (3,) m/s, NED; seen by drag, lift and added mass."""
        c = np.asarray(current_ned_mps, dtype=float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"current_ned_mps must be a finite (3,) array, got {current_ned_mps!r}")
        self._current_ned = c.copy()
        self._current_tuple = (float(c[0]), float(c[1]), float(c[2]))
        self._m.opt.wind[:] = frames.vec_ned_to_mj(c)
        w = self._m.opt.wind
        self._current_tuple_mj = (float(w[0]), float(w[1]), float(w[2]))
        self._hydro.refresh()
        if self._native is not None:
            self._native.refresh()

    # -- stepping ----------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps; raises ``VehicleDiverged`` on divergence."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be a non-negative int, got {n!r}")
        t0 = self._d.time
        if n > 0:
            self._start_interval(int(n))
        if is_active():
            # the passive callback is installed: mj_step already runs the hydro kernel
            self._python_steps(int(n), mujoco.mj_step)
        elif self._native is not None:
            self._native(int(n), self._cmd)  # the loop of _python_steps, compiled (with the ramp)
        else:
            self._python_steps(int(n), self._split_step)  # the Python kernel
        if self._wind_ramp is not None:
            self._ramped_current()
        self._check(t0, int(n))

    def _start_interval(self, n: int) -> None:
        """The hooks held over the next ``n`` steps: speed hold, motor and propeller over the
        interval; the water-inertia wrench in the present body axes."""
        if self._prop_on:
            assert self._prop_unit is not None  # flying implies a unit
            X, K = self._prop_unit.interval(self._surge_rel(), n * float(self._m.opt.timestep))
            self._hydro.set_propulsion(X, K)
        if self._wi_active:
            self._apply_water_inertia()

    def _python_steps(self, n: int, physics_step: Callable[[mujoco.MjModel, mujoco.MjData], None]) -> None:
        """``n`` steps of ``physics_step(m, d)`` in Python, each after the servo's rate limiter
        (ctrl clamped to act +- band, module docstring) and followed by the water's ramp."""
        m, d = self._m, self._d
        ctrl, act = self._ctrl, self._actv
        i_s, i_a = self._servo, self._servo_act
        cmd, band = self._cmd, self._band
        ramp = self._wind_ramp
        if ramp is not None:
            # the water accelerates: its velocity (m.opt.wind, MuJoCo world) ramps by a dt after
            # every step, so that the relative velocity the fluid forces see stays consistent
            # with the water-inertia force (the vehicle's velocity changes by a dt too)
            wind = m.opt.wind
            r0, r1, r2 = ramp
            dt = float(m.opt.timestep)
            w0, w1, w2 = (float(x) for x in wind)
            wcache = self._hydro._wind
        for _ in range(n):
            a = act[i_a]
            ctrl[i_s] = a + band if cmd > a + band else (a - band if cmd < a - band else cmd)
            physics_step(m, d)
            if ramp is not None:
                w0, w1, w2 = w0 + r0 * dt, w1 + r1 * dt, w2 + r2 * dt
                wind[:] = (w0, w1, w2)
                wcache[0] = (w0, w1, w2)

    def _ramped_current(self) -> None:
        """The current now (NED) after the water's ramp, for the marine state and the kernels."""
        w = self._m.opt.wind
        self._hydro._wind[0] = (float(w[0]), float(w[1]), float(w[2]))
        c = self._current_ned = frames.vec_mj_to_ned(w)
        self._current_tuple = (float(c[0]), float(c[1]), float(c[2]))
        self._current_tuple_mj = self._hydro._wind[0]

    def _bad_count(self) -> int:
        w = self._d.warning
        W = mujoco.mjtWarning
        return (int(w[W.mjWARN_BADQACC].number) + int(w[W.mjWARN_BADQVEL].number)
                + int(w[W.mjWARN_BADQPOS].number))

    def _check(self, t0: float, n: int) -> None:
        d = self._d
        nbad = self._bad_count()
        if nbad != self._badqacc:
            self._badqacc = nbad
            raise VehicleDiverged(t0, f"MuJoCo reported a bad state (mjWARN_BADQPOS/BADQVEL/"
                                      f"BADQACC) within the {n} steps after this time and reset it")
        if not all(map(math.isfinite, self._qvel.tolist())) or not all(map(math.isfinite, self._qpos.tolist())):
            raise VehicleDiverged(d.time, "non-finite qpos/qvel")
        vx, vy, vz, wx, wy, wz = self._free_qvel.tolist()
        speed = math.sqrt(vx ** 2 + vy ** 2 + vz ** 2)
        if speed > _MAX_SPEED_MPS:
            raise VehicleDiverged(d.time, f"speed {speed:.3g} m/s > {_MAX_SPEED_MPS} m/s")
        rate = math.sqrt(wx ** 2 + wy ** 2 + wz ** 2)
        if rate > _MAX_RATE_RADPS:
            raise VehicleDiverged(d.time, f"angular rate {rate:.3g} rad/s > {_MAX_RATE_RADPS} rad/s")
        z_mj = self._free_qpos[2]  # MuJoCo z up: the CB's height above the surface
        if z_mj > _MAX_ALTITUDE_M:
            raise VehicleDiverged(d.time, f"vehicle {z_mj:.3g} m above the surface")
        if -z_mj > _MAX_DEPTH_M:
            raise VehicleDiverged(d.time, f"depth {-z_mj:.3g} m")
        hinge_rate = self._hinge_qvel[0]
        if abs(hinge_rate) > _MAX_HINGE_RATE_RADPS:
            raise VehicleDiverged(d.time, f"stern-plane hinge rate {hinge_rate:.3g} rad/s > "
                                          f"{_MAX_HINGE_RATE_RADPS} rad/s (servo loop diverged)")
        hinge = self._hinge_qpos[0]
        if abs(hinge) > _MAX_HINGE_ANGLE_RAD:
            raise VehicleDiverged(d.time, f"stern-plane hinge at {hinge:.3g} rad, beyond "
                                          f"{_MAX_HINGE_ANGLE_RAD} rad (servo loop diverged)")

    # -- output ------------------------------------------------------------------------------
    @property
    def current_ned_mps(self) -> tuple[float, float, float]:
        """The water velocity at the vehicle now (3,) m/s, NED: as ``set_current`` set it,
        ramped by ``set_water_acceleration`` since."""
        return self._current_tuple

    @property
    def plane_command_rad(self) -> float:
        """The stern-plane command now held (rad, clamped to the plane range)."""
        return self._cmd

    @property
    def thrust_N(self) -> float:
        """Propulsive force on the hull along body x now, N (the propeller's (1 - t) T)."""
        return float(self._ctrl[self._thruster]) + float(self._hydro.ext[0])

    def physics(self) -> active:
        """Context manager for direct MuJoCo calls on ``model``/``data`` (``mj_forward``,
        ``mjd_transitionFD``, ...): inside it they include the added-mass acceleration term
        and buoyancy; outside they do not.  Do not compile models inside it."""
        return active()

    def marine_state(self) -> MarineState:
        """Current state in NED/FRD (of the CB, velocities relative to the water): the one
        reading of the state, from the named views of the free joint and the hinge through
        :func:`auvsim.plant.frames.marine_state_from_mj` (the physics' accessors read it too)."""
        pos, q_nb, (phi, theta, psi), (u, v, w), (p, q, r) = frames.marine_state_from_mj(
            self._free_qpos.tolist(), self._free_qvel.tolist(), self._current_tuple)
        # make_state: MarineState(t, theta, w, q, z, delta, u, position, quat, delta_cmd,
        # thrust_N, propeller_rpm, v, phi, psi, p, r), every field, the fast way (once a sample)
        return make_state(float(self._d.time), theta, w, q, pos[2], self._hinge_qpos[0], u,
                          np.array(pos), np.array(q_nb), self._cmd, self.thrust_N, self.propeller_rpm,
                          v, phi, psi, p, r)
