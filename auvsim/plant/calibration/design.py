"""The physical design of the ellipsoid vehicle (models/auv_ellipsoid/auv.xml) as a record.

:class:`AUVDesign` holds the parameters the calibration may change (hull length and
diameter, pitch gyration, CG offsets, plane size, station and lift slope, hull lift and
drag); from them it derives the geometry the closed form needs (:meth:`AUVDesign.geometry`,
no MuJoCo involved) and every number the MJCF holds (:meth:`AUVDesign.mjcf_values`, written
by :mod:`.mjcf_edit`).  :func:`actuator_sizing` sizes thruster and servo for a design.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from auvsim.plant.calibration.derivatives import (
    FluidEllipsoid,
    RigidBodyLongitudinal,
    ellipsoid_virtual_inertia,
    geom_terms,
    lumped_added_mass_wq,
)
from auvsim.plant.calibration.geometry import VehicleGeometry

__all__ = ["AUVDesign", "PLANE_MATERIAL_DENSITY", "PLANE_PLATE_THICKNESS_OVER_CHORD", "actuator_sizing"]


#: Density of the stern-plane material (aluminium), kg/m^3 (as in models/auv_ellipsoid/auv.xml).
PLANE_MATERIAL_DENSITY = 2700.0
#: Mean structural thickness of a plane half / its root chord: an aluminium plate standing in
#: for a 12 %-thick section (the fluid ellipsoid's thickness is a separate, fluid-only number).
PLANE_PLATE_THICKNESS_OVER_CHORD = 0.08


@dataclass(frozen=True)
class AUVDesign:
    """Physical parameters of the torpedo AUV of ``models/auv_ellipsoid/auv.xml`` that the fit may change.

    Geometry follows the MJCF: a prolate-spheroid hull (semi-axes L/2, D/2, D/2) whose centre
    is the CB and body origin O; two vertical fins and a two-half all-moving stern plane of
    the same elliptic planform at the tail; mass = rho * hull volume (neutral buoyancy).

    Attributes (SI):
        length_m: hull length L, m.
        diameter_m: hull diameter D, m.
        k_pitch_over_length: hull body's pitch radius of gyration about its CG / L (-).
        bg_m: CG below CB (z_G - z_B, FRD), m.
        xg_m: whole-vehicle CG ahead of the CB (x_G, FRD), m.
        plane_semichord_m, plane_semispan_m: semi-axes of each plane half's ellipse, m.
        plane_thickness_ratio: semi-thickness / semi-chord of the plane ellipsoids (-).
        plane_station: hinge position x_h / (L/2) (negative: aft), (-).
        plane_cl_alpha: small-angle lift slope of the plane halves (and fins) per rad on
            their planform area pi c s (sets MuJoCo's Kutta coefficient, see ``kutta_for``).
        hull_cn_alpha: hull normal-force slope per rad on the frontal area pi D^2/4.
        hull_cd0: hull axial drag coefficient on the frontal area (blunt coef = C_D0 / 2).
        plane_cd0: profile drag coefficient of fins/plane on their planform area at zero
            incidence (sets the blunt coefficient, see ``fluidcoefs``).
        plane_cf: skin-friction coefficient of fins/plane (slender coefficient).
    """

    length_m: float = 1.6
    diameter_m: float = 0.19
    k_pitch_over_length: float = 0.2236
    bg_m: float = 0.02
    xg_m: float = 0.0
    plane_semichord_m: float = 0.039
    plane_semispan_m: float = 0.054
    plane_thickness_ratio: float = 0.003 / 0.039
    plane_station: float = -0.875
    plane_cl_alpha: float = 3.12
    hull_cn_alpha: float = 1.53
    hull_cd0: float = 0.2
    plane_cd0: float = 0.03
    plane_cf: float = 0.0056

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = float(getattr(self, f.name))
            if not np.isfinite(v):
                raise ValueError(f"AUVDesign.{f.name}: must be finite, got {v}")
            object.__setattr__(self, f.name, v)
        for name in ("length_m", "diameter_m", "k_pitch_over_length", "plane_semichord_m",
                     "plane_semispan_m", "plane_thickness_ratio", "plane_cl_alpha"):
            if getattr(self, name) <= 0:
                raise ValueError(f"AUVDesign.{name}: must be positive, got {getattr(self, name)}")
        if self.diameter_m >= self.length_m:
            raise ValueError("AUVDesign.diameter_m: must be smaller than length_m")
        if not (-1.0 < self.plane_station < 0.0):
            raise ValueError(f"AUVDesign.plane_station: must be in (-1, 0), got {self.plane_station}")
        if self.plane_thickness_ratio >= 1.0:
            raise ValueError("AUVDesign.plane_thickness_ratio: must be < 1 (a thin plane)")
        for name in ("bg_m", "hull_cn_alpha", "hull_cd0", "plane_cd0", "plane_cf"):
            if name != "bg_m" and getattr(self, name) < 0:
                raise ValueError(f"AUVDesign.{name}: must be >= 0, got {getattr(self, name)}")

    def replace(self, **changes) -> "AUVDesign":
        return dataclasses.replace(self, **changes)

    # ---- derived geometry ----------------------------------------------------------------
    @property
    def a(self) -> float:
        """Hull semi-length, m."""
        return 0.5 * self.length_m

    @property
    def b(self) -> float:
        """Hull radius, m."""
        return 0.5 * self.diameter_m

    @property
    def hinge_x_m(self) -> float:
        """Stern-plane shaft position (FRD x rel. CB), m."""
        return self.plane_station * self.a

    def hull_radius_at(self, x_m: float) -> float:
        """Radius of the spheroid at station x (m)."""
        return self.b * float(np.sqrt(max(0.0, 1.0 - (x_m / self.a) ** 2)))

    @property
    def plane_semithickness_m(self) -> float:
        return self.plane_thickness_ratio * self.plane_semichord_m

    @property
    def plane_centre_x_m(self) -> float:
        """Centre of each plane half (mid-chord), m: a quarter chord aft of the shaft."""
        return self.hinge_x_m - 0.5 * self.plane_semichord_m

    @property
    def plane_offset_y_m(self) -> float:
        """Lateral offset of each plane half's centre (and vertical one of each fin), m."""
        return self.hull_radius_at(self.hinge_x_m) + self.plane_semispan_m

    def volume_m3(self) -> float:
        """Hull displaced volume (the fins' is neglected, as in the vehicle), m^3."""
        return 4.0 / 3.0 * np.pi * self.a * self.b * self.b

    def plane_half_mass_kg(self) -> float:
        """One plane half: an aluminium elliptic plate of mean thickness
        ``PLANE_PLATE_THICKNESS_OVER_CHORD`` x chord, kg (not the fluid ellipsoid's thickness)."""
        return (PLANE_MATERIAL_DENSITY * np.pi * self.plane_semichord_m * self.plane_semispan_m
                * self.plane_plate_thickness_m)

    @property
    def plane_plate_thickness_m(self) -> float:
        """Structural thickness of the plane halves, m."""
        return PLANE_PLATE_THICKNESS_OVER_CHORD * 2.0 * self.plane_semichord_m

    def kutta_coefficient(self, cl_alpha: float, semi_axes: Sequence[float]) -> float:
        """MuJoCo Kutta coefficient that gives lift slope ``cl_alpha`` (per rad, planform pi a s)
        for flow along axis 0 and incidence in the (0, 2) plane of an ellipsoid (a, s, c).

        Small-angle Kutta lift of the ellipsoid model: ``L = C_K rho pi s (a^2 - c^2)/c U^2 alpha``
        (module docstring), so ``C_K = cl_alpha a c / (2 (a^2 - c^2))``.  Beyond
        ``alpha ~ c/a`` the model's lift slope falls to ``2 C_K`` (see models/auv_ellipsoid/README.md).
        """
        a, _s, c = (float(v) for v in semi_axes)
        return cl_alpha * a * c / (2.0 * (a * a - c * c))

    def fluidcoefs(self) -> dict[str, tuple[float, float, float, float, float]]:
        """MJCF ``fluidcoef`` of the hull, fin and plane classes."""
        a, b = self.a, self.b
        hull_k = 0.5 * b * b * self.hull_cn_alpha / (a * a - b * b)  # pi b^2/2 C_Na = C_K pi (a^2-b^2)
        cs = (self.plane_semichord_m, self.plane_semispan_m, self.plane_semithickness_m)
        plane_k = self.kutta_coefficient(self.plane_cl_alpha, cs)
        # zero-incidence drag rho pi s (C_b c + C_s (a - c)) = 1/2 rho C_D0 pi a s  (A_max = pi a s)
        r = self.plane_thickness_ratio
        blunt_p = 0.5 * self.plane_cd0 / r - self.plane_cf * (1.0 / r - 1.0)
        if blunt_p < 0:
            raise ValueError(f"AUVDesign.plane_cd0: {self.plane_cd0} is below the friction drag of "
                             f"plane_cf = {self.plane_cf} at thickness ratio {r}")
        return {
            "hull": (0.5 * self.hull_cd0, 0.0, 0.175, hull_k, 0.0),
            "fin": (blunt_p, self.plane_cf, 1.5, plane_k, 0.0),
            "plane": (blunt_p, self.plane_cf, 1.5, plane_k, 0.0),
        }

    def geometry(self, density_kgm3: float = 1025.0, gravity_mps2: float = 9.81,
                 viscosity: float = 0.00122) -> VehicleGeometry:
        """The analytic model's inputs for this design (no MuJoCo involved)."""
        rho = float(density_kgm3)
        coefs = self.fluidcoefs()
        a, b = self.a, self.b
        c_p, s_p, t_p = self.plane_semichord_m, self.plane_semispan_m, self.plane_semithickness_m
        x_p, y_p = self.plane_centre_x_m, self.plane_offset_y_m
        mA_h, IA_h = ellipsoid_virtual_inertia((a, b, b))
        mA_p, IA_p = ellipsoid_virtual_inertia((c_p, s_p, t_p))
        mA_f, IA_f = ellipsoid_virtual_inertia((c_p, t_p, s_p))
        vec = np.array                    # FluidEllipsoid's fields are arrays (it copies them)
        geoms = [FluidEllipsoid("hull", vec((a, b, b)), vec((0.0, 0.0, 0.0)), vec(coefs["hull"]),
                                rho * mA_h, rho * IA_h)]
        for name, z in (("fin_top", -y_p), ("fin_bottom", y_p)):
            geoms.append(FluidEllipsoid(name, vec((c_p, t_p, s_p)), vec((x_p, 0.0, z)), vec(coefs["fin"]),
                                        rho * mA_f, rho * IA_f))
        hinge = vec((self.hinge_x_m, 0.0, 0.0))
        # hinge about MuJoCo body +y = FRD -y (auvsim.plant.frames): plane_sign = -1
        for name, y in (("plane_port", -y_p), ("plane_stbd", y_p)):
            geoms.append(FluidEllipsoid(name, vec((c_p, s_p, t_p)), vec((x_p, y, 0.0)), vec(coefs["plane"]),
                                        rho * mA_p, rho * IA_p, plane_sign=-1, hinge_position_m=hinge))
        m_tot = rho * self.volume_m3()
        m_pl = 2.0 * self.plane_half_mass_kg()
        if m_pl >= m_tot:
            raise ValueError("AUVDesign: the plane outweighs the displacement")
        m_h = m_tot - m_pl
        # whole-vehicle CG at (xg, 0, bg) FRD: hull CG carries the offset of the plane's mass
        x_h = (m_tot * self.xg_m - m_pl * x_p) / m_h
        z_h = (m_tot * self.bg_m) / m_h
        iyy_h = m_h * (self.k_pitch_over_length * self.length_m) ** 2
        iyy_plane_own = 2.0 * self.plane_half_mass_kg() * (c_p * c_p / 4.0 + self.plane_plate_thickness_m ** 2 / 12.0)
        iyy = iyy_h + m_h * (x_h * x_h + z_h * z_h) + iyy_plane_own + m_pl * x_p * x_p
        rigid = RigidBodyLongitudinal(mass_kg=m_tot, cg_m=(self.xg_m, 0.0, self.bg_m),
                                      iyy_o_kgm2=iyy, buoyancy_N=m_tot * gravity_mps2,
                                      cb_m=(0.0, 0.0, 0.0), gravity_mps2=gravity_mps2)
        return VehicleGeometry(rigid=rigid, geoms=tuple(geoms), added_mass_wq=lumped_added_mass_wq(geoms),
                               density_kgm3=rho, viscosity=float(viscosity))

    def mjcf_values(self) -> dict[str, Any]:
        """Every MJCF number this design sets, keyed by element/attribute (see
        :func:`~auvsim.plant.calibration.mjcf_edit.apply_design`)."""
        rho = 1025.0
        m_tot = rho * self.volume_m3()
        m_half = self.plane_half_mass_kg()
        m_pl = 2.0 * m_half
        m_h = m_tot - m_pl
        c_p, s_p, t_p = self.plane_semichord_m, self.plane_semispan_m, self.plane_semithickness_m
        x_p = self.plane_centre_x_m
        y_p = self.plane_offset_y_m
        x_h = (m_tot * self.xg_m - m_pl * x_p) / m_h
        z_h_up = -(m_tot * self.bg_m) / m_h
        iyy_h = m_h * (self.k_pitch_over_length * self.length_m) ** 2
        ixx_h = 0.4 * m_h * self.b ** 2
        # elliptic plates of the structural thickness (the thickness term keeps A + B > C)
        th2 = self.plane_plate_thickness_m ** 2 / 12.0
        pl_ixx = 2.0 * (m_half * (s_p ** 2 / 4.0 + th2) + m_half * y_p ** 2)
        pl_iyy = 2.0 * m_half * (c_p ** 2 / 4.0 + th2)
        pl_izz = 2.0 * (m_half * (c_p ** 2 + s_p ** 2) / 4.0 + m_half * y_p ** 2)
        return {
            "hull.size": (self.a, self.b, self.b),
            "hull.inertial.pos": (x_h, 0.0, z_h_up),
            "hull.inertial.mass": m_h,
            "hull.inertial.diaginertia": (ixx_h, iyy_h, iyy_h),
            "fin.size": (c_p, t_p, s_p),
            "plane.size": (c_p, s_p, t_p),
            "fin_top.pos": (x_p, 0.0, y_p),
            "fin_bottom.pos": (x_p, 0.0, -y_p),
            "stern_plane.body.pos": (self.hinge_x_m, 0.0, 0.0),
            "stern_plane.inertial.pos": (-0.5 * c_p, 0.0, 0.0),
            "stern_plane.inertial.mass": m_pl,
            "stern_plane.inertial.diaginertia": (pl_ixx, pl_iyy, pl_izz),
            "plane_port.pos": (-0.5 * c_p, y_p, 0.0),
            "plane_stbd.pos": (-0.5 * c_p, -y_p, 0.0),
            "thruster.pos": (-self.a, 0.0, 0.0),
            "fluidcoef": self.fluidcoefs(),
        }



def actuator_sizing(design: AUVDesign, max_speed_mps: float = 7.0, density_kgm3: float = 1025.0,
                    viscosity: float = 0.00122, kp_per_hinge_stiffness: float = 200.0,
                    servo_kp0: float = 100.0) -> dict[str, float]:
    """Thruster range and servo strength a design needs up to ``max_speed_mps``.

    Returns ``thrust_max_N`` = 1.5 x the axial drag at ``max_speed_mps`` (sum of the geoms'
    ``D U^2 + D_lin U``), ``hinge_stiffness_Nm_rad`` = the plane's Kutta-lift hinge moment per
    rad at that speed (lift at the half-chord centres, a quarter chord aft of the shaft), and
    ``servo_scale`` so that the servo kp is ``kp_per_hinge_stiffness`` times that (servo droop
    0.5 % of the angle; a geared fin actuator is far stiffer than the flow), never below 1
    (relative to ``servo_kp0``). A softer servo lets the plane turn under hydrodynamic hinge
    moments, which the lumped added-mass term (plane at delta = 0) does not follow.
    """
    geo = design.geometry(density_kgm3, 9.81, viscosity)
    U = float(max_speed_mps)
    drag = 0.0
    k_plane = 0.0
    for g in geo.geoms:
        t = geom_terms(g, U, density_kgm3, viscosity)
        drag += t["D"] * U * U + t["D_lin"] * U
        if g.plane_sign:
            k_plane += t["K"] * U * U * abs(g.position_m[0] - g.hinge_position_m[0])
    scale = max(1.0, kp_per_hinge_stiffness * k_plane / servo_kp0)
    return {"thrust_max_N": 1.5 * drag, "hinge_stiffness_Nm_rad": k_plane, "servo_scale": scale}

