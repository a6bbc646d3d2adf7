"""HIGH_LATENCY2: MAVLink's one-message vehicle report for links that carry a few bytes a minute, what the UUV sends up
the acoustic modem while its radio is down.

One 67-byte signed frame says what HEARTBEAT, SYS_STATUS and GLOBAL_POSITION_INT said in ~145: the mode, the
position (degE7, as GLOBAL_POSITION_INT), altitude (whole metres, -depth), heading and the bearing and distance to the
target (2 deg, 10 m), speeds (0.2 m/s), the battery (%) and failure flags (HL_FAILURE_FLAG). On `harsh`'s 32-byte
frames that is three fragments instead of six, on `typical`'s 64 two instead of three. QGroundControl takes it as a
heartbeat (it creates and keeps the vehicle on it) and shows the mode, position and heading.
HIGH_LATENCY2 has no base mode nor system state: as ArduPilot does, custom0 carries the base mode (the armed bit:
QGroundControl reads it there for ArduPilot and otherwise assumes armed), and custom1 the MAV_STATE; both int8, so
read them with `heartbeat_fields`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from coopnav.geoframe import GeoFrame
from coopnav.mavlink import mavlink2 as mav2
from coopnav.telemetry import VehicleState, true_yaw

# The failure flags the UUV sets (services/uuv_autopilot/reports.py), as a ground station names them
FAILURE_NAMES = {mav2.HL_FAILURE_FLAG_ESTIMATOR: "estimate stale", mav2.HL_FAILURE_FLAG_BATTERY: "battery",
                 mav2.HL_FAILURE_FLAG_OFFBOARD_LINK: "lost contact", mav2.HL_FAILURE_FLAG_MISSION: "mission aborted"}  # fmt: skip


@dataclass(frozen=True)
class Target:
    north_m: float  # map frame, m
    east_m: float
    depth_m: float | None  # the depth it steers for (None: an altitude above the seafloor, or unknown)


def _clamp(v: float, lo: int, hi: int) -> int:
    return int(max(lo, min(hi, round(v)))) if math.isfinite(v) else lo


def _int8(v: int) -> int:
    """An unsigned byte in an int8_t field (as ArduPilot packs its base mode)."""
    return v - 256 if v > 127 else v


def _half_degrees(rad: float) -> int:
    return int(round(math.degrees(rad % (2 * math.pi)) / 2)) % 180


def high_latency2(mav, s: VehicleState, frame: GeoFrame, *, mav_type: int, base_mode: int, custom_mode: int,
                  system_status: int, wp_num: int, target: Target | None, speed_sp_mps: float,
                  battery_pct: float | None, failure_flags: int, throttle_pct: float = 0.0):  # fmt: skip
    """The HIGH_LATENCY2 of a vehicle's estimate `s` (map frame; headings converted to true north)."""
    lat, lon = frame.to_geodetic(s.north, s.east)
    convergence = frame.convergence_rad(s.north, s.east)
    heading = true_yaw(s, convergence)
    bearing, distance_m, target_alt = heading, 0.0, -s.depth
    if target is not None:
        dn, de = target.north_m - s.north, target.east_m - s.east
        bearing, distance_m = math.atan2(de, dn) + convergence, math.hypot(dn, de)
        target_alt = -target.depth_m if target.depth_m is not None else target_alt
    speed = math.hypot(s.vel_ned[0], s.vel_ned[1])
    return mav.high_latency2_encode(
        int(s.t_s * 1000) & 0xFFFFFFFF, mav_type, mav2.MAV_AUTOPILOT_GENERIC, custom_mode & 0xFFFF,
        int(round(lat * 1e7)), int(round(lon * 1e7)), _clamp(-s.depth, -32768, 32767),
        _clamp(target_alt, -32768, 32767), _half_degrees(heading), _half_degrees(bearing),
        _clamp(distance_m / 10, 0, 65535), _clamp(throttle_pct, 0, 100), _clamp(speed * 5, 0, 255),
        _clamp(speed_sp_mps * 5, 0, 255), _clamp(speed * 5, 0, 255), 0, 0, 255, 255, 0,
        _clamp(-s.vel_ned[2] * 10, -128, 127), -1 if battery_pct is None else _clamp(battery_pct, 0, 100),
        max(0, wp_num) & 0xFFFF, failure_flags & 0xFFFF, _int8(base_mode & 0xFF), _int8(system_status & 0xFF), 0,
    )  # fmt: skip


@dataclass(frozen=True)
class HeartbeatFields:
    type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int


def heartbeat_fields(m) -> HeartbeatFields:
    """What a HEARTBEAT would have said, from a HIGH_LATENCY2 packed by `high_latency2` (custom0, custom1)."""
    return HeartbeatFields(m.type, m.autopilot, m.custom0 & 0xFF, m.custom_mode, m.custom1 & 0xFF)


def position(m) -> tuple[float, float, float, float]:
    """(estimate's time s, latitude deg, longitude deg, depth m) of a HIGH_LATENCY2."""
    return m.timestamp / 1e3, m.latitude / 1e7, m.longitude / 1e7, -float(m.altitude)
