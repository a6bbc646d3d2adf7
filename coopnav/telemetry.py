"""MAVLink telemetry both vehicles send: HEARTBEAT, SYS_STATUS, BATTERY_STATUS, ATTITUDE, LOCAL/GLOBAL position.

Built from a vehicle's own navigation estimate (never ground truth). LOCAL_POSITION_NED is the
map frame's; GLOBAL_POSITION_INT converts positions with the scenario's map frame
(coopnav.geoframe), altitude = -depth (the sea surface is 0 m). MAVLink's headings (ATTITUDE yaw,
GLOBAL_POSITION_INT hdg) and its global velocities are relative to true north: on a survey grid's map,
whose north is grid north, they are turned by the meridian convergence there (0 on the default plane).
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
    "battery": mav2.MAV_SYS_STATUS_SENSOR_BATTERY,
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


CAPABILITIES = (mav2.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mav2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mav2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)  # both vehicles


def autopilot_version(mav, uid: int, capabilities: int):
    """AUTOPILOT_VERSION: the protocols the vehicle speaks. QGroundControl asks for it first when it connects and,
    without an answer, takes a generic autopilot to speak none of MISSION_INT, COMMAND_INT or rally lists (its
    InitialConnectStateMachine). flight_sw_version is coopnav's version (major, minor, patch, type)."""
    from coopnav import __version__

    major, minor, patch = (int(x) for x in __version__.split(".")[:3])
    sw = (major << 24) | (minor << 16) | (patch << 8) | mav2.FIRMWARE_VERSION_TYPE_DEV
    return mav.autopilot_version_encode(capabilities, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18)


def sys_status(mav, present: int, healthy: int, errors_comm: int, drop_rate_cpct: int = 0, battery=None):
    """battery: the vehicle's latest BatterySample (None: unknown, as MAVLink spells it: UINT16_MAX, -1, -1)."""
    volts_mv, current_ca, remaining = (65535, -1, -1) if battery is None else _battery_fields(battery)
    return mav.sys_status_encode(present, present, healthy, 0, volts_mv, current_ca, remaining, drop_rate_cpct,
                                 min(65535, errors_comm), 0, 0, 0, 0)  # fmt: skip


def battery_usable(battery) -> bool:
    """A BatterySample whose voltage, current, consumption and charge are all finite (a vehicle reports no other)."""
    return all(math.isfinite(v) for v in (battery.voltage_v, battery.current_a, battery.consumed_wh,
                                          battery.remaining_pct))  # fmt: skip


def _battery_fields(battery) -> tuple[int, int, int]:
    """MAVLink's voltage (mV), current (cA) and charge left (%) of a BatterySample."""
    return min(65534, round(battery.voltage_v * 1000)), min(32767, round(battery.current_a * 100)), round(
        battery.remaining_pct)  # fmt: skip


def battery_status(mav, battery, time_remaining_s: int = 0, charge_state: int = mav2.MAV_BATTERY_CHARGE_STATE_UNDEFINED):
    """BATTERY_STATUS (what QGroundControl's battery indicator reads) of a BatterySample: the pack as one cell
    voltage entry (MAVLink allows the total in voltages[0] with the rest UINT16_MAX), consumed mAh and hJ;
    the vehicle's estimate of the time left (s, 0 = none) and its charge state (MAV_BATTERY_CHARGE_STATE)."""
    volts_mv, current_ca, remaining = _battery_fields(battery)
    consumed_mah = round(battery.consumed_wh / max(battery.voltage_v, 1e-3) * 1000)  # at the present voltage
    return mav.battery_status_encode(0, mav2.MAV_BATTERY_FUNCTION_ALL, mav2.MAV_BATTERY_TYPE_LION, 32767,
                                     [volts_mv] + [65535] * 9, current_ca, consumed_mah,
                                     round(battery.consumed_wh * 36), remaining, time_remaining=time_remaining_s,
                                     charge_state=charge_state)  # fmt: skip


def _ms(t_s: float) -> int:
    return int(t_s * 1000) & 0xFFFFFFFF


def true_yaw(s: VehicleState, convergence_rad: float) -> float:
    """The map-frame yaw as a true heading in (-pi, pi]."""
    return -math.remainder(-(s.yaw + convergence_rad), 2 * math.pi)


def attitude(mav, s: VehicleState, convergence_rad: float = 0.0):
    return mav.attitude_encode(_ms(s.t_s), s.roll, s.pitch, true_yaw(s, convergence_rad), *s.rates)


def local_position(mav, s: VehicleState):
    return mav.local_position_ned_encode(_ms(s.t_s), s.north, s.east, s.depth, *s.vel_ned)


def global_position(mav, s: VehicleState, frame: GeoFrame, convergence_rad: float = 0.0):
    lat, lon = frame.to_geodetic(s.north, s.east)
    alt_mm = int(round(-s.depth * 1000))
    c, sn = math.cos(convergence_rad), math.sin(convergence_rad)
    v_north, v_east = c * s.vel_ned[0] - sn * s.vel_ned[1], sn * s.vel_ned[0] + c * s.vel_ned[1]  # true axes
    vx, vy, vz = (int(max(-32768, min(32767, round(v * 100)))) for v in (v_north, v_east, s.vel_ned[2]))
    hdg = int(round(math.degrees(true_yaw(s, convergence_rad) % (2 * math.pi)) * 100)) % 36000
    return mav.global_position_int_encode(_ms(s.t_s), int(round(lat * 1e7)), int(round(lon * 1e7)),
                                          alt_mm, alt_mm, vx, vy, vz, hdg)  # fmt: skip


def position_messages(mav, s: VehicleState, frame: GeoFrame) -> list:
    convergence = frame.convergence_rad(s.north, s.east)
    return [attitude(mav, s, convergence), local_position(mav, s), global_position(mav, s, frame, convergence)]
