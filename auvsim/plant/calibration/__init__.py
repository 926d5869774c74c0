"""The closed-form linearisation of the ellipsoid vehicle and its calibration to eq. 13."""

from auvsim.plant.calibration.derivatives import *  # noqa: F401,F403
from auvsim.plant.calibration.derivatives import __all__  # noqa: F401
