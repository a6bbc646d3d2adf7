"""Which raw USBL measurements (UsblMeasurement) can become a fix.

One rule for usv_usbl, which makes the fixes, and the USV follower, which waits for the fix
of every ping that passes it.
"""

from __future__ import annotations

import math


def usable(valid: bool, slant_range_m: float, horizontal_angle_rad: float, vertical_angle_rad: float) -> bool:
    """A reply (valid) with finite range and angles and a positive range."""
    values = (slant_range_m, horizontal_angle_rad, vertical_angle_rad)
    return bool(valid) and all(math.isfinite(v) for v in values) and slant_range_m > 0
