"""The USV's MAVLink face: HEARTBEAT (MAV_TYPE_SURFACE_BOAT), telemetry, arm/disarm, its station.

The USV has no mission of its own (it follows the UUV): MISSION_REQUEST_LIST answers
0 items and an upload is refused with MAV_MISSION_DENIED. COMMAND_LONG handled:
COMPONENT_ARM_DISARM (disarmed = thrusters off), REQUEST_MESSAGE (AUTOPILOT_VERSION, PROTOCOL_VERSION and
AVAILABLE_MODES among them), REQUEST_AUTOPILOT_CAPABILITIES, DO_SET_MODE / DO_SET_STANDARD_MODE (modes.py: only
Follow is a user's), DO_REPOSITION (param5/6 latitude/longitude, deg: keep station there while the UUV is within
station_range_m of it; float32 degrees, so to ~0.5 m; as COMMAND_INT, x/y in 1e-7 deg, QGroundControl's form, to
1 cm) and DO_FOLLOW (no station: follow the UUV); others UNSUPPORTED. HEARTBEAT custom_mode: the index of the
follower's state in coopnav.mavlink.CUSTOM_MODES["usv"]. Its parameters: params.py.
"""

from __future__ import annotations

import math

from coopnav import telemetry
from coopnav.geoframe import GeoFrame, map_point
from coopnav.mavlink import COMP_AUTOPILOT, CUSTOM_MODES, LINK_VEHICLE, MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2
from coopnav.mavlink_extra import protocol_version
from coopnav.mavlink_modes import MAVLINK_MSG_ID_AVAILABLE_MODES, available_modes, mode_asked
from coopnav.mavlink_params import ParamServer

from .core import FollowerCore
from .modes import MODES
from .params import PARAMS

STATES = CUSTOM_MODES["usv"]
REJECTIONS = ("bad_data", "truncated", "unknown", "unsigned", "bad_signature", "replayed", "stale")


class UsvMavlink:
    def __init__(self, follower: FollowerCore, geo: GeoFrame, key: bytes | None, sysid: int):
        self.f = follower
        self.geo = geo  # map <-> latitude/longitude of the telemetry
        self.sysid = sysid
        self.codec = MavlinkCodec(sysid, COMP_AUTOPILOT, key, LINK_VEHICLE, require_signed=key is not None)
        self.mav = self.codec.mav
        self.params = ParamServer(self.mav, follower.cfg, PARAMS, follower.retune)  # params.py

    def on_mavlink(self, data: bytes) -> bytes:
        out = []
        for msg in self.codec.parse(data):
            if getattr(msg, "target_system", 0) not in (0, self.sysid):
                continue
            src = (msg.get_srcSystem(), msg.get_srcComponent())
            kind = msg.get_type()
            if kind == "MISSION_REQUEST_LIST":
                out.append(self.mav.mission_count_encode(*src, 0, msg.mission_type))
            elif kind == "MISSION_COUNT":
                out.append(self.mav.mission_ack_encode(*src, mav2.MAV_MISSION_DENIED, msg.mission_type))
            elif kind == "MISSION_CLEAR_ALL":
                out.append(self.mav.mission_ack_encode(*src, mav2.MAV_MISSION_ACCEPTED, msg.mission_type))
            elif kind in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
                out += self.params.handle(msg)
            elif kind == "COMMAND_LONG":
                out += self._command(msg, src)
            elif kind == "COMMAND_INT":
                out.append(self._command_int(msg, src))
        return self.codec.pack_all(out)

    @property
    def rejected(self) -> int:
        return sum(self.codec.counters[r] for r in REJECTIONS)

    def _command(self, msg, src) -> list:
        def ack(result):
            return self.mav.command_ack_encode(msg.command, result, 0, 0, *src)

        if msg.command == mav2.MAV_CMD_COMPONENT_ARM_DISARM:
            self.f.armed = msg.param1 > 0.5
            return [ack(mav2.MAV_RESULT_ACCEPTED)]
        if msg.command == mav2.MAV_CMD_DO_REPOSITION:
            return [ack(self._reposition(msg.param5, msg.param6))]
        set_mode = msg.command in (mav2.MAV_CMD_DO_SET_MODE, mav2.MAV_CMD_DO_SET_STANDARD_MODE)
        if msg.command == mav2.MAV_CMD_DO_FOLLOW or (set_mode and mode_asked(MODES, msg) is not None):
            self.f.set_station(None)  # following: the only mode a user may ask for (the others are the follower's)
            return [ack(mav2.MAV_RESULT_ACCEPTED)]
        if set_mode:
            return [ack(mav2.MAV_RESULT_DENIED)]
        if msg.command == mav2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return [ack(mav2.MAV_RESULT_ACCEPTED), telemetry.autopilot_version(self.mav, self.sysid,
                                                                               telemetry.CAPABILITIES)]  # fmt: skip
        if msg.command == mav2.MAV_CMD_REQUEST_MESSAGE and msg.param1 == MAVLINK_MSG_ID_AVAILABLE_MODES:
            found = available_modes(MODES, int(msg.param2) if math.isfinite(msg.param2) else -1)
            return [ack(mav2.MAV_RESULT_ACCEPTED), *found] if found else [ack(mav2.MAV_RESULT_DENIED)]
        if msg.command == mav2.MAV_CMD_REQUEST_MESSAGE:
            wanted = int(msg.param1) if math.isfinite(msg.param1) else -1
            found = [m for m in self._all_messages() if m.get_msgId() == wanted]
            return [ack(mav2.MAV_RESULT_ACCEPTED), *found] if found else [ack(mav2.MAV_RESULT_UNSUPPORTED)]
        return [ack(mav2.MAV_RESULT_UNSUPPORTED)]

    def _command_int(self, msg, src):
        result = mav2.MAV_RESULT_UNSUPPORTED
        if msg.command == mav2.MAV_CMD_DO_REPOSITION:
            result = self._reposition(msg.x * 1e-7, msg.y * 1e-7)
        return self.mav.command_ack_encode(msg.command, result, 0, 0, *src)

    def _reposition(self, lat_deg: float, lon_deg: float) -> int:
        """The station at a latitude/longitude (to the map through the scenario's frame); DENIED if none."""
        station = map_point(self.geo, lat_deg, lon_deg)
        if station is None:
            return mav2.MAV_RESULT_DENIED
        self.f.set_station(station)
        return mav2.MAV_RESULT_ACCEPTED

    def _state(self) -> telemetry.VehicleState | None:
        f = self.f
        if f.pos is None or f.yaw is None:
            return None
        t = f.pos_t or 0.0
        return telemetry.VehicleState(t, f.pos[0], f.pos[1], 0.0, f.attitude[0], f.attitude[1], f.yaw,
                                      (f.vel[0], f.vel[1], 0.0), (0.0, 0.0, f.yaw_rate))  # fmt: skip

    def _heartbeat(self):
        status = mav2.MAV_STATE_ACTIVE if self.f.armed else mav2.MAV_STATE_STANDBY
        mode = STATES.index(self.f.state) if self.f.state in STATES else 0
        return telemetry.heartbeat(self.mav, mav2.MAV_TYPE_SURFACE_BOAT, self.f.armed,
                                   self.f.armed and self.f.state in ("follow", "seek", "station"), mode, status)  # fmt: skip

    def _sys_status(self):
        s = telemetry.SENSORS
        battery = s["battery"] if self.f.battery else 0
        present = s["ahrs"] | s["gnss"] | s["position"] | s["motors"] | battery
        healthy = present if self.f.pos is not None and self.f.yaw is not None else s["motors"] | battery
        return telemetry.sys_status(self.mav, present, healthy, self.rejected, battery=self.f.battery)

    def _all_messages(self) -> list:
        state = self._state()
        pos = telemetry.position_messages(self.mav, state, self.geo) if state else []
        return [self._heartbeat(), self._sys_status(), *pos,
                telemetry.autopilot_version(self.mav, self.sysid, telemetry.CAPABILITIES), protocol_version()]  # fmt: skip

    def heartbeat_frames(self) -> bytes:
        battery = [telemetry.battery_status(self.mav, self.f.battery)] if self.f.battery else []
        return self.codec.pack_all([self._heartbeat(), self._sys_status(), *battery])

    def telemetry_frames(self) -> bytes:
        state = self._state()
        return self.codec.pack_all(telemetry.position_messages(self.mav, state, self.geo)) if state else b""
