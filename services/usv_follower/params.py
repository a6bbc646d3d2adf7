"""The USV follower's MAVLink parameters (coopnav/mavlink_params.py): how it follows and keeps station, and its
controller gains, named as an ArduPilot Rover user would look for them. Each is read live from the config, except
the PID gains, which the follower copies (FollowerCore.retune)."""

from __future__ import annotations

from coopnav.mavlink_params import Param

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
    ("SPD_P", "speed.kp"), ("SPD_I", "speed.ki"), ("SPD_D", "speed.kd"), ("SPD_IMAX", "speed.i_limit"),
    ("HDG_P", "heading.kp"), ("HDG_I", "heading.ki"), ("HDG_D", "heading.kd"), ("HDG_IMAX", "heading.i_limit"),
)]  # fmt: skip
