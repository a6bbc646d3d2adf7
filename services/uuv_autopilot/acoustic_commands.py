"""MAVLink through the USV's modem (a part of AutopilotCore: no I/O): the ground station's commands relayed
down the acoustic link (uuv/link/rx, kind "mavlink", coopnav.acoustic.mavlink_frames) and the answers back.

A frame is whole once its fragments have come; it is acted on at the first control step at least `age_s`
after its delivery (the modem's decoding; data time, so at the same step every run: the link publishes a
delivery when its model reaches it, behind sim time by the lock-step lag), as a frame from the bus would be
at once. One that comes after the step it was due at is acted on at the next (counted `late`). Its answers
(COMMAND_ACK, ...) and the telemetry leave with the control steps' commands for the modem, one fragment per
modem frame's air time (`fragment_interval_s`, from the link's bit rate): handed over at once, a burst of them
(a telemetry period's six fragments on `harsh`) overflowed the modem's queue (two packets there) and lost every
frame it carried. Three queues, in this order: answers (on `harsh` a telemetry period is six seconds of air time,
which an upload's requests would otherwise wait behind), the telemetry (a report supersedes one still waiting
whole: it is a snapshot, counted `telemetry_superseded`), and a stream (a parameter list: 33 PARAM_VALUE, 99
fragments on `harsh`), whose frames are made and packed only as the modem takes them, so it never fills the
outbox and carries the values of when each goes; one asked for while another goes is refused. An answer or a report is queued and dropped whole (a frame
missing a fragment is lost at the other end: the rest of it would be air time for nothing), never one that has
begun to go. At most OUTBOX_MAX fragments wait (the oldest telemetry, then the oldest answers, make room, counted
`outbox_drops`).
"""

from __future__ import annotations

import bisect
from collections import deque
from collections.abc import Callable, Iterable

from coopnav.acoustic.frame_queue import FrameQueue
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
        self._answers = FrameQueue()  # answers to relayed frames: first
        self._telemetry = FrameQueue()  # the periodic reports under water: when no answer waits
        self._stream: deque[Callable[[], bytes]] = deque()  # frames made as they go: when nothing else waits
        self.late = 0
        self.outbox_drops = 0  # fragments the full outbox dropped (whole answers or reports, the oldest)
        self.telemetry_superseded = 0  # reports dropped for a newer one before any of their fragments went
        self.stream_repeats = 0  # streams asked for while one was going (refused)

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
        """The autopilot's periodic report, for the modem (after the answers); it supersedes one waiting."""
        self.telemetry_superseded += self._telemetry.drop_waiting()
        self._put(self._telemetry, data)

    def stream(self, frames: Iterable[Callable[[], bytes]]) -> bool:
        """Frames to send when neither answers nor telemetry wait, each made (packed) as it goes. While one stream
        goes another is refused (False, counted `stream_repeats`): through the modem a ground station resends its
        request before the first list can have come up, and a restart would never let one finish."""
        if self._stream:
            self.stream_repeats += 1
            return False
        self._stream = deque(frames)
        return True

    @property
    def streaming(self) -> int:
        """Frames of the stream still to go."""
        return len(self._stream)

    def _put(self, queue: FrameQueue, data: bytes) -> None:
        queue.add([f for frame in split_frames(data) for f in self._fragmenter.fragments(frame)])
        while self._answers.fragments + self._telemetry.fragments > OUTBOX_MAX:
            dropped = self._telemetry.drop_oldest() or self._answers.drop_oldest()  # the oldest telemetry first
            if not dropped:
                break  # only frames already going
            self.outbox_drops += dropped

    def _next(self) -> bytes | None:
        if not (self._answers or self._telemetry) and self._stream:
            self._put(self._answers, self._stream.popleft()())
        queue = self._answers or self._telemetry
        return queue.pop() if queue else None

    def take(self, t_s: float | None = None) -> list[bytes]:
        """The fragments to send with the command of the control step at t_s: one per fragment_interval_s
        (None, or no interval: every one waiting)."""
        out, interval = [], self.fragment_interval_s
        if t_s is None or interval <= 0:
            while (fragment := self._next()) is not None:
                out.append(fragment)
            return out
        while t_s >= self._next_handover_s and (fragment := self._next()) is not None:
            out.append(fragment)
            behind = self._next_handover_s >= t_s - interval  # a backlog: keep the rate; after a pause: from now
            self._next_handover_s = (self._next_handover_s if behind else t_s) + interval
        return out
