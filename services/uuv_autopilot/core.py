"""The UUV autopilot core: modes, MAVLink commands and mission, guidance, control (no I/O).

Modes (HEARTBEAT custom_mode = index): idle, mission, hold, abort, complete, return.
  idle      thrusters off (also whenever disarmed)
  mission   LOS guidance along the mission legs; MISSION_ITEM_REACHED per waypoint
  hold      paused (MAV_CMD_DO_PAUSE_CONTINUE 0, or mission replaced): keep depth, no surge
  abort     MAV_CMD_DO_FLIGHTTERMINATION, or the battery under battery_abort_pct: surface and hold position at
            the abort point
  complete  last waypoint reached: surface and hold there; status.mission_complete = true
  return    back home (home.py): NAV_RETURN_TO_LAUNCH, a mission's last item (then complete on arrival), or
            the battery (battery.py); surface and hold at home
MAVLink commands: commands.py; telemetry and status reports: reports.py.
"""

from __future__ import annotations

import math
from dataclasses import fields
from functools import partial

from coopnav import mission as M
from coopnav.control import los_guidance
from coopnav.geoframe import GeoFrame
from coopnav.mavlink import COMP_AUTOPILOT, LINK_ACOUSTIC, LINK_ACOUSTIC_TELEMETRY, LINK_VEHICLE, MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2
from coopnav.mavlink_params import ParamServer
from coopnav.vehicles import UuvGeometry

from .acoustic_commands import AcousticCommands
from .battery import BatteryWatch
from .commands import AutopilotCommands
from .config import AutopilotConfig
from .control import SURFACED_M, NavState, UuvController
from .failsafes import AutopilotFailsafes
from .guidance import GuidanceOutput, MissionExecutor
from .home import HomeReturn, nearest_return_point, return_step
from .link_watch import LinkWatch
from .mission_server import MissionServer
from .params import PARAMS
from .reports import AutopilotReports

PARAM_MSGS = {"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"}
MISSION_MSGS = {"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT",
                "MISSION_REQUEST", "MISSION_CLEAR_ALL", "MISSION_ACK"}  # fmt: skip
ITEM_FIELDS = tuple(f.name for f in fields(M.MissionItem))


def _packed(codec: MavlinkCodec, make) -> bytes:
    return codec.pack(make())


def _stored(item: M.MissionItem) -> dict:
    """A mission item as storage keeps it (dataclasses.asdict's dict, without its deep copies: ~70 us an item here,
    every storage write, 1 Hz of sim time)."""
    return {name: getattr(item, name) for name in ITEM_FIELDS}


REJECTIONS = ("bad_data", "truncated", "unknown", "unsigned", "bad_signature", "replayed", "stale")


class AutopilotCore(AutopilotCommands, AutopilotReports, AutopilotFailsafes):
    def __init__(self, cfg: AutopilotConfig, geo: GeoFrame, key: bytes | None):
        self.cfg = cfg
        self.geo = geo  # map <-> latitude/longitude: telemetry and mission waypoints
        self.codec = MavlinkCodec(cfg.sysid, COMP_AUTOPILOT, key, LINK_VEHICLE, require_signed=key is not None)
        self.mav = self.codec.mav
        self.acoustic_codec = MavlinkCodec(cfg.sysid, COMP_AUTOPILOT, key, LINK_ACOUSTIC, require_signed=key is not None)
        # its own signing stream: answers overtake it in the modem's outbox, which one stream's replay window refuses
        self.acoustic_telemetry_codec = MavlinkCodec(cfg.sysid, COMP_AUTOPILOT, key, LINK_ACOUSTIC_TELEMETRY,
                                                     require_signed=key is not None)  # fmt: skip
        self.server = MissionServer(self.mav, geo, cfg.limits)
        self.ctrl = UuvController(cfg)
        self.dvl_z = UuvGeometry().dvl.position_m[2]
        self.armed = False
        self.acoustic_reports_on = True  # MAV_CMD_CONTROL_HIGH_LATENCY: the periodic reports up the modem
        self.mode = "idle"
        self.executor: MissionExecutor | None = None
        self._start_at: int | None = None  # MISSION_START received, executor built on the next nav
        self._mission_version = 0
        self.nav: NavState | None = None
        self.altitude: float | None = None
        self.bottom_lock = False
        self.hold_ne: tuple[float, float] | None = None
        self.guidance: GuidanceOutput | None = None
        self.reached: list[int] = []
        self.complete_ns = 0  # sample time of the control step that reached the last item (0: not complete)
        self.last_t = None
        self.nav_stale = 0
        self.battery = None  # the latest uuv/sensors/battery sample (BatterySample), for SYS_STATUS and BATTERY_STATUS
        self.watch = BatteryWatch(cfg)  # the battery failsafes
        self.link_watch = LinkWatch(cfg)  # the lost-contact failsafe
        self.acoustic = AcousticCommands(cfg.modem_frame_bytes, cfg.acoustic_command_age_s, cfg.fragment_interval_s,
                                         cfg.modem_parity)  # fmt: skip
        self.battery_late = 0  # samples that came after the control step they were due at
        self.home_ne: tuple[float, float] | None = None  # home on the surface (map); set at the first step armed
        self.ret: HomeReturn | None = None  # the way home (mode "return")
        self.abort_resume_seq = -1  # the mission item an abort interrupted (-1: none): where "mission" goes on from
        self.params = ParamServer(self.mav, cfg, PARAMS, self._param_set)  # MAVLink parameters: params.py
        self._pending_restore: dict | None = None  # storage() of the previous process (restore)
        self.restored = ""  # what happened to it: "" (nothing stored), "resumed" or why not

    # ------------------------------------------------------------------ inputs
    def on_nav(self, nav: NavState) -> None:
        if all(math.isfinite(v) for v in (nav.north, nav.east, nav.depth, nav.yaw, nav.u, nav.v)):
            self.nav = nav

    def on_dvl(self, bottom_lock: bool, altitude_m: float, roll: float = 0.0, pitch: float = 0.0) -> None:
        self.bottom_lock = bool(bottom_lock) and math.isfinite(altitude_m)
        self.altitude = altitude_m * math.cos(roll) * math.cos(pitch) + self.dvl_z if self.bottom_lock else None

    def on_mavlink(self, data: bytes, codec: MavlinkCodec | None = None, stream: list | None = None) -> bytes:
        """Frames in -> reply frames out (packed and signed by `codec`: the bus's by default). With `stream`, a
        parameter list is not answered at once: the list gets the makers of its PARAM_VALUEs (through the modem,
        sent as it takes them)."""
        replies = []
        for msg in self.codec.parse(data):
            kind = msg.get_type()
            target = getattr(msg, "target_system", 0)
            if target not in (0, self.cfg.sysid):
                continue
            if kind in MISSION_MSGS:
                replies += self.server.handle(msg)
                self._mission_changed()
            elif kind == "PARAM_REQUEST_LIST" and stream is not None:
                stream[:] = [partial(self.params.value, i) for i in range(len(self.params.params))]
            elif kind in PARAM_MSGS:
                replies += self.params.handle(msg)
            elif kind == "COMMAND_LONG":
                replies += self._command(msg)
            elif kind == "COMMAND_INT":
                replies += self._command_int(msg)
        return (codec or self.codec).pack_all(replies)

    @property
    def rejected(self) -> int:
        return sum(self.codec.counters[r] for r in REJECTIONS)

    # ------------------------------------------------------------------ commands
    def _param_set(self) -> None:
        """A parameter changed: what copied it at its start takes it up (params.py)."""
        self.ctrl.retune()
        if self.executor is not None:
            c, ex = self.cfg, self.executor
            ex.lookahead_m, ex.default_radius_m, ex.default_speed_mps = (c.lookahead_m, c.acceptance_radius_m,
                                                                         c.cruise_speed_mps)  # fmt: skip

    def _mission_changed(self) -> None:
        if self.server.version != self._mission_version:
            self._mission_version = self.server.version
            if self.mode in ("mission", "hold"):
                self.mode, self.executor, self._start_at = "hold", None, None
            if self.ret is not None and self.ret.reason == "mission":  # that mission's return item is gone
                self.ret.reason, self.ret.seq = "command", -1

    def _start_return(self, nav: NavState, reason: str, seq: int = -1) -> None:
        """Back to the nearest of home and the rally points (home.py)."""
        point, name = nearest_return_point((nav.north, nav.east), self.home_ne, self.server.rally_ne)
        on_item = self.executor.current if self.executor is not None else None
        resume = on_item.seq if on_item is not None else self.ret.resume_seq if self.ret is not None else -1
        self.ret = HomeReturn(point, (nav.north, nav.east), reason, seq, target=name, resume_seq=resume)
        self.mode, self.executor, self._start_at = "return", None, None

    def _abort_here(self, nav: NavState | None) -> None:
        """Surface and hold where it is (mode "abort"), remembering the item it was heading for."""
        on_item = self.executor.current if self.executor is not None else None
        self.abort_resume_seq = on_item.seq if on_item is not None else self.ret.resume_seq if self.ret else -1
        self.mode, self._start_at, self.ret = "abort", None, None
        self.hold_ne = (nav.north, nav.east) if nav is not None else None

    # ------------------------------------------------------------------ storage
    def storage(self) -> dict:
        """What the autopilot keeps across a restart of its process (storage.py): the mission, armed and
        mode, and how far along the mission it is, as a real vehicle keeps its mission in storage."""
        ex = self.executor
        return {
            "t_s": self.last_t or 0.0, "items": [_stored(i) for i in self.server.items], "armed": self.armed,
            "rally": [_stored(i) for i in self.server.rally_items],
            "mode": self.mode, "index": ex.index if ex is not None else self._start_at,
            "leg_start": list(ex.leg_start) if ex is not None else None, "reached": list(self.reached),
            "hold_ne": list(self.hold_ne) if self.hold_ne is not None else None, "complete_ns": self.complete_ns,
            "controller": self.ctrl.state(), "hold_until_s": ex.hold_until_s if ex is not None else None,
            "hold_course": ex.hold_course if ex is not None else 0.0,
            "home_ne": list(self.home_ne) if self.home_ne is not None else None,
            "return": self.ret.storage() if self.ret is not None else None, "battery": self.watch.storage(),
            "link": self.link_watch.storage(), "acoustic_reports": self.acoustic_reports_on,
            "params": self.params.stored(), "abort_resume_seq": self.abort_resume_seq,
        }  # fmt: skip

    def restore(self, stored: dict) -> None:
        """A restarted process: take up storage() at the first control step, if that is at most
        max_gap_s after it was written (else start as new: it is another run's, or too old)."""
        self._pending_restore = stored

    @property
    def restore_pending(self) -> bool:
        return self._pending_restore is not None

    def _restore_now(self, stored: dict, t_s: float) -> None:
        self._pending_restore = None
        refused = self.params.restore(stored.get("params", {}))  # first, as a vehicle's stored parameters at boot
        self._resume(stored, t_s)
        if refused:
            self.restored += f"; stored parameters not set again: {'; '.join(refused)}"

    def _resume(self, stored: dict, t_s: float) -> None:
        if not 0.0 <= t_s - stored["t_s"] <= self.cfg.storage_max_gap_s:
            self.restored = f"stored state of {stored['t_s']:.2f} s not used at {t_s:.2f} s of sim time"
            return
        self.server.restore([M.MissionItem(**i) for i in stored["items"]],
                            [M.MissionItem(**i) for i in stored.get("rally", [])])  # older files: none
        self._mission_version = self.server.version
        if stored["items"] and not self.server.waypoints:  # refused again (its limits changed): stay idle
            self.restored = self.server.last_result
            return
        self.armed, self.mode, self.reached = stored["armed"], stored["mode"], list(stored["reached"])
        self.hold_ne = tuple(stored["hold_ne"]) if stored["hold_ne"] is not None else None
        self.complete_ns = stored["complete_ns"]
        home, ret = stored.get("home_ne"), stored.get("return")  # older files: neither
        self.home_ne = tuple(home) if home is not None else None
        self.ret = HomeReturn.restore(ret) if ret is not None else None
        self.watch.restore(stored.get("battery", {}))
        self.link_watch.restore(stored.get("link", {}))
        self.acoustic_reports_on = stored.get("acoustic_reports", True)  # older files: on
        self.abort_resume_seq = int(stored.get("abort_resume_seq", -1))
        index, leg = stored["index"], stored["leg_start"]
        if self.mode == "mission" and leg is not None:  # on along the leg it was following
            c = self.cfg
            self.executor = MissionExecutor(self.server.waypoints, leg, c.lookahead_m, c.acceptance_radius_m,
                                            c.cruise_speed_mps, index)  # fmt: skip
            self.executor.resume_hold(stored.get("hold_until_s"), stored.get("hold_course", 0.0))  # older files: none
        else:
            self._start_at = index
        controller = "controller from zero"
        if "controller" in stored:  # absent in a file of an older autopilot
            try:
                self.ctrl.restore(stored["controller"])
                controller = "controller state"
            except (KeyError, TypeError, ValueError):
                controller = "controller from zero (its stored state is unreadable)"
        self.restored = (f"resumed from its state of {stored['t_s']:.2f} s: {self.mode}, {len(self.server.waypoints)} "
                         f"waypoints, at item index {index}, {controller}")  # fmt: skip

    # ------------------------------------------------------------------ control
    def control(self, t_s: float) -> tuple[list[float], bytes]:
        """Thruster setpoints for this control step, plus MAVLink events (items reached)."""
        if self._pending_restore is not None:
            self._restore_now(self._pending_restore, t_s)
        dt = self.cfg.control_period_s if self.last_t is None else max(1e-3, t_s - self.last_t)
        self.last_t = t_s
        for frame in self.acoustic.due(t_s):  # relayed by the USV's modem: answered the same way
            stream: list = []
            self.acoustic.answer(self.on_mavlink(frame, self.acoustic_codec, stream))
            if stream:  # each PARAM_VALUE packed (signed) as it goes: the stream's signatures stay in order
                self.acoustic.stream(partial(_packed, self.acoustic_codec, make) for make in stream)
        self.watch.advance(t_s)
        nav, events = self.nav, []
        if nav is None or t_s - nav.t_s > self.cfg.nav_timeout_s:
            self.nav_stale += 1
            return [0.0, 0.0, 0.0], b""
        if self.armed and self.home_ne is None:  # the first step armed (ArduPilot sets home at arming)
            self.home_ne = (nav.north, nav.east)
            events.append(self._home_position())
        if not self.armed or self.mode == "idle":
            return [0.0, 0.0, 0.0], self.codec.pack_all(events)
        self._battery_failsafe(nav, t_s, events)
        self._link_failsafe(nav, t_s, events)
        if self.mode == "mission":
            if self.executor is None:
                self.executor = MissionExecutor(
                    self.server.waypoints, (nav.north, nav.east), self.cfg.lookahead_m,
                    self.cfg.acceptance_radius_m, self.cfg.cruise_speed_mps, self._start_at or 0,
                )  # fmt: skip
                self._start_at = None
            g = self.guidance = self.executor.update((nav.north, nav.east), t_s)
            if g is not None:
                for seq in g.reached:
                    self.reached.append(seq)
                    events.append(self.mav.mission_item_reached_encode(seq))
            if (g is None or g.done) and self.server.return_seq is not None:
                self._start_return(nav, "mission", self.server.return_seq)
                events.append(self._mission_current())
            elif g is None or g.done:
                self._complete(t_s, (self.server.waypoints[-1].north_m, self.server.waypoints[-1].east_m), events)
            else:
                target = self.ctrl.vertical_target(nav, g.vertical, g.vertical_m, self.altitude)
                return self.ctrl.step(nav, dt, g.course_rad, g.speed_mps, target), self.codec.pack_all(events)
        if self.mode == "return":
            setpoints, arrived = return_step(self.cfg, self.ctrl, self.ret, nav, dt, self.altitude)
            if arrived:
                text = f"{self.ret.target} reached: holding on the surface".encode()
                events.append(self.mav.statustext_encode(mav2.MAV_SEVERITY_INFO, text))
            if self.ret.arrived and not self.ret.home_ns and nav.depth < SURFACED_M:  # home, on the surface
                self.ret.home_ns = round(t_s * 1e9)
                if self.ret.reason == "mission":  # the item, and so the mission, is done
                    events.append(self.mav.mission_item_reached_encode(self.ret.seq))
                    self.reached.append(self.ret.seq)
                    self._complete(t_s, self.ret.target_ne, events)
            return setpoints, self.codec.pack_all(events)
        if self.mode == "hold":
            depth = self.ctrl.depth_sp if self.ctrl.depth_sp is not None else nav.depth
            heave = self.ctrl.step(nav, dt, nav.yaw, 0.0, depth)[2]  # depth only: no surge, no steering
            return [0.0, 0.0, heave], self.codec.pack_all(events)
        # abort / complete: surface and hold
        course = None
        if self.hold_ne is not None:
            los = los_guidance((nav.north, nav.east), self.hold_ne, (nav.north, nav.east), 1.0)
            course = los.course_rad if los.distance_to_wp_m > self.cfg.hold_radius_m else None
        return self.ctrl.surface(nav, dt, self.hold_ne, course), self.codec.pack_all(events)

    def _complete(self, t_s: float, hold_ne: tuple[float, float], events: list) -> None:
        self.mode, self.ret, self.hold_ne = "complete", None, hold_ne
        self.complete_ns = round(t_s * 1e9)
        events.append(self._mission_current())

