"""The autopilot's reports: MAVLink telemetry, uuv/autopilot/status and the acoustic status packet (a mixin of
AutopilotCore: its state, no I/O). HEARTBEAT custom_mode = the mode's index in CUSTOM_MODES["uuv"]."""

from __future__ import annotations

import math

from coopnav import high_latency, telemetry, uuv_status
from coopnav.mavlink import CUSTOM_MODES
from coopnav.mavlink import mavlink2 as mav2

MODES = CUSTOM_MODES["uuv"]


class AutopilotReports:
    @property
    def radio_up(self) -> bool:
        """Whether the radio carries the reports and commands (radio_max_depth_m; before any estimate the UUV is on
        the surface, where it is launched)."""
        limit = self.cfg.radio_max_depth_m
        return limit is None or self.nav is None or self.nav.depth < limit

    def _vehicle_state(self) -> telemetry.VehicleState:
        n = self.nav
        cy, sy = math.cos(n.yaw), math.sin(n.yaw)
        vel = (cy * n.u - sy * n.v, sy * n.u + cy * n.v, n.w)  # level approximation of R * v_body
        return telemetry.VehicleState(n.t_s, n.north, n.east, n.depth, n.roll, n.pitch, n.yaw, vel, (0.0, 0.0, n.r))

    def _heartbeat(self):
        state = {"idle": mav2.MAV_STATE_STANDBY, "abort": mav2.MAV_STATE_CRITICAL, "complete": mav2.MAV_STATE_STANDBY}
        if self.ret is not None and self.ret.reason in ("battery", "link"):  # a failsafe's return
            state["return"] = mav2.MAV_STATE_CRITICAL
        status = state.get(self.mode, mav2.MAV_STATE_ACTIVE) if self.armed else mav2.MAV_STATE_STANDBY
        return telemetry.heartbeat(self.mav, mav2.MAV_TYPE_SUBMARINE, self.armed, self.mode in ("mission", "return"),
                                   MODES.index(self.mode), status)  # fmt: skip

    def _sys_status(self, t_s: float):
        s = telemetry.SENSORS
        present = s["ahrs"] | s["depth"] | s["position"] | s["motors"] | (s["battery"] if self.battery else 0)
        fresh = self.nav is not None and t_s - self.nav.t_s <= self.cfg.nav_timeout_s
        healthy = present if fresh else present & ~(s["ahrs"] | s["position"])
        return telemetry.sys_status(self.mav, present, healthy, self.rejected, battery=self.battery)

    def mission_state(self) -> int:
        if not self.server.items:
            return mav2.MISSION_STATE_NO_MISSION
        if self.mode == "return":  # its last item, or a mission left for home
            return mav2.MISSION_STATE_ACTIVE if self.ret.reason == "mission" else mav2.MISSION_STATE_PAUSED
        return {"mission": mav2.MISSION_STATE_ACTIVE, "hold": mav2.MISSION_STATE_PAUSED,
                "complete": mav2.MISSION_STATE_COMPLETE}.get(self.mode, mav2.MISSION_STATE_NOT_STARTED)  # fmt: skip

    def current_seq(self) -> int:
        if self.executor is not None and self.executor.current is not None:
            return self.executor.current.seq
        return self.ret.seq if self.mode == "return" and self.ret is not None else -1

    def _mission_current(self):
        seq = self.current_seq()
        return self.mav.mission_current_encode(max(seq, 0), len(self.server.items), self.mission_state(), 0)

    def heartbeat_frames(self, t_s: float) -> bytes:
        battery = []
        if self.battery:
            returning = self.mode == "return" and self.ret is not None and self.ret.reason == "battery"
            battery = [telemetry.battery_status(self.mav, self.battery, self.watch.time_remaining_s(self.battery),
                                                self.watch.charge_state(self.battery, returning))]  # fmt: skip
        return self.codec.pack_all([self._heartbeat(), self._sys_status(t_s), self._mission_current(), *battery])

    def acoustic_telemetry(self, t_s: float) -> bytes:
        """What a ground station needs of the UUV under water, signed for the acoustic link: a HIGH_LATENCY2 (mode,
        armed, state, position, target, battery, failures), or with acoustic_telemetry_format "full" HEARTBEAT
        (mode, armed, state), SYS_STATUS (battery, sensor health) and GLOBAL_POSITION_INT (the navigation's
        estimate); HEARTBEAT and SYS_STATUS before any estimate. Nothing while the radio carries the same, or after
        a ground station stopped them (MAV_CMD_CONTROL_HIGH_LATENCY 0: b"")."""
        if self.radio_up or not self.acoustic_reports_on:
            return b""
        if self.cfg.acoustic_telemetry_format == "high_latency2" and self.nav is not None:
            return self.acoustic_telemetry_codec.pack(self._high_latency2(t_s))
        position = []
        if self.nav is not None:
            state = self._vehicle_state()
            position.append(telemetry.global_position(self.mav, state, self.geo,
                                                      self.geo.convergence_rad(state.north, state.east)))  # fmt: skip
        return self.acoustic_telemetry_codec.pack_all([self._heartbeat(), self._sys_status(t_s), *position])

    def _high_latency2(self, t_s: float):
        hb, flags = self._heartbeat(), 0
        if t_s - self.nav.t_s > self.cfg.nav_timeout_s:
            flags |= mav2.HL_FAILURE_FLAG_ESTIMATOR
        if self.ret is not None and self.mode == "return":
            flags |= {"battery": mav2.HL_FAILURE_FLAG_BATTERY, "link": mav2.HL_FAILURE_FLAG_OFFBOARD_LINK}.get(
                self.ret.reason, 0)  # fmt: skip
        if self.mode == "abort":
            flags |= mav2.HL_FAILURE_FLAG_MISSION
        battery = self.battery.remaining_pct if self.battery is not None and telemetry.battery_usable(self.battery) else None
        return high_latency.high_latency2(
            self.mav, self._vehicle_state(), self.geo, mav_type=hb.type, base_mode=hb.base_mode,
            custom_mode=hb.custom_mode, system_status=hb.system_status, wp_num=max(self.current_seq(), 0),
            target=self._target(), speed_sp_mps=self._speed_setpoint(), battery_pct=battery, failure_flags=flags,
        )  # fmt: skip

    def _target(self) -> high_latency.Target | None:
        """Where the UUV steers for: its mission's waypoint, or the point it returns to (on the surface)."""
        if self.mode == "mission" and self.executor is not None and self.executor.current is not None:
            wp = self.executor.current
            return high_latency.Target(wp.north_m, wp.east_m, wp.value_m if wp.vertical == "depth" else None)
        if self.mode == "return" and self.ret is not None:
            return high_latency.Target(*self.ret.target_ne, 0.0)
        return None

    def _speed_setpoint(self) -> float:
        if self.mode == "mission" and self.guidance is not None:
            return self.guidance.speed_mps
        return self.cfg.return_speed if self.mode == "return" else 0.0

    def telemetry_frames(self) -> bytes:
        if self.nav is None:
            return b""
        return self.codec.pack_all(telemetry.position_messages(self.mav, self._vehicle_state(), self.geo))

    def status(self) -> dict:
        g = self.guidance if self.mode == "mission" else None
        ret = self.ret if self.mode == "return" else None
        return dict(
            armed=self.armed, mode=self.mode, mission_count=len(self.server.items),
            mission_current=self.current_seq(), cross_track_m=g.los.cross_track_m if g else 0.0,
            distance_to_wp_m=g.los.distance_to_wp_m if g else 0.0, nav_source=self.cfg.nav_source,
            mission_complete=self.mode == "complete",
            mission_complete_ns=self.complete_ns if self.mode == "complete" else 0,
            home_set=self.home_ne is not None, home_north_m=self.home_ne[0] if self.home_ne else 0.0,
            home_east_m=self.home_ne[1] if self.home_ne else 0.0,
            return_reason=ret.reason if ret else "", home_reached_ns=ret.home_ns if ret else 0,
            return_to=ret.target if ret else "",
        )  # fmt: skip

    def acoustic_status(self, t_s: float) -> bytes:
        n = self.nav
        flags = (uuv_status.FLAG_ARMED if self.armed else 0) | (uuv_status.FLAG_BOTTOM_LOCK if self.bottom_lock else 0)
        flags |= {"mission": uuv_status.FLAG_MISSION, "hold": uuv_status.FLAG_HOLD, "abort": uuv_status.FLAG_ABORT,
                  "complete": uuv_status.FLAG_COMPLETE, "return": uuv_status.FLAG_RETURN}.get(self.mode, 0)  # fmt: skip
        return uuv_status.pack(uuv_status.UuvStatus(
            flags, self.current_seq(), len(self.server.items), int(t_s * 1000),
            n.north if n else 0.0, n.east if n else 0.0, n.depth if n else 0.0, self.altitude,
            n.yaw if n else 0.0, math.hypot(n.u, n.v) if n else 0.0,
        ))  # fmt: skip
