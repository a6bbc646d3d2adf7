"""The operator core (no I/O): a script of commands, sent one after another on sim time, each until its
COMMAND_ACK comes back or its tries run out.

A command is sent at its at_s, or `gap_s` after the one before it is done (answered or given up) if that is
later: an operator waits for the answer before the next command (and the answer, stamped with its delivery,
reaches this process a little after that time); it is sent again (MAVLink's `confirmation` counting the resends) when no
COMMAND_ACK for it has come `retry_s` after a send, up to `max_tries` sends, then given up. Each send is
stamped with its scheduled time (a data time, the same every run, whichever clock tick the shell saw it at);
an answer is taken as it arrives, stamped as its carrier stamped it (for the acoustic path: its delivery to
the USV's modem).
"""

from __future__ import annotations

from dataclasses import dataclass

from coopnav.mavlink import COMP_AUTOPILOT, COMP_GCS, LINK_OPERATOR, SYSID_GCS, SYSID_UUV, MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2

from .config import OperatorConfig

COMMANDS = {  # name -> (MAV_CMD, param1)
    "return": (mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0),
    "abort": (mav2.MAV_CMD_DO_FLIGHTTERMINATION, 1.0),
    "pause": (mav2.MAV_CMD_DO_PAUSE_CONTINUE, 0.0),
    "continue": (mav2.MAV_CMD_DO_PAUSE_CONTINUE, 1.0),
}
RESULT_NAMES = {v: k for k, v in vars(mav2).items() if k.startswith("MAV_RESULT_") and isinstance(v, int)}


@dataclass
class Event:
    """One step of a command (-> OperatorCommand)."""

    index: int
    command: str
    event: str  # "sent" | "acked" | "gave_up"
    tries: int
    stamp_ns: int
    due_ns: int
    acked_ns: int = 0
    result: int = -1

    @property
    def result_name(self) -> str:
        return RESULT_NAMES.get(self.result, "") if self.result >= 0 else ""


@dataclass
class _Outstanding:
    index: int
    name: str
    due_ns: int
    tries: int = 0
    next_send_ns: int = 0


class OperatorCore:
    def __init__(self, cfg: OperatorConfig, key: bytes):
        self.cfg = cfg
        self.codec = MavlinkCodec(SYSID_GCS, COMP_GCS, key, LINK_OPERATOR)
        self.mav = self.codec.mav
        self._script = sorted(enumerate(cfg.commands), key=lambda ic: (ic[1].at_s, ic[0]))
        self._next = 0  # the script's next command
        self._current: _Outstanding | None = None
        self._free_ns = 0  # when the command before was done
        self.retry_ns = round(cfg.retry_s * 1e9)
        self.gap_ns = round(cfg.gap_s * 1e9)

    @property
    def done(self) -> bool:
        return self._current is None and self._next >= len(self._script)

    def step(self, now_ns: int) -> tuple[bytes, list[Event], int]:
        """At now_ns: (the frames to send, what happened, their stamp)."""
        events: list[Event] = []
        c = self._current
        if c is None and self._next < len(self._script):
            index, cmd = self._script[self._next]
            due_ns = max(round(cmd.at_s * 1e9), self._free_ns + self.gap_ns if self._next else 0)
            if due_ns <= now_ns:
                self._next += 1
                c = self._current = _Outstanding(index, cmd.command, due_ns, next_send_ns=due_ns)
        if c is None or c.next_send_ns > now_ns:
            return b"", events, 0
        if c.tries >= self.cfg.max_tries:
            events.append(Event(c.index, c.name, "gave_up", c.tries, c.next_send_ns, c.due_ns))
            self._finish(c.next_send_ns)
            return b"", events, 0
        stamp_ns = c.next_send_ns
        c.tries += 1
        c.next_send_ns = stamp_ns + self.retry_ns
        command, param1 = COMMANDS[c.name]
        msg = self.mav.command_long_encode(SYSID_UUV, COMP_AUTOPILOT, command, c.tries - 1, param1, 0, 0, 0, 0, 0, 0)
        events.append(Event(c.index, c.name, "sent", c.tries, stamp_ns, c.due_ns))
        return self.codec.pack(msg), events, stamp_ns

    def on_frames(self, data: bytes, stamp_ns: int) -> list[Event]:
        """The UUV's frames (stamped stamp_ns by their carrier): the COMMAND_ACK of the command out, if there."""
        events = []
        for m in self.codec.parse(data):
            c = self._current
            if (c is None or m.get_type() != "COMMAND_ACK" or m.get_srcSystem() != SYSID_UUV
                    or m.command != COMMANDS[c.name][0] or m.target_system not in (0, SYSID_GCS)):  # fmt: skip
                continue
            events.append(Event(c.index, c.name, "acked", c.tries, stamp_ns, c.due_ns, stamp_ns, m.result))
            self._finish(stamp_ns)
        return events

    def _finish(self, t_ns: int) -> None:
        self._current, self._free_ns = None, t_ns
