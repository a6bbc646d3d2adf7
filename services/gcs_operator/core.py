"""The operator core (no I/O): a script of commands, sent one after another on sim time, each until its
COMMAND_ACK comes back or its tries run out.

A command is sent at its at_s, or `gap_s` after the one before it is done (answered or given up) if that is
later: an operator waits for the answer before the next command (and the answer, stamped with its delivery,
reaches this process a little after that time); it is sent again (MAVLink's `confirmation` counting the resends) when no
COMMAND_ACK for it has come `retry_s` after a send, up to `max_tries` sends, then given up. Each send is
stamped with its scheduled time (a data time, the same every run, whichever clock tick the shell saw it at);
an answer is taken as it arrives, stamped as its carrier stamped it (for the acoustic path: its delivery to
the USV's modem). With confirm_by_status a UUV command also ends ("confirmed") when the UUV's own status packet,
made after the command's first send and heard through the USV's modem, shows the mode it asks for: on a bad
channel the COMMAND_ACK may be lost although the command was taken. The status decides CONFIRM_WAIT_S after its
delivery (data time), unless a COMMAND_ACK comes before: the two reach this process by different paths, so
which came first in arrival would differ run to run.
"""

from __future__ import annotations

from dataclasses import dataclass

from coopnav import mission as M
from coopnav import uuv_status
from coopnav.geoframe import GeoFrame
from coopnav.mavlink import COMP_AUTOPILOT, COMP_GCS, LINK_OPERATOR, SYSID_GCS, VEHICLE_SYSIDS, MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2
from coopnav.mavlink_params import param_name
from coopnav.mission_upload import MISSION_RESULT_NAMES, RELAY_STORED, MissionUpload, relay_verdict

from .config import OperatorConfig, ScriptedCommand

COMMANDS = {  # name -> (MAV_CMD, param1)
    "return": (mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0),
    "abort": (mav2.MAV_CMD_DO_FLIGHTTERMINATION, 1.0),
    "pause": (mav2.MAV_CMD_DO_PAUSE_CONTINUE, 0.0),
    "continue": (mav2.MAV_CMD_DO_PAUSE_CONTINUE, 1.0),
    "start": (mav2.MAV_CMD_MISSION_START, 0.0),
    "arm": (mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0),
    "disarm": (mav2.MAV_CMD_COMPONENT_ARM_DISARM, 0.0),
    "reports_off": (mav2.MAV_CMD_CONTROL_HIGH_LATENCY, 0.0),  # ended by its ACK only (no status flag says it)
    "reports_on": (mav2.MAV_CMD_CONTROL_HIGH_LATENCY, 1.0),
    "param": (None, 0.0),  # PARAM_SET: answered by PARAM_VALUE (taken) or PARAM_ERROR (refused)
    "upload": (None, 0.0),  # the mission protocol: MISSION_COUNT, the items asked for, MISSION_ACK
    "station": (mav2.MAV_CMD_DO_REPOSITION, -1.0),  # COMMAND_INT at the point's latitude/longitude
    "follow": (mav2.MAV_CMD_DO_FOLLOW, 0.0),
}
STATUS_FLAGS = {"return": uuv_status.FLAG_RETURN, "abort": uuv_status.FLAG_ABORT, "pause": uuv_status.FLAG_HOLD,
                "continue": uuv_status.FLAG_MISSION, "start": uuv_status.FLAG_MISSION,
                "arm": uuv_status.FLAG_ARMED}  # the mode a UUV command asks for, as its status packet says (disarm:
# an absence, which a lost packet would fake: only its ACK ends it)
CONFIRM_WAIT_NS = 2_000_000_000  # a confirming status decides this long after its delivery, if no ACK came
RESULT_NAMES = {v: k for k, v in vars(mav2).items() if k.startswith("MAV_RESULT_") and isinstance(v, int)}


@dataclass
class Event:
    """One step of a command (-> OperatorCommand)."""

    index: int
    command: str
    vehicle: str
    event: str  # "sent" | "acked" | "confirmed" | "delivered" | "undelivered" | "gave_up"
    tries: int
    stamp_ns: int
    due_ns: int
    acked_ns: int = 0
    result: int = -1
    said: str = ""  # an upload's: its MAV_MISSION_* result, or the relay's verdict

    @property
    def result_name(self) -> str:
        if self.said:
            return self.said
        return RESULT_NAMES.get(self.result, "") if self.result >= 0 else ""


@dataclass
class _Outstanding:
    index: int
    cmd: ScriptedCommand
    due_ns: int
    tries: int = 0
    next_send_ns: int = 0
    confirmed_ns: int = 0  # delivery of a status that shows it taken (0: none yet)
    upload: MissionUpload | None = None  # an upload's handshake
    stored_ns: int = 0  # an upload the USV's relay stored for the UUV: when it said so (its verdict follows)

    def event(self, kind: str, stamp_ns: int, acked_ns: int = 0, result: int = -1, result_name: str = "") -> Event:
        return Event(self.index, self.cmd.label, self.cmd.vehicle, kind, self.tries, stamp_ns, self.due_ns, acked_ns,
                     result, result_name)  # fmt: skip


def param_answer(m, name: str) -> bool | None:
    """A PARAM_SET's answer: True for the PARAM_VALUE of that name (taken), False for its PARAM_ERROR, else None."""
    if m.get_type() in ("PARAM_VALUE", "PARAM_ERROR") and param_name(m.param_id) == name:
        return m.get_type() == "PARAM_VALUE"
    return None


class OperatorCore:
    def __init__(self, cfg: OperatorConfig, key: bytes, geo: GeoFrame):
        self.cfg = cfg
        self.geo = geo  # map points of the USV's station to latitude/longitude
        self.codec = MavlinkCodec(SYSID_GCS, COMP_GCS, key, LINK_OPERATOR)
        self.mav = self.codec.mav
        self._script = sorted(enumerate(cfg.commands), key=lambda ic: (ic[1].at_s, ic[0]))
        self._next = 0  # the script's next command
        self._current: _Outstanding | None = None
        self._free_ns = 0  # when the command before was done
        self.retry_ns = round(cfg.retry_s * 1e9)
        self.delivery_timeout_ns = round(cfg.delivery_timeout_s * 1e9)
        self.gap_ns = round(cfg.gap_s * 1e9)

    def start_at(self, t_ns: int) -> list[int]:
        """The process's first clock time: the script's commands due before it are skipped (a restarted operator
        does not send again, all at once, what its previous process sent); their indices."""
        skipped = []
        while self._next < len(self._script) and round(self._script[self._next][1].at_s * 1e9) < t_ns:
            skipped.append(self._script[self._next][0])
            self._next += 1
        return skipped

    @property
    def done(self) -> bool:
        return self._current is None and self._next >= len(self._script)

    def step(self, now_ns: int) -> tuple[bytes, list[Event], int]:
        """At now_ns: (the frames to send, what happened, their stamp); the frames go to events[-1].vehicle."""
        events: list[Event] = []
        c = self._current
        if c is None and self._next < len(self._script):
            index, cmd = self._script[self._next]
            due_ns = max(round(cmd.at_s * 1e9), self._free_ns + self.gap_ns if self._next else 0)
            if due_ns <= now_ns:
                self._next += 1
                c = self._current = _Outstanding(index, cmd, due_ns, next_send_ns=due_ns, upload=self._upload(cmd))
        if c is not None and c.confirmed_ns:  # no resend while a confirmation waits; it decides at its time
            if now_ns >= c.confirmed_ns + CONFIRM_WAIT_NS:
                events.append(c.event("confirmed", c.confirmed_ns, c.confirmed_ns))
                self._finish(c.confirmed_ns)
            return b"", events, 0
        if c is None or c.next_send_ns > now_ns:
            return b"", events, 0
        if c.tries >= self.cfg.max_tries or c.stored_ns:  # (stored: its verdict did not come in time)
            events.append(c.event("gave_up", c.next_send_ns))
            self._finish(c.next_send_ns)
            return b"", events, 0
        stamp_ns = c.next_send_ns
        c.tries += 1
        c.next_send_ns = stamp_ns + self.retry_ns
        events.append(c.event("sent", stamp_ns))
        return self.codec.pack(self._message(c)), events, stamp_ns

    def _upload(self, cmd: ScriptedCommand) -> MissionUpload | None:
        if cmd.command != "upload":
            return None
        items = [M.waypoint(k, *self.geo.to_geodetic(n, e), cmd.altitude_m) for k, (n, e) in enumerate(cmd.waypoints_m)]
        return MissionUpload(self.mav, VEHICLE_SYSIDS["uuv"], items)

    def _message(self, c: _Outstanding):
        if c.upload is not None:  # the count, or the item it was on
            return c.upload.last
        command, param1 = COMMANDS[c.cmd.command]
        target = VEHICLE_SYSIDS[c.cmd.vehicle]
        if c.cmd.command == "param":
            return self.mav.param_set_encode(target, COMP_AUTOPILOT, c.cmd.name.encode(), c.cmd.value,
                                             mav2.MAV_PARAM_TYPE_REAL32)  # fmt: skip
        if c.cmd.command == "station":  # QGroundControl's form: COMMAND_INT, 1e-7 deg
            lat, lon = self.geo.to_geodetic(c.cmd.north_m, c.cmd.east_m)
            return self.mav.command_int_encode(target, COMP_AUTOPILOT, mav2.MAV_FRAME_GLOBAL, command, c.tries - 1, 0,
                                               param1, 0.0, 0.0, float("nan"), round(lat * 1e7), round(lon * 1e7),
                                               0.0)  # fmt: skip
        return self.mav.command_long_encode(target, COMP_AUTOPILOT, command, c.tries - 1, param1, 0, 0, 0, 0, 0, 0)

    def on_frames(self, data: bytes, stamp_ns: int) -> tuple[list[Event], bytes]:
        """A vehicle's frames (stamped stamp_ns by their carrier): the COMMAND_ACK of the command out, or the
        answers to an upload -> (what happened, the frames to send at stamp_ns: an upload's next item)."""
        events, out = [], []
        for m in self.codec.parse(data):
            c = self._current
            if c is None or m.get_srcSystem() != VEHICLE_SYSIDS[c.cmd.vehicle]:
                continue
            if c.upload is not None:
                out += self._upload_answer(c, m, stamp_ns, events)
            elif c.cmd.command == "param":
                taken = param_answer(m, c.cmd.name)
                if taken is not None:
                    result = mav2.MAV_RESULT_ACCEPTED if taken else mav2.MAV_RESULT_DENIED
                    events.append(c.event("acked", stamp_ns, stamp_ns, result, RESULT_NAMES[result]))
                    self._finish(stamp_ns)
            elif (m.get_type() == "COMMAND_ACK" and m.command == COMMANDS[c.cmd.command][0]
                  and m.target_system in (0, SYSID_GCS)):  # fmt: skip
                events.append(c.event("acked", stamp_ns, stamp_ns, m.result))
                self._finish(stamp_ns)
        c = self._current
        if c is not None and c.upload is not None and c.upload.result is not None and not c.stored_ns:
            self._finish(stamp_ns)  # answered by the UUV itself (by radio, or a relay that does not store)
        return events, self.codec.pack_all(out)

    def _upload_answer(self, c: _Outstanding, m, stamp_ns: int, events: list[Event]) -> list:
        """An answer to the upload out: its next message (and what happened)."""
        if m.get_type() == "STATUSTEXT":
            if m.text.startswith(RELAY_STORED) and c.upload.result is not None:
                c.stored_ns = stamp_ns
                c.next_send_ns = stamp_ns + self.delivery_timeout_ns  # no verdict by then: given up
            elif c.stored_ns and (took := relay_verdict(m.text)) is not None:
                events.append(c.event("delivered" if took else "undelivered", stamp_ns, stamp_ns, 0 if took else 1,
                                      m.text))  # fmt: skip
                self._finish(stamp_ns)
            return []
        had = c.upload.result
        nxt = c.upload.on_message(m)
        if nxt is not None:
            c.next_send_ns = stamp_ns + self.retry_ns  # it moves on: the resend waits again
            return [nxt]
        if had is None and c.upload.result is not None:  # its MISSION_ACK
            events.append(c.event("acked", stamp_ns, stamp_ns, c.upload.result,
                                  MISSION_RESULT_NAMES.get(c.upload.result, "")))  # fmt: skip
        return []

    def on_uuv_status(self, status, rx_ns: int) -> None:
        """The UUV's status packet delivered to the USV at rx_ns: if it was made after the UUV command's first send
        and shows the mode it asks for (confirm_by_status), the command is confirmed CONFIRM_WAIT_S later unless its
        COMMAND_ACK comes first (step)."""
        c = self._current
        if (self.cfg.confirm_by_status and c is not None and c.cmd.vehicle == "uuv" and c.tries and not c.confirmed_ns
                and status.time_ms * 1_000_000 > c.due_ns and status.flags & STATUS_FLAGS.get(c.cmd.command, 0)):  # fmt: skip
            c.confirmed_ns = rx_ns

    def _finish(self, t_ns: int) -> None:
        self._current, self._free_ns = None, t_ns
