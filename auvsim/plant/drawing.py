"""What the vehicle looks like: its solids in the FRD body frame, for any viewer.

Plain records (no viewer imported): :func:`auvsim.plant.mujoco_plant.vehicle_drawing` extracts them
from the MJCF, :mod:`auvsim.results.recording` draws them in Rerun.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

ShapeKind = Literal["ellipsoid", "box", "capsule", "cylinder", "sphere"]


@dataclass(frozen=True)
class Shape:
    """A drawable solid of the vehicle, in its parent's FRD frame.

    kind: primitive type; half_sizes: (3,) m half extents (ellipsoid semi-axes, box half
    sizes; capsule/cylinder: (radius, radius, half length) along the shape's z axis, as in MJCF);
    center_m: (3,) FRD position, m; quat_wxyz: (4,) orientation in the parent frame;
    parent: ``"body"`` (hull frame) or ``"plane"`` (moves with the stern plane).
    """

    name: str
    kind: ShapeKind
    half_sizes: tuple[float, float, float]
    center_m: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    rgba: tuple[float, float, float, float]
    parent: Literal["body", "plane"] = "body"


@dataclass(frozen=True)
class VehicleDrawing:
    """Shapes of the vehicle and the stern-plane hinge (FRD body frame).

    hinge_m: (3,) hinge position, m; hinge_axis: (3,) unit axis such that a positive plane
    angle delta (nose-up moment) is a right-handed rotation about it.
    """

    shapes: tuple[Shape, ...]
    hinge_m: tuple[float, float, float]
    hinge_axis: tuple[float, float, float]
