"""MAVLink through the USV's modem (a part of AutopilotCore: no I/O): the ground station's commands relayed
down the acoustic link (uuv/link/rx, kind "mavlink", coopnav.acoustic.mavlink_frames) and the answers back.

A frame is whole once its fragments have come; it is acted on at the first control step at least `age_s`
after its delivery (the modem's decoding; data time, so at the same step every run: the link publishes a
delivery when its model reaches it, behind sim time by the lock-step lag), as a frame from the bus would be
at once. One that comes after the step it was due at is acted on at the next (counted `late`). Its answers
(COMMAND_ACK, ...) and the telemetry leave with the control steps' commands for the modem, one fragment per
modem frame's air time (`fragment_interval_s`, from the link's bit rate): handed over at once, a burst of them
(a telemetry period's six fragments on `harsh`) overflowed the modem's queue (two packets there) and lost every
frame it carried. Answers go ahead of the telemetry waiting (on `harsh` a telemetry period is six seconds of air
time, which an upload's requests would otherwise wait behind). At most OUTBOX_MAX wait (the oldest telemetry, then
the oldest answers, make room, counted `outbox_drops`).
"""

from __future__ import annotations

import bisect

from coopnav.acoustic.mavlink_frames import TIMEOUT_NS, Fragmenter, Reassembler, split_frames

OUTBOX_MAX = 64  # fragments waiting for the modem (four whole frames of 15 fragments and some)


class AcousticCommands:
    def __init__(self, frame_bytes: int, age_s: float, fragment_interval_s: float = 0.0, parity: bool = False):
        self.age_s = age_s
        self.fragment_interval_s = fragment_interval_s
        self._next_handover_s = float("-inf")
        self._reassembler = Reassembler(TIMEOUT_NS)
        self._fragmenter = Fragmenter(frame_bytes, parity)
        self._pending: list[tuple[float, int, bytes]] = []  # (due s, arrival order, frame), by due time
        self._arrivals = 0
        self._answers: list[bytes] = []  # fragments of answers to relayed frames: first
        self._telemetry: list[bytes] = []  # fragments of the telemetry under water: when no answer waits
        self.late = 0
        self.outbox_drops = 0  # fragments the full outbox dropped (the oldest)

    @property
    def counters(self):
        return self._reassembler.counters

    def on_fragment(self, fragment: bytes, rx_s: float, last_step_s: float | None) -> None:
        """A fragment delivered at rx_s; last_step_s: the latest control step's time (None: none yet)."""
        frame = self._reassembler.add(fragment, round(rx_s * 1e9))
        if frame is None:
            return
        due_s = rx_s + self.age_s
        if last_step_s is not None and due_s < last_step_s:
            self.late += 1
        self._arrivals += 1
        bisect.insort(self._pending, (due_s, self._arrivals, frame))

    def due(self, t_s: float) -> list[bytes]:
        """The frames to act on at the control step at t_s."""
        n = bisect.bisect_right(self._pending, (t_s, float("inf")))
        out = [frame for _, _, frame in self._pending[:n]]
        del self._pending[:n]
        return out

    def answer(self, data: bytes) -> None:
        """The autopilot's answer frames to a relayed frame, for the modem (ahead of any telemetry waiting)."""
        self._put(self._answers, data)

    def telemetry(self, data: bytes) -> None:
        """The autopilot's telemetry frames, for the modem (after the answers)."""
        self._put(self._telemetry, data)

    def _put(self, queue: list[bytes], data: bytes) -> None:
        for frame in split_frames(data):
            queue += self._fragmenter.fragments(frame)
        excess = len(self._answers) + len(self._telemetry) - OUTBOX_MAX
        for q in (self._telemetry, self._answers):  # the oldest telemetry makes room first
            dropped = min(max(excess, 0), len(q))
            del q[:dropped]
            excess -= dropped
            self.outbox_drops += dropped

    def take(self, t_s: float | None = None) -> list[bytes]:
        """The fragments to send with the command of the control step at t_s: one per fragment_interval_s
        (None, or no interval: every one waiting)."""
        if t_s is None or self.fragment_interval_s <= 0:
            out, self._answers, self._telemetry = self._answers + self._telemetry, [], []
            return out
        out, interval = [], self.fragment_interval_s
        while (self._answers or self._telemetry) and t_s >= self._next_handover_s:
            out.append((self._answers or self._telemetry).pop(0))
            behind = self._next_handover_s >= t_s - interval  # a backlog: keep the rate; after a pause: from now
            self._next_handover_s = (self._next_handover_s if behind else t_s) + interval
        return out
