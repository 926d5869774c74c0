"""The closed-form linearisation of the ellipsoid vehicle and its calibration to eq. 13.

One module per job:

* :mod:`.derivatives` - the closed form: MuJoCo's ellipsoid fluid model per geom -> the
  dimensional derivatives -> eq. 4 -> (A, B); and eq. 4 read backwards.
* :mod:`.geometry` - the closed form's inputs read from a compiled MuJoCo model.
* :mod:`.design` - the physical design of models/auv_ellipsoid/auv.xml as a record
  (geometry, masses, fluid coefficients, actuator sizing).
* :mod:`.mjcf_edit` - a design written into the MJCF by MjSpec.
* :mod:`.features` - what two marine models are compared by (entries, poles, frequency
  responses, row shares).
* :mod:`.fit` - a generic bounded multi-start least-squares fit.
* :mod:`.eq13_fit` - the calibration against eq. 13 (parameters, bounds, objective).
* :mod:`.study` - the calibration study of experiments/calibrate_vehicle.py (fits,
  confirmation in MuJoCo, off-nominal sweep, report).
"""

from auvsim.plant.calibration.derivatives import (
    FluidEllipsoid,
    HydroDerivatives,
    RigidBodyLongitudinal,
    ellipsoid_derivatives,
    ellipsoid_virtual_inertia,
    eq13_required_forces,
    geom_terms,
    longitudinal_derivatives,
    lumped_added_mass_wq,
    required_force_matrices,
    state_space_from_derivatives,
)
from auvsim.plant.calibration.design import (
    PLANE_MATERIAL_DENSITY,
    PLANE_PLATE_THICKNESS_OVER_CHORD,
    AUVDesign,
    actuator_sizing,
)
from auvsim.plant.calibration.eq13_fit import (
    CALIBRATION_FIXED,
    CALIBRATION_PARAMETERS,
    Calibration,
    calibrate,
    design_from_values,
    values_from_design,
)
from auvsim.plant.calibration.features import (
    ENTRY_NAMES,
    FEATURE_NAMES,
    IO_FREQUENCIES_RAD_S,
    calibration_features,
    char_poly,
    entries_of,
    frequency_responses,
    mismatch,
    row_shares,
    symlog,
)
from auvsim.plant.calibration.fit import FitParameter, FitResult, fit_least_squares
from auvsim.plant.calibration.geometry import VehicleGeometry, geometry_from_model
from auvsim.plant.calibration.mjcf_edit import apply_design, design_spec, write_design_scene

__all__ = [
    "AUVDesign", "CALIBRATION_FIXED", "CALIBRATION_PARAMETERS", "Calibration", "ENTRY_NAMES",
    "FEATURE_NAMES", "FitParameter", "FitResult", "FluidEllipsoid", "HydroDerivatives",
    "IO_FREQUENCIES_RAD_S", "PLANE_MATERIAL_DENSITY", "PLANE_PLATE_THICKNESS_OVER_CHORD",
    "RigidBodyLongitudinal", "VehicleGeometry", "actuator_sizing", "apply_design", "calibrate",
    "calibration_features", "char_poly", "design_from_values", "design_spec", "ellipsoid_derivatives",
    "ellipsoid_virtual_inertia", "entries_of", "eq13_required_forces", "fit_least_squares",
    "frequency_responses", "geom_terms", "geometry_from_model", "longitudinal_derivatives",
    "lumped_added_mass_wq", "mismatch", "required_force_matrices", "row_shares",
    "state_space_from_derivatives", "symlog", "values_from_design", "write_design_scene",
]
