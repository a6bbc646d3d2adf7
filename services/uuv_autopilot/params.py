"""The UUV autopilot's MAVLink parameters (coopnav/mavlink_params.py): its guidance, failsafes, controller gains
and mission limits, named as an ArduPilot user would look for them. Each is read live from the config, except the
PID gains, which the controller copies (retune) and the cruise speed, acceptance radius and lookahead, which a
running mission copied (taken up by it too)."""

from __future__ import annotations

from coopnav.mavlink_params import Param, gains

PARAMS = [Param(name, path) for name, path in (
    ("CRUISE_SPEED", "cruise_speed_mps"),
    ("WP_RADIUS", "acceptance_radius_m"),
    ("LOS_LOOKAHEAD", "lookahead_m"),
    ("MIN_ALT", "min_altitude_m"),
    ("DEPTH_RATE_MAX", "max_vertical_rate_mps"),
    ("HOLD_RADIUS", "hold_radius_m"),
    ("SURFACE_RATE", "surfacing_rate_mps"),
    ("RTL_DEPTH", "return_depth_m"),
    ("RTL_NRG_MARGIN", "return_energy_margin"),
    ("BATT_ABORT_PCT", "battery_abort_pct"),
    ("BATT_RTL_PCT", "battery_return_pct"),
    ("BATT_RESERVE_PCT", "battery_return_reserve_pct"),
    ("LINK_LOSS_TIME", "link_loss_timeout_s"),
    ("NAV_TIMEOUT", "nav_timeout_s"),
    ("SPD_FF", "speed_ff"),
)] + gains("SPD", "speed") + gains("HDG", "heading") + gains("DEP", "depth") + [Param(name, path) for name, path in (
    ("MIS_MAX_ITEMS", "limits.max_items"),
    ("MIS_MAX_DEPTH", "limits.max_depth_m"),
    ("MIS_MIN_ALT", "limits.min_altitude_m"),
    ("MIS_MAX_RANGE", "limits.max_range_m"),
    ("MIS_MAX_SPEED", "limits.max_speed_mps"),
    ("MIS_MAX_RALLY", "limits.max_rally_points"),
)]  # fmt: skip
