"""MAVLink telemetry both vehicles send: HEARTBEAT, SYS_STATUS, ATTITUDE, LOCAL/GLOBAL position.

Built from a vehicle's own navigation estimate (never ground truth). Positions are
local NED in the map frame; GLOBAL_POSITION_INT converts them with the scenario's map frame
(coopnav.geoframe) with altitude = -depth (the sea surface is 0 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from coopnav.geoframe import GeoFrame
from coopnav.mavlink import mavlink2 as mav2

SENSORS = {
    "ahrs": mav2.MAV_SYS_STATUS_AHRS | mav2.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav2.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
    "depth": mav2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
    "gnss": mav2.MAV_SYS_STATUS_SENSOR_GPS,
    "position": mav2.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | mav2.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL,
    "motors": mav2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS,
}


@dataclass
class VehicleState:
    t_s: float
    north: float
    east: float
    depth: float  # m, positive down (0 for a surface vessel)
    roll: float
    pitch: float
    yaw: float
    vel_ned: tuple[float, float, float]  # m/s, map frame
    rates: tuple[float, float, float]  # body angular rates p, q, r (rad/s)


def heartbeat(mav, mav_type: int, armed: bool, auto: bool, custom_mode: int, system_status: int):
    base = mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    base |= mav2.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
    base |= mav2.MAV_MODE_FLAG_AUTO_ENABLED if auto else 0
    return mav.heartbeat_encode(mav_type, mav2.MAV_AUTOPILOT_GENERIC, base, custom_mode, system_status, 3)


def sys_status(mav, present: int, healthy: int, errors_comm: int, drop_rate_cpct: int = 0):
    return mav.sys_status_encode(present, present, healthy, 0, 65535, -1, -1, drop_rate_cpct,
                                 min(65535, errors_comm), 0, 0, 0, 0)  # fmt: skip


def _ms(t_s: float) -> int:
    return int(t_s * 1000) & 0xFFFFFFFF


def attitude(mav, s: VehicleState):
    return mav.attitude_encode(_ms(s.t_s), s.roll, s.pitch, s.yaw, *s.rates)


def local_position(mav, s: VehicleState):
    return mav.local_position_ned_encode(_ms(s.t_s), s.north, s.east, s.depth, *s.vel_ned)


def global_position(mav, s: VehicleState, frame: GeoFrame):
    lat, lon = frame.to_geodetic(s.north, s.east)
    alt_mm = int(round(-s.depth * 1000))
    vx, vy, vz = (int(max(-32768, min(32767, round(v * 100)))) for v in s.vel_ned)
    hdg = int(round(math.degrees(s.yaw % (2 * math.pi)) * 100)) % 36000
    return mav.global_position_int_encode(_ms(s.t_s), int(round(lat * 1e7)), int(round(lon * 1e7)),
                                          alt_mm, alt_mm, vx, vy, vz, hdg)  # fmt: skip


def position_messages(mav, s: VehicleState, frame: GeoFrame) -> list:
    return [attitude(mav, s), local_position(mav, s), global_position(mav, s, frame)]
