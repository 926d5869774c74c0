"""The one check that an interval is a whole number of steps (control samples, physics
steps, sensor delays)."""

from __future__ import annotations

import math

#: Relative tolerance on the ratio interval / step (floating-point residue of decimal steps).
WHOLE_MULTIPLE_RTOL = 1e-9


def whole_multiple(interval_s: float, step_s: float) -> int | None:
    """``interval_s / step_s`` as an int when it is a whole number (within
    :data:`WHOLE_MULTIPLE_RTOL` of the ratio), else None. Both in seconds, ``step_s > 0``."""
    ratio = float(interval_s) / float(step_s)
    if not math.isfinite(ratio):
        return None
    n = round(ratio)
    if abs(ratio - n) > WHOLE_MULTIPLE_RTOL * max(1.0, abs(ratio)):
        return None
    return int(n)
