"""The autopilot's MAVLink commands (a mixin of AutopilotCore: its state, no I/O).

COMMAND_LONG handled (each answered with COMMAND_ACK): COMPONENT_ARM_DISARM, MISSION_START
(param1 = first item), DO_PAUSE_CONTINUE, DO_FLIGHTTERMINATION, NAV_RETURN_TO_LAUNCH, DO_SET_HOME
(param1 1 = here, 0 = param5/6 latitude/longitude; as COMMAND_INT x/y in 1e-7 deg), GET_HOME_POSITION,
REQUEST_MESSAGE (param1 = HEARTBEAT, SYS_STATUS, ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT,
MISSION_CURRENT, HOME_POSITION, HIGH_LATENCY2, AUTOPILOT_VERSION, PROTOCOL_VERSION: all of it in one frame, for a
request through the modem; AVAILABLE_MODES with param2 the mode's index from 1, 0 for all: coopnav/mavlink_modes.py),
REQUEST_AUTOPILOT_CAPABILITIES, DO_SET_MODE / DO_SET_STANDARD_MODE (a mode of modes.py, by the command that enters
it), CONTROL_HIGH_LATENCY (param1 1 / 0: the periodic reports up the modem on / off; what QGroundControl sends when
a link marked high latency becomes, or stops being, the vehicle's first link).
"""

from __future__ import annotations

import math

from coopnav import telemetry
from coopnav.geoframe import map_point
from coopnav.mavlink import COMP_AUTOPILOT, CUSTOM_MODES
from coopnav.mavlink import mavlink2 as mav2
from coopnav.mavlink_extra import MAVLINK_MSG_ID_PROTOCOL_VERSION, protocol_version
from coopnav.mavlink_modes import MAVLINK_MSG_ID_AVAILABLE_MODES, available_modes, mode_asked

from .modes import MODES, entering_command

CAPABILITIES = (telemetry.CAPABILITIES | mav2.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
                | mav2.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION)  # fmt: skip


class AutopilotCommands:
    def _ack(self, msg, result: int):
        return self.mav.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())

    def _command(self, msg) -> list:
        c, p1 = msg.command, msg.param1
        R = mav2
        if c == R.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = p1 > 0.5
            if not self.armed and self.mode in ("mission", "hold", "return"):
                self.mode, self.executor, self.ret = "idle", None, None
            return [self._ack(msg, R.MAV_RESULT_ACCEPTED)]
        if c == R.MAV_CMD_MISSION_START:
            if not self.armed or not self.server.waypoints:
                return [self._ack(msg, R.MAV_RESULT_DENIED)]
            first = int(p1) if math.isfinite(p1) and p1 > 0 else 0
            self._start_at = next((i for i, w in enumerate(self.server.waypoints) if w.seq >= first), 0)
            self.mode, self.executor, self.ret = "mission", None, None
            self.ctrl.reset()
            return [self._ack(msg, R.MAV_RESULT_ACCEPTED)]
        if c == R.MAV_CMD_DO_PAUSE_CONTINUE:  # idempotent: a resend whose first answer was lost is accepted again
            if p1 > 0.5 and self.mode == "hold" and (self.executor is not None or self._start_at is not None):
                self.mode = "mission"
            elif p1 <= 0.5 and self.mode == "mission":
                self.mode = "hold"
            elif (p1 > 0.5) != (self.mode == "mission") or self.mode not in ("mission", "hold"):
                return [self._ack(msg, R.MAV_RESULT_DENIED)]
            return [self._ack(msg, R.MAV_RESULT_ACCEPTED)]
        if c == R.MAV_CMD_DO_FLIGHTTERMINATION:
            if p1 <= 0.5:
                return [self._ack(msg, R.MAV_RESULT_DENIED)]
            if self.mode != "abort":  # a resend keeps the item the first one interrupted
                self._abort_here(self.nav)
            return [self._ack(msg, R.MAV_RESULT_ACCEPTED)]
        if c == R.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            if not self.armed or self.home_ne is None or self.nav is None:  # after an abort too: the operator's call
                return [self._ack(msg, R.MAV_RESULT_DENIED)]
            if self.mode != "return":
                self._start_return(self.nav, "command")
            return [self._ack(msg, R.MAV_RESULT_ACCEPTED)]
        if c == R.MAV_CMD_DO_SET_HOME:
            return self._set_home(msg, msg.param5, msg.param6)
        if c == R.MAV_CMD_GET_HOME_POSITION:
            if self.home_ne is None:
                return [self._ack(msg, R.MAV_RESULT_DENIED)]
            return [self._ack(msg, R.MAV_RESULT_ACCEPTED), self._home_position()]
        if c == R.MAV_CMD_CONTROL_HIGH_LATENCY:  # answers to requests and commands go up the modem either way
            if p1 not in (0.0, 1.0):
                return [self._ack(msg, R.MAV_RESULT_DENIED)]
            self.acoustic_reports_on = p1 == 1.0
            return [self._ack(msg, R.MAV_RESULT_ACCEPTED)]
        if c == R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:  # the older way to ask (ArduPilot answers it too)
            return [self._ack(msg, R.MAV_RESULT_ACCEPTED), *self._requested(mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION)]
        if c in (R.MAV_CMD_DO_SET_MODE, R.MAV_CMD_DO_SET_STANDARD_MODE):
            return [self._ack(msg, self._set_mode(msg))]
        if c == R.MAV_CMD_REQUEST_MESSAGE and p1 == MAVLINK_MSG_ID_AVAILABLE_MODES:  # param2: which (0: all)
            out = available_modes(MODES, int(msg.param2) if math.isfinite(msg.param2) else -1)
            return [self._ack(msg, R.MAV_RESULT_ACCEPTED), *out] if out else [self._ack(msg, R.MAV_RESULT_DENIED)]
        if c == R.MAV_CMD_REQUEST_MESSAGE:
            out = self._requested(int(p1) if math.isfinite(p1) else -1)
            if out is None:
                return [self._ack(msg, R.MAV_RESULT_UNSUPPORTED)]
            return [self._ack(msg, R.MAV_RESULT_ACCEPTED), *out]
        return [self._ack(msg, R.MAV_RESULT_UNSUPPORTED)]

    def _set_mode(self, msg) -> int:
        """DO_SET_MODE / DO_SET_STANDARD_MODE: the result of the command that enters the mode asked for (modes.py);
        DENIED for a mode the UUV enters by itself or none of its modes."""
        mode = mode_asked(MODES, msg)
        if mode is None:
            return mav2.MAV_RESULT_DENIED
        name = CUSTOM_MODES["uuv"][mode.custom_mode]
        if name == self.mode:
            return mav2.MAV_RESULT_ACCEPTED
        resume = self.ret.resume_seq if self.mode == "return" and self.ret is not None else self.abort_resume_seq
        command, param1 = entering_command(name, self.mode, resume)
        inner = self.mav.command_long_encode(self.cfg.sysid, COMP_AUTOPILOT, command, 0, param1, 0, 0, 0, 0, 0, 0)
        return self._command(inner)[0].result

    def _command_int(self, msg) -> list:
        if msg.command == mav2.MAV_CMD_DO_SET_HOME:
            return self._set_home(msg, msg.x * 1e-7, msg.y * 1e-7)
        return [self._ack(msg, mav2.MAV_RESULT_UNSUPPORTED)]

    def _map_point(self, lat_deg: float, lon_deg: float) -> tuple[float, float] | None:
        ne = map_point(self.geo, lat_deg, lon_deg)
        return ne if ne is not None and math.hypot(*ne) <= self.cfg.limits.max_range_m else None

    def _set_home(self, msg, lat_deg: float, lon_deg: float) -> list:
        """DO_SET_HOME (param1 1: here, 0: lat_deg/lon_deg): home moved (a return under way sets out again for the
        nearest of home and the rally points); DENIED without a usable point."""
        home_ne = None
        if msg.param1 == 1.0 and self.nav is not None:
            home_ne = (self.nav.north, self.nav.east)
        elif msg.param1 == 0.0:
            home_ne = self._map_point(lat_deg, lon_deg)
        if home_ne is None:
            return [self._ack(msg, mav2.MAV_RESULT_DENIED)]
        self.home_ne = home_ne
        if self.ret is not None and self.nav is not None:
            self._start_return(self.nav, self.ret.reason, self.ret.seq)
        return [self._ack(msg, mav2.MAV_RESULT_ACCEPTED), self._home_position()]

    def _home_position(self):
        """HOME_POSITION: home on the sea surface (altitude 0), in latitude/longitude and the map's NED."""
        north, east = self.home_ne
        lat, lon = self.geo.to_geodetic(north, east)
        t_us = round((self.nav.t_s if self.nav else 0.0) * 1e6)
        return self.mav.home_position_encode(round(lat * 1e7), round(lon * 1e7), 0, north, east, 0.0,
                                             [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, t_us)  # fmt: skip

    def _requested(self, msg_id: int):
        t = self.nav.t_s if self.nav else 0.0
        if msg_id == mav2.MAVLINK_MSG_ID_HEARTBEAT:
            return [self._heartbeat()]
        if msg_id == mav2.MAVLINK_MSG_ID_SYS_STATUS:
            return [self._sys_status(t)]
        if msg_id == mav2.MAVLINK_MSG_ID_MISSION_CURRENT:
            return [self._mission_current()]
        if msg_id == mav2.MAVLINK_MSG_ID_HOME_POSITION and self.home_ne is not None:
            return [self._home_position()]
        if msg_id == mav2.MAVLINK_MSG_ID_HIGH_LATENCY2 and self.nav is not None:
            return [self._high_latency2(t)]
        if msg_id == mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return [telemetry.autopilot_version(self.mav, self.cfg.sysid, CAPABILITIES)]
        if msg_id == MAVLINK_MSG_ID_PROTOCOL_VERSION:
            return [protocol_version()]
        pos = {mav2.MAVLINK_MSG_ID_ATTITUDE: 0, mav2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1,
               mav2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 2}  # fmt: skip
        if msg_id in pos and self.nav is not None:
            return [telemetry.position_messages(self.mav, self._vehicle_state(), self.geo)[pos[msg_id]]]
        return None
