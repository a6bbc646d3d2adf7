"""coopnav/high_latency.py: a HIGH_LATENCY2's fields from a vehicle's estimate, in MAVLink's units, and what a
HEARTBEAT would have said read back from it."""

from __future__ import annotations

import math

from coopnav import high_latency
from coopnav.geoframe import TangentPlane, map_point
from coopnav.mavlink import MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2
from coopnav.telemetry import VehicleState


def packed_and_parsed(msg):
    codec = MavlinkCodec(1, 1, None, require_signed=False)
    (m,) = codec.parse(codec.pack(msg))
    return m


def test_the_fields_are_the_estimates_in_mavlinks_units_and_the_heartbeat_survives_the_int8_fields():
    frame = TangentPlane((39.5, 2.6))
    codec = MavlinkCodec(1, 1, None, require_signed=False)
    # 30 m down, heading east (yaw 90 deg), 1.5 m/s east, rising at 0.25 m/s
    s = VehicleState(1234.567, 100.0, -40.0, 30.4, 0.0, 0.0, math.pi / 2, (0.0, 1.5, -0.25), (0.0, 0.0, 0.0))
    base = mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav2.MAV_MODE_FLAG_SAFETY_ARMED | mav2.MAV_MODE_FLAG_AUTO_ENABLED
    target = high_latency.Target(100.0 + 300.0, -40.0 + 400.0, 12.0)  # 500 m away, bearing atan2(400, 300)
    m = packed_and_parsed(high_latency.high_latency2(
        codec.mav, s, frame, mav_type=mav2.MAV_TYPE_SUBMARINE, base_mode=base, custom_mode=3,
        system_status=mav2.MAV_STATE_CRITICAL, wp_num=7, target=target, speed_sp_mps=1.2, battery_pct=41.6,
        failure_flags=mav2.HL_FAILURE_FLAG_BATTERY,
    ))  # fmt: skip
    assert m.get_type() == "HIGH_LATENCY2" and len(m.get_msgbuf()) <= 66  # 10 + 41 (custom2 0 cut) + 2 + 13 signed
    assert m.timestamp == 1234567 and m.altitude == -30 and m.target_altitude == -12
    north, east = map_point(frame, m.latitude / 1e7, m.longitude / 1e7)
    assert abs(north - 100.0) < 0.02 and abs(east + 40.0) < 0.02
    assert m.heading == 45  # 90 deg in 2-degree units
    assert m.target_heading == round(math.degrees(math.atan2(400, 300)) / 2) and m.target_distance == 50
    assert m.groundspeed == m.airspeed == 8 and m.airspeed_sp == 6  # 1.5 and 1.2 m/s in 0.2 m/s
    assert m.climb_rate == 2 or m.climb_rate == 3  # 0.25 m/s up in dm/s
    assert m.battery == 42 and m.wp_num == 7 and m.failure_flags == mav2.HL_FAILURE_FLAG_BATTERY
    beat = high_latency.heartbeat_fields(m)
    assert (beat.type, beat.custom_mode, beat.base_mode, beat.system_status) == (
        mav2.MAV_TYPE_SUBMARINE, 3, base, mav2.MAV_STATE_CRITICAL)  # base mode 0xD9 > 127 in an int8 and back
    t_s, lat, lon, depth = high_latency.position(m)
    assert (t_s, depth) == (1234.567, 30.0) and lat == m.latitude / 1e7


def test_no_target_no_battery_and_values_beyond_the_fields_range():
    codec = MavlinkCodec(1, 1, None, require_signed=False)
    s = VehicleState(5e6, 0.0, 0.0, 1e5, 0.0, 0.0, -0.1, (40.0, 40.0, 30.0), (0.0, 0.0, 0.0))
    m = packed_and_parsed(high_latency.high_latency2(
        codec.mav, s, TangentPlane((39.5, 2.6)), mav_type=mav2.MAV_TYPE_SUBMARINE, base_mode=0, custom_mode=0,
        system_status=mav2.MAV_STATE_STANDBY, wp_num=-1, target=None, speed_sp_mps=math.nan, battery_pct=None,
        failure_flags=0,
    ))  # fmt: skip
    assert m.battery == -1 and m.wp_num == 0 and m.target_distance == 0  # unknown battery as MAVLink spells it
    assert m.target_heading == m.heading == round(math.degrees(2 * math.pi - 0.1) / 2) % 180
    assert m.altitude == -32768 and m.groundspeed == 255 and m.climb_rate == -128 and m.airspeed_sp == 0
    assert m.timestamp == 5e9 % 2**32


def test_a_ground_stations_reading_of_it_names_the_failures_and_an_unknown_battery():
    from coopnav.gcs import report_status

    codec = MavlinkCodec(1, 1, None, require_signed=False)
    s = VehicleState(60.0, 0.0, 0.0, 12.0, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    m = packed_and_parsed(high_latency.high_latency2(
        codec.mav, s, TangentPlane((39.5, 2.6)), mav_type=mav2.MAV_TYPE_SUBMARINE,
        base_mode=mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode=5, system_status=mav2.MAV_STATE_CRITICAL,
        wp_num=4, target=None, speed_sp_mps=1.0, battery_pct=None,
        failure_flags=mav2.HL_FAILURE_FLAG_ESTIMATOR | mav2.HL_FAILURE_FLAG_OFFBOARD_LINK,
    ))  # fmt: skip
    r = report_status(m)
    assert (r["armed"], r["custom_mode"], r["mission_current"], r["battery_pct"], r["depth_m"]) == (False, 5, 4, None, 12.0)
    assert r["failures"] == ["estimate stale", "lost contact"] and r["estimate_s"] == 60.0
    assert r["system_status"] == mav2.MAV_STATE_CRITICAL
