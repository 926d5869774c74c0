"""The MuJoCo vehicle and its own linearisation as closed-loop plants.

* :class:`MujocoPlant` wraps :class:`auvsim.plant.vehicle.Vehicle`: the full nonlinear vehicle,
  its surge speed held at the scenario's speed by the vehicle's own speed autopilot (an rpm
  loop on its propeller, auvsim.plant.propulsion) when it has one, as a real AUV flies (else by the
  thrust trimmed for that speed); what speed it loses in a dive it loses for physical
  reasons.  The water's velocity and acceleration (Froude-Krylov and added-mass forces) are
  set every control interval.
* :func:`linearized_plant` is the same vehicle's linearisation at that trim
  (:func:`auvsim.plant.linearize.linearize_vehicle`, with the plane angle as input) plus the
  servo's first-order lag, as a :class:`auvsim.plant.plants.LinearPlant` about the trim point:
  the middle rung of the ladder eq. 13 -> linearised -> full MuJoCo. What separates it
  from the full vehicle is nonlinearity only (large angles, speed drift in a dive, the
  servo's rate limit and saturation).
* :func:`vehicle_variant` maps a scenario's ``[plant]`` table onto a
  :class:`auvsim.plant.vehicle.VehicleVariant` (the MJCF edited through MjSpec, never copied).
* :func:`vehicle_drawing` extracts the vehicle's geoms for the Rerun 3D view.

Physics and control steps: the control interval must be a whole number of physics steps;
that is checked when the first interval is advanced, naming both steps.
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np

from auvsim.plant import frames
from auvsim.plant.linearize import linearize_vehicle
from auvsim.plant.drawing import Shape, ShapeKind, VehicleDrawing
from auvsim.plant.physics import VehiclePhysics, n_sub_steps
from auvsim.plant.state import MarineState
from auvsim.plant.plants import LinearPlant
from auvsim.config.scenario import PlantSpec, Scenario, ScenarioError
from auvsim.plant.vehicle import PLANE_HINGE, Vehicle, VehicleVariant
from auvsim.plant.vehicles import DEFAULT_VEHICLE


@functools.lru_cache(maxsize=8)
def nominal_vehicle_numbers(name: str = DEFAULT_VEHICLE) -> dict[str, float]:
    """Numbers of vehicle ``name``'s unedited MJCF that scenario offsets are taken from."""
    v = _cached_vehicle(VehicleVariant(), name)
    return {"net_buoyancy_N": v.buoyancy_N - v.weight_N}


def vehicle_variant(spec: PlantSpec, physics_dt_s: float | None = None, source: str = "<scenario>") -> VehicleVariant:
    """The VehicleVariant of a scenario's plant table.

    ``excess_weight_N`` is weight minus buoyancy added to the MJCF's own net buoyancy
    (positive: heavier than nominal). Unset scale factors keep the MJCF values.
    """
    net = None
    if spec.excess_weight_N != 0.0:
        net = nominal_vehicle_numbers(spec.vehicle)["net_buoyancy_N"] - spec.excess_weight_N
    try:
        return VehicleVariant(
            net_buoyancy_N=net,
            zgb_m=spec.cg_cb_distance_m,
            added_mass_scale=spec.added_mass_scale,
            drag_scale=spec.drag_scale,
            lift_scale=spec.lift_scale,
            plane_effectiveness=spec.plane_effectiveness,
            servo_timeconst_s=spec.servo_time_constant_s,
            servo_rate_limit_rad_s=spec.servo_rate_limit_rad_s,
            timestep_s=physics_dt_s,
        )
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{source}: [plant] gives an invalid vehicle: {exc}") from exc


@functools.lru_cache(maxsize=16)
def _cached_vehicle(variant: VehicleVariant, name: str = DEFAULT_VEHICLE) -> Vehicle:
    """One compiled vehicle per variant and process (compiling and trimming cost ~0.1 s).

    The closed loop resets it before every run, so reuse cannot leak state between runs.
    """
    return Vehicle.load(name, variant)


class MujocoPlant:
    """The full MuJoCo vehicle behind the :class:`auvsim.plant.plants.Plant` interface: a facade on
    its :class:`auvsim.plant.physics.VehiclePhysics` (``physics``), which the closed loop steps.

    Args:
        vehicle: the vehicle to fly (reset at every :meth:`reset`).
        speed_mps: surge speed through the water to trim for, m/s.
        initial_current_ned_mps: (3,) current at the start, so the vehicle starts at
            ``speed_mps`` relative to the water it is in.
    """

    name = "mujoco"

    def __init__(self, vehicle: Vehicle, speed_mps: float,
                 initial_current_ned_mps: np.ndarray | None = None) -> None:
        self.vehicle = vehicle
        self.speed_mps = float(speed_mps)
        self.physics = VehiclePhysics.from_vehicle(vehicle, speed_mps, initial_current_ned_mps)
        self._steps: dict[float, int] = {}

    @classmethod
    def from_scenario(cls, scenario: Scenario, physics_dt_s: float | None = None) -> "MujocoPlant":
        """The vehicle of ``scenario.plant`` (cached per variant within a process)."""
        dt = physics_dt_s if physics_dt_s is not None else scenario.run.physics_dt_s
        variant = vehicle_variant(scenario.plant, dt, scenario.source)
        return cls(_cached_vehicle(variant, scenario.plant.vehicle), scenario.plant.speed_mps,
                   np.asarray(scenario.disturbance.current_ned_mps, dtype=float))

    def reset(self, x0: np.ndarray, delta0: float, current_ned_mps: np.ndarray | None = None) -> None:
        """:meth:`auvsim.plant.physics.VehiclePhysics.start`: trimmed level flight at depth
        ``x0[3]``, pitch offset ``x0[0]`` from trim (heave, pitch-rate and plane offsets must
        be zero), moving with the water ``current_ned_mps`` (3,)."""
        self.physics.start(x0, delta0, current_ned_mps)

    def advance(self, delta_cmd: float, duration_s: float, current_ned_mps: np.ndarray,
                water_accel_ned_mps2: np.ndarray | None = None) -> None:
        n = self._steps.get(duration_s)
        if n is None:
            n = self._steps[duration_s] = n_sub_steps(duration_s, self.physics)
        self.physics.set_inputs(delta_cmd, current_ned_mps, water_accel_ned_mps2)
        self.vehicle.step(n)  # raises VehicleDiverged, as a Plant's advance does

    def state(self) -> MarineState:
        return self.physics.marine_state()


def linearized_plant(scenario: Scenario) -> LinearPlant:
    """The vehicle's own linearisation at the scenario's trim, about that trim point."""
    variant = vehicle_variant(scenario.plant, scenario.run.physics_dt_s, scenario.source)
    name = scenario.plant.vehicle
    lin = _cached_linearization(variant, scenario.plant.speed_mps, scenario.reference.initial_depth_m, name)
    trim = lin.trim
    x_op = np.array([trim.pitch_rad, trim.w_mps, 0.0, 0.0])
    # The servo's first-order lag is linear and belongs to this rung; its rate limit is not.
    return LinearPlant(lin.A, lin.B[:, 0], speed_mps=lin.speed_mps, name="linearized",
                       x_op=x_op, delta_op=trim.delta_rad,
                       servo_tau_s=_cached_vehicle(variant, name).servo_timeconst_s)


@functools.lru_cache(maxsize=32)
def _cached_linearization(variant: VehicleVariant, speed_mps: float, depth_m: float,
                          name: str = DEFAULT_VEHICLE):
    return linearize_vehicle(_cached_vehicle(variant, name), speed_mps, depth_m)


_GEOM_KIND: dict[int, ShapeKind] = {
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
}


@functools.lru_cache(maxsize=1)
def vehicle_drawing(name: str = DEFAULT_VEHICLE) -> VehicleDrawing:
    """The default vehicle's geoms in the FRD body frame, for the Rerun 3D view.

    Geoms of the hull body are drawn fixed to the vehicle; geoms of the stern-plane body
    turn with the plane about its hinge.
    """
    v = _cached_vehicle(VehicleVariant(), name)
    m = v.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)  # plane at zero: body poses relative to the hull are the MJCF's
    root = v.ids["body"]
    hinge = m.joint(PLANE_HINGE).id
    plane_body = int(m.jnt_bodyid[hinge])
    R_root = d.xmat[root].reshape(3, 3)
    p_root = d.xpos[root]
    shapes = []
    for g in range(m.ngeom):
        body = int(m.geom_bodyid[g])
        if body not in (root, plane_body) or int(m.geom_type[g]) not in _GEOM_KIND:
            continue
        # geom pose in the hull's MuJoCo body frame B, then B -> FRD (frames.S)
        p_B = R_root.T @ (d.geom_xpos[g] - p_root)
        R_B = R_root.T @ d.geom_xmat[g].reshape(3, 3)
        q_B = np.zeros(4)
        mujoco.mju_mat2Quat(q_B, R_B.reshape(-1))
        size = m.geom_size[g]
        kind = _GEOM_KIND[int(m.geom_type[g])]
        if kind == "sphere":
            half = (size[0], size[0], size[0])
        elif kind in ("capsule", "cylinder"):
            half = (size[0], size[0], size[1])
        else:
            half = (size[0], size[1], size[2])
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        c_frd = frames.vec_mj_to_ned(p_B)  # FRD = S v_B, the same half turn
        q_frd = frames.quat_mj_to_ned(q_B)
        rgba = m.geom_rgba[g]
        shapes.append(Shape(
            name=name, kind=kind, half_sizes=(float(half[0]), float(half[1]), float(half[2])),
            center_m=(float(c_frd[0]), float(c_frd[1]), float(c_frd[2])),
            quat_wxyz=(float(q_frd[0]), float(q_frd[1]), float(q_frd[2]), float(q_frd[3])),
            rgba=(float(rgba[0]), float(rgba[1]), float(rgba[2]), float(rgba[3])),
            parent="plane" if body == plane_body else "body",
        ))
    hinge_B = R_root.T @ (d.xanchor[hinge] - p_root)
    axis_B = R_root.T @ d.xaxis[hinge]
    h, a = frames.vec_mj_to_ned(hinge_B), frames.vec_mj_to_ned(axis_B)
    return VehicleDrawing(shapes=tuple(shapes), hinge_m=(float(h[0]), float(h[1]), float(h[2])),
                          hinge_axis=(float(a[0]), float(a[1]), float(a[2])))
