"""The USV follower's MAVLink parameters (coopnav/mavlink_params.py): how it follows and keeps station, and its
controller gains, named as an ArduPilot Rover user would look for them. Each is read live from the config, except
the PID gains, which the follower copies (FollowerCore.retune)."""

from __future__ import annotations

from coopnav.mavlink_params import Param, gains

PARAMS = [Param(name, path) for name, path in (
    ("FOLLOW_DIST", "standoff_m"),
    ("FOLLOW_OFS", "lateral_offset_m"),
    ("FOLLOW_WEAVE", "lateral_weave_period_s"),
    ("ORBIT_PERIOD", "orbit_period_s"),
    ("STATION_RANGE", "station_range_m"),
    ("USBL_RANGE", "max_range_m"),
    ("SPEED_MAX", "max_speed_mps"),
    ("ACCEL_MAX", "max_accel_mps2"),
    ("APPROACH_GAIN", "approach_gain"),
    ("FIX_TIMEOUT", "fix_timeout_s"),
    ("HOLD_RADIUS", "hold_radius_m"),
    ("LOS_LOOKAHEAD", "lookahead_m"),
)] + gains("SPD", "speed") + gains("HDG", "heading")  # fmt: skip
