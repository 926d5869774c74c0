"""Writing an :class:`~auvsim.plant.calibration.design.AUVDesign` into the vehicle's MJCF, by MjSpec.

:func:`apply_design` edits a ``mujoco.MjSpec`` of ``models/auv_ellipsoid/auv.xml`` (or a copy
of it) element by element, found by name and default class: the hull, fin and plane
classes' ``fluidcoef`` and sizes, the hull and stern-plane inertials, the fins' and the
plane halves' positions, the plane's hinge station and the thruster site; optionally the
thruster's range and the servo strength.  :func:`write_design_scene` writes the edited
vehicle with ``MjSpec.to_xml`` beside a copy of the source scene.  Nothing here reads or
rewrites MJCF text.

Numbers are written as 6 significant digits (what a person reads in the file and what
``models/auv_ellipsoid/auv.xml`` holds), so the compiled model is the one its own XML
compiles to.

MjSpec semantics that matter here (MuJoCo 4): a default class's values are copied into an
element when the element is parsed, so changing ``spec.find_default(cls).geom`` afterwards
does not reach existing geoms; both the class (for the file a person reads) and every geom
of the class are set.  A ``<position>`` servo is stored as gain ``kp`` and affine bias
``[0, -kp, -kv]``.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Sequence

import mujoco

from auvsim.paths import MODELS_DIR
from auvsim.plant.calibration.design import AUVDesign

__all__ = ["apply_design", "design_spec", "write_design_scene", "DEFAULT_DESIGN_SOURCE"]

#: The vehicle folder whose ``auv.xml`` / ``scene.xml`` a design is written into by default:
#: the calibrated ellipsoid vehicle's.
DEFAULT_DESIGN_SOURCE = MODELS_DIR / "auv_ellipsoid"

#: Default classes whose geoms the design sizes (hull geoms carry their own size).
_SIZED_CLASSES = ("fin", "plane")


def _six(v: float) -> float:
    """``v`` to 6 significant digits (no negative zero): the file's precision."""
    r = float(f"{float(v):.6g}")
    return 0.0 if r == 0.0 else r


def _six_vec(vals: Sequence[float]) -> list[float]:
    return [_six(v) for v in vals]


def _find(spec: mujoco.MjSpec, kind: str, name: str):
    el = getattr(spec, kind)(name)
    if el is None:
        raise ValueError(f"mjcf: {kind} {name!r} not found")
    return el


def _find_default(spec: mujoco.MjSpec, cls: str) -> mujoco.MjsDefault:
    d = spec.find_default(cls)
    if d is None:
        raise ValueError(f"mjcf: default class {cls!r} not found")
    return d


def _set_inertial(body, pos: Sequence[float], mass: float, diaginertia: Sequence[float]) -> None:
    if not body.explicitinertial:
        raise ValueError(f"mjcf: body {body.name!r} has no <inertial>")
    body.ipos = _six_vec(pos)
    body.mass = _six(mass)
    body.inertia = _six_vec(diaginertia)


def apply_design(spec: mujoco.MjSpec, design: AUVDesign, thrust_max_N: float | None = None,
                 servo_scale: float | None = None) -> mujoco.MjSpec:
    """Write every number of ``design`` (:meth:`AUVDesign.mjcf_values`) into ``spec`` (in place).

    Args:
        spec: an MjSpec of the ellipsoid vehicle's ``auv.xml`` (its names and classes:
            bodies ``auv`` and ``stern_plane``, geoms ``hull``, ``fin_top``, ``fin_bottom``,
            ``plane_port``, ``plane_stbd``, classes ``hull``, ``fin``, ``plane``, site and motor
            ``thruster``, servo ``stern_plane_servo`` on joint ``stern_plane``).
        design: the design to write.
        thrust_max_N: new upper thruster ``ctrlrange``, N; None keeps it.
        servo_scale: factor on the stern-plane servo's ``kp``, ``kv`` and the hinge
            ``armature`` together (same bandwidth and damping ratio, a stronger servo for a
            bigger plane); None keeps them.

    Returns:
        ``spec``.
    """
    if servo_scale is not None and not servo_scale > 0:
        raise ValueError(f"servo_scale: must be > 0, got {servo_scale}")
    vals = design.mjcf_values()
    coefs = vals["fluidcoef"]
    for cls in ("hull", *_SIZED_CLASSES):
        _find_default(spec, cls).geom.fluid_coefs = _six_vec(coefs[cls])
    for cls in _SIZED_CLASSES:
        _find_default(spec, cls).geom.size = _six_vec(vals[f"{cls}.size"])
    for geom in spec.geoms:  # class values were copied into the geoms at parse time
        cls = geom.classname.name
        if cls in coefs:
            geom.fluid_coefs = _six_vec(coefs[cls])
        if cls in _SIZED_CLASSES:
            geom.size = _six_vec(vals[f"{cls}.size"])
    _set_inertial(_find(spec, "body", "auv"), vals["hull.inertial.pos"], vals["hull.inertial.mass"],
                  vals["hull.inertial.diaginertia"])
    _find(spec, "geom", "hull").size = _six_vec(vals["hull.size"])
    for name in ("fin_top", "fin_bottom", "plane_port", "plane_stbd"):
        _find(spec, "geom", name).pos = _six_vec(vals[f"{name}.pos"])
    _find(spec, "site", "thruster").pos = _six_vec(vals["thruster.pos"])
    plane = _find(spec, "body", "stern_plane")
    plane.pos = _six_vec(vals["stern_plane.body.pos"])
    _set_inertial(plane, vals["stern_plane.inertial.pos"], vals["stern_plane.inertial.mass"],
                  vals["stern_plane.inertial.diaginertia"])
    if thrust_max_N is not None:
        _find(spec, "actuator", "thruster").ctrlrange = [0.0, _six(thrust_max_N)]
    if servo_scale is not None:
        servo = _find(spec, "actuator", "stern_plane_servo")
        kp, kv = _six(servo_scale * servo.gainprm[0]), _six(servo_scale * -servo.biasprm[2])
        servo.gainprm[0] = kp
        servo.biasprm[1] = -kp
        servo.biasprm[2] = -kv
        hinge = _find(spec, "joint", "stern_plane")
        hinge.armature = _six(servo_scale * hinge.armature)
    return spec


def design_spec(design: AUVDesign, source_dir: Path | str | None = None, **kwargs) -> mujoco.MjSpec:
    """An MjSpec of ``source_dir/auv.xml`` (default :data:`DEFAULT_DESIGN_SOURCE`) with ``design``
    written in by :func:`apply_design` (``kwargs``: its ``thrust_max_N``, ``servo_scale``)."""
    src = Path(source_dir) if source_dir is not None else DEFAULT_DESIGN_SOURCE
    return apply_design(mujoco.MjSpec.from_file(str(src / "auv.xml")), design, **kwargs)


def write_design_scene(design: AUVDesign, out_dir: Path | str, models_dir: Path | str | None = None,
                       **mjcf_kwargs) -> Path:
    """Write ``auv.xml`` (with ``design``, by MjSpec) and ``scene.xml`` into ``out_dir``; return the scene path.

    Args:
        design: the design.
        out_dir: folder to write into (created).
        models_dir: folder with the source ``auv.xml`` / ``scene.xml`` (default:
            :data:`DEFAULT_DESIGN_SOURCE`, the calibrated ellipsoid vehicle's).
        **mjcf_kwargs: passed to :func:`apply_design`.
    """
    src = Path(models_dir) if models_dir is not None else DEFAULT_DESIGN_SOURCE
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    xml = design_spec(design, src, **mjcf_kwargs).to_xml()
    header = (f"<!-- Written by auvsim.plant.calibration.mjcf_edit (MjSpec) from {src.name}/auv.xml, which\n"
              f"     gives the unit and source of every number; the design's values are written in. -->\n")
    (out / "auv.xml").write_text(header + xml)
    shutil.copyfile(src / "scene.xml", out / "scene.xml")
    return out / "scene.xml"
