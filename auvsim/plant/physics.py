"""The plants as dm_control physics: what :class:`auvsim.sim.task.DepthTask` steps.

* :class:`VehiclePhysics` is a :class:`dm_control.mujoco.Physics` on the MuJoCo vehicle's own
  model and data (shared, not copied): its accessors for the marine state are fields of the
  one reading of the state, :meth:`auvsim.plant.vehicle.Vehicle.marine_state` (MuJoCo's named
  views of the free joint and the hinge through :func:`auvsim.plant.frames.marine_state_from_mj`,
  the one NED/FRD conversion); ``step(n)`` is n physics steps of
  :meth:`auvsim.plant.vehicle.Vehicle.step` (project hydrodynamics, servo, propeller);
  ``render`` draws the vehicle off-screen.
* :class:`PlantPhysics` adapts any :class:`auvsim.plant.plants.Plant` (the eq. 13 and linearised
  :class:`auvsim.plant.plants.LinearPlant`, or a user's plant) to the same interface, with the
  control sample as its one step: an exact integrator has no physics step of its own.

Both satisfy :class:`MarinePhysics`, the interface the task needs, so one task and one loop
fly every plant. A plant that fails inside ``step`` (``VehicleDiverged`` or any other
exception) does not raise through ``dm_control.rl.control.Environment``: the physics keeps
the exception in ``failure`` (as ``suppress_physics_errors`` keeps MuJoCo's warnings) and
the task ends the episode on it.

Rendering backend: ``MUJOCO_GL`` is chosen here, the only place, before dm_control is
imported: the user's value if set, else ``egl`` when libEGL is installed, else ``osmesa``
when libOSMesa is, else (or when that library finds no device) ``disable``: no picture,
:func:`render_or_none` then warns once.
"""

from __future__ import annotations

import ctypes.util
import math
import os
import sys
from typing import Protocol, runtime_checkable

import mujoco
import numpy as np

from auvsim.plant.state import MarineState
from mpc.schema import whole_multiple


def _default_gl_backend() -> str:
    """An off-screen OpenGL backend that can load here ('egl', 'osmesa'), else 'disable'."""
    if ctypes.util.find_library("EGL"):
        return "egl"
    if ctypes.util.find_library("OSMesa"):
        return "osmesa"
    return "disable"


_USER_GL = os.environ.get("MUJOCO_GL")
if not _USER_GL:  # unset or empty: dm_control would probe GLFW for a display
    os.environ["MUJOCO_GL"] = _default_gl_backend()
try:
    from dm_control.mujoco import engine, wrapper
except ImportError:  # a library that loads but finds no device (EGL without a driver): no pictures
    if _USER_GL:
        raise
    os.environ["MUJOCO_GL"] = "disable"
    from dm_control.mujoco import engine, wrapper
from dm_control.rl import control  # noqa: E402

class MarinePhysics(Protocol):
    """What :class:`auvsim.sim.task.DepthTask` needs of a plant's physics."""

    name: str
    failure: Exception | None

    def timestep(self) -> float:
        """The physics step, s (the control sample for an exact integrator)."""

    def start(self, x0: np.ndarray, delta0: float, current_ned_mps: np.ndarray) -> None:
        """The episode's first state (:meth:`auvsim.plant.plants.Plant.reset`'s arguments)."""

    def set_inputs(self, delta_cmd: float, current_ned_mps: np.ndarray,
                   water_accel_ned_mps2: np.ndarray | None) -> None:
        """Plane command (rad), water velocity (3,) m/s and acceleration (3,) m/s^2 (NED),
        held over the next ``step``."""

    def step(self, n_sub_steps: int = 1) -> None: ...

    def marine_state(self) -> MarineState: ...


def n_sub_steps(control_dt_s: float, physics: MarinePhysics) -> int:
    """Physics steps per control sample: ``control_dt_s / physics.timestep()``, a whole number
    >= 1 (ValueError naming both steps otherwise)."""
    dt = physics.timestep()
    n = whole_multiple(control_dt_s, dt)
    if n is None or n < 1:
        raise ValueError(f"control interval {control_dt_s} s is not a whole number of physics "
                         f"steps dt = {dt} s (set run.physics_dt_s or the controller's Ts)")
    return n


class PlantPhysics(control.Physics):
    """Any :class:`auvsim.plant.plants.Plant` as a dm_control physics whose step is ``dt_s``.

    Args:
        plant: the plant (``reset``, ``advance``, ``state``).
        dt_s: its step, s: the control sample (an exact integrator has no other).
    """

    def __init__(self, plant, dt_s: float) -> None:
        if not (dt_s > 0 and math.isfinite(dt_s)):
            raise ValueError(f"dt_s: must be a finite number > 0 s, got {dt_s!r}")
        self.plant = plant
        self.name = plant.name
        self._dt = float(dt_s)
        self._inputs: tuple[float, np.ndarray, np.ndarray | None] = (0.0, np.zeros(3), None)
        self.failure: Exception | None = None

    def timestep(self) -> float:
        return self._dt

    def time(self) -> float:
        return self.plant.state().t

    def reset(self) -> None:
        """Nothing: the task's :meth:`start` sets the episode's state."""

    def after_reset(self) -> None:
        """Nothing to recompute."""

    def start(self, x0: np.ndarray, delta0: float, current_ned_mps: np.ndarray) -> None:
        self.failure = None
        self.plant.reset(x0, delta0, current_ned_mps=current_ned_mps)

    def set_inputs(self, delta_cmd: float, current_ned_mps: np.ndarray,
                   water_accel_ned_mps2: np.ndarray | None) -> None:
        self._inputs = (delta_cmd, current_ned_mps, water_accel_ned_mps2)

    def step(self, n_sub_steps: int = 1) -> None:
        if self.failure is not None:
            return
        delta, current, accel = self._inputs
        try:
            self.plant.advance(delta, n_sub_steps * self._dt, current, accel)
        except Exception as exc:  # kept for the task: the episode ends on it
            self.failure = exc

    def marine_state(self) -> MarineState:
        return self.plant.state()


class VehiclePhysics(engine.Physics):
    """The MuJoCo vehicle as a ``dm_control.mujoco.Physics`` on its own model and data.

    Build it with :meth:`from_vehicle`. Accessors (NED/FRD, SI): :meth:`pitch_rad`,
    :meth:`heave_mps`, :meth:`pitch_rate_rad_s`, :meth:`depth_m`, :meth:`surge_mps`,
    :meth:`plane_angle_rad`, :meth:`position_ned_m`, :meth:`quat_nb_wxyz`, and the whole
    record :meth:`marine_state`. ``reset``/``after_reset`` (dm_control's reset context) leave
    the state alone: the vehicle's own reset (in :meth:`start`) sets and forwards it with the
    project's hydrodynamics, which a bare ``mj_forward`` would leave out.
    """

    name = "mujoco"

    @classmethod
    def from_vehicle(cls, vehicle, speed_mps: float, initial_current_ned_mps: np.ndarray | None = None,
                     ) -> "VehiclePhysics":
        """The physics of ``vehicle`` (an :class:`auvsim.plant.vehicle.Vehicle`), trimmed at
        ``speed_mps`` (m/s through the water) when started; ``initial_current_ned_mps`` (3,)
        the default water at the start."""
        physics = cls(wrapper.MjData(vehicle.data))
        physics._bind(vehicle, speed_mps, initial_current_ned_mps)
        return physics

    def _bind(self, vehicle, speed_mps: float, c0: np.ndarray | None) -> None:
        self.vehicle = vehicle
        self.speed_mps = float(speed_mps)
        self.failure: Exception | None = None
        self._c0 = np.zeros(3) if c0 is None else np.asarray(c0, dtype=float)
        self._current = self._c0.copy()
        self._accel = np.zeros(3)
        self._zero3 = np.zeros(3)

    # -- dm_control's reset context --------------------------------------------------------
    def reset(self, keyframe_id: int | None = None) -> None:
        """Nothing: :meth:`start` resets the vehicle (see the class docstring)."""

    def after_reset(self) -> None:
        """Nothing: the vehicle's reset has forwarded the state with its hydrodynamics."""

    def timestep(self) -> float:
        return self.vehicle.dt

    # -- the plant ------------------------------------------------------------------------
    def start(self, x0: np.ndarray, delta0: float, current_ned_mps: np.ndarray | None = None) -> None:
        """Trimmed level flight at depth ``x0[3]``, pitch offset ``x0[0]`` from trim, at the
        trim speed relative to the water ``current_ned_mps`` (3,) it starts in (default: the
        initial current given at construction).

        ``x0[1]`` and ``x0[2]`` (heave and pitch-rate offsets) must be zero: the vehicle
        starts in steady flight; ``delta0`` must be zero (the plane starts at trim).
        """
        if x0[1] != 0.0 or x0[2] != 0.0 or delta0 != 0.0:
            raise ValueError("MujocoPlant.reset: only depth and a pitch offset can be set; "
                             f"got w = {x0[1]}, q = {x0[2]}, delta offset = {delta0}")
        self.failure = None
        v = self.vehicle
        depth = float(x0[3])
        # Trim is a property of the flow relative to the vehicle: solve it in still water
        # (Vehicle caches it), then start in the scenario's current.
        v.set_current(np.zeros(3))
        trim = v.trim(self.speed_mps, depth)
        c0 = self._c0 if current_ned_mps is None else np.asarray(current_ned_mps, dtype=float)
        v.set_current(c0)
        self._current = c0.copy()
        v.reset(depth_m=depth, speed_mps=self.speed_mps, pitch_rad=trim.pitch_rad + float(x0[0]))
        v.set_water_acceleration(np.zeros(3))
        self._accel = np.zeros(3)
        if v.propeller is not None:
            v.set_speed_hold(True, set_point_mps=self.speed_mps)

    def set_inputs(self, delta_cmd: float, current_ned_mps: np.ndarray,
                   water_accel_ned_mps2: np.ndarray | None) -> None:
        v = self.vehicle
        # after an interval with the water accelerating the vehicle's current has ramped away
        # from the last value set: set it again
        if self._accel.any() or not np.array_equal(current_ned_mps, self._current):
            v.set_current(current_ned_mps)
            self._current = np.array(current_ned_mps, dtype=float)
        a = self._zero3 if water_accel_ned_mps2 is None else water_accel_ned_mps2
        if not np.array_equal(a, self._accel):
            v.set_water_acceleration(a)
            self._accel = np.array(a, dtype=float)
        v.set_plane_command(delta_cmd)

    def step(self, n_sub_steps: int = 1) -> None:
        """``n_sub_steps`` physics steps of the vehicle; a failure is kept in ``failure``."""
        if self.failure is not None:
            return
        try:
            self.vehicle.step(n_sub_steps)
        except Exception as exc:  # kept for the task: the episode ends on it
            self.failure = exc

    # -- named accessors (NED world, FRD body, relative to the water) ----------------------
    def marine_state(self) -> MarineState:
        """The whole state record: the vehicle's own reading,
        :meth:`auvsim.plant.vehicle.Vehicle.marine_state` (the accessors below are its fields)."""
        return self.vehicle.marine_state()

    def pitch_rad(self) -> float:
        """Pitch theta, rad, nose-up positive."""
        return self.marine_state().theta

    def heave_mps(self) -> float:
        """Heave velocity w of the CB relative to the water, m/s, FRD (+ down)."""
        return self.marine_state().w

    def surge_mps(self) -> float:
        """Surge velocity u of the CB relative to the water, m/s, FRD."""
        return self.marine_state().u

    def pitch_rate_rad_s(self) -> float:
        """Pitch rate q, rad/s, FRD (+ nose-up)."""
        return self.marine_state().q

    def depth_m(self) -> float:
        """Depth z of the CB, m, positive down."""
        return self.marine_state().z

    def position_ned_m(self) -> np.ndarray:
        """(3,) position of the CB, m, NED."""
        return self.marine_state().position_ned_m

    def quat_nb_wxyz(self) -> np.ndarray:
        """(4,) attitude, body FRD -> NED, wxyz."""
        return self.marine_state().quat_nb_wxyz

    def plane_angle_rad(self) -> float:
        """Actual stern-plane angle delta, rad (+ gives a nose-up moment)."""
        return self.marine_state().delta

    # -- pictures --------------------------------------------------------------------------
    def snapshot(self, height: int = 360, width: int = 640, distance_m: float | None = None,
                 azimuth_deg: float = 90.0, elevation_deg: float = -10.0) -> np.ndarray:
        """(height, width, 3) uint8 RGB picture of the vehicle off-screen, from its starboard
        side, the camera following it (``distance_m`` from its CB, default two hull lengths;
        azimuth and elevation in degrees, MuJoCo's free camera); raises RuntimeError without
        an OpenGL backend."""
        m, d = self.model.ptr, self.data.ptr
        mujoco.mj_kinematics(m, d)  # poses of the present qpos (mj_step leaves last step's)
        mujoco.mj_camlight(m, d)
        lookat = np.array(d.xpos[self.vehicle.ids["body"]])
        # default: two hull lengths away (the hull's semi-axis along x is half its length)
        dist = distance_m if distance_m is not None else 4.0 * self.vehicle.hull_semi_axes_m[0]
        cam = engine.MovableCamera(self, height=height, width=width)
        try:
            cam.set_pose(lookat, dist, azimuth_deg, elevation_deg)
            return cam.render()
        finally:
            cam._scene.free()  # noqa: SLF001  (dm_control frees it only at garbage collection)


_warned_no_picture = False


@runtime_checkable
class OwnsPhysics(Protocol):
    """A plant that brings its own dm_control physics (:class:`auvsim.plant.mujoco_plant.MujocoPlant`)."""

    physics: VehiclePhysics


def plant_physics(plant, control_dt_s: float) -> MarinePhysics:
    """The physics the task steps for ``plant``: its own ``dm_control.mujoco.Physics`` when it
    has one (the MuJoCo plant), else any :class:`auvsim.plant.plants.Plant` through
    :class:`PlantPhysics` with the control sample ``control_dt_s`` (s) as its step."""
    if isinstance(plant, OwnsPhysics) and isinstance(plant.physics, VehiclePhysics):
        return plant.physics
    return PlantPhysics(plant, control_dt_s)


def render_or_none(physics: VehiclePhysics, **kwargs) -> np.ndarray | None:
    """:meth:`VehiclePhysics.snapshot`, or None where no off-screen OpenGL backend works
    (``MUJOCO_GL`` names the one tried), with a one-line warning on stderr (once a process)."""
    backend = os.environ.get("MUJOCO_GL", "")
    why = None
    if backend.lower() in ("disable", "disabled", "off", "false", "0", ""):
        why = f"no off-screen OpenGL backend (MUJOCO_GL={backend!r}; install libEGL or libOSMesa)"
    else:
        try:
            return physics.snapshot(**kwargs)
        except Exception as exc:  # a backend that loads but cannot make a context
            why = f"rendering with MUJOCO_GL={backend!r} failed: {type(exc).__name__}: {exc}"
    global _warned_no_picture
    if not _warned_no_picture:
        _warned_no_picture = True
        print(f"warning: no picture of the vehicle: {why}".replace("\n", " "), file=sys.stderr)
    return None
