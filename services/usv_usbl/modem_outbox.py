"""The relay's fragments for the modem, each at its own hand-over time (pure).

A fragment is due at its frame's data time (a ground station's stamp plus the relay latency, a reply's age);
the modem takes one per frame's air time (`interval_ns`, 8 x frame bytes / bit rate: 0.51 s on `typical`, 1.02 s
on `harsh`), so each fragment's slot is its due time or one interval after the slot before, whichever is later:
handed over together, a frame's fragments and a stored upload's next item would overflow harsh's queue (two
packets). A fragment leaves the outbox (to the link, stamped with its slot) once its slot is at most `lead_ns`
ahead of the caller's clock (the link refuses stamps far ahead of its own); one that leaves after its slot (the
process ran late) is stamped with the clock instead, counted `late`. At most MAX_FRAGMENTS wait: the oldest
frame none of whose fragments has gone makes room, whole (counted `dropped`, in fragments): a frame missing a
fragment is lost at the other end, so the rest of it would be air time for nothing.
"""

from __future__ import annotations

from collections import deque

LEAD_NS = 500_000_000
MAX_FRAGMENTS = 64


class ModemOutbox:
    def __init__(self, interval_ns: int = 0, lead_ns: int = LEAD_NS):
        self.interval_ns, self.lead_ns = interval_ns, lead_ns
        self._waiting: deque[tuple[int, bytes, int]] = deque()  # (slot, fragment, frame number), by slot
        self._frames = 0  # frames put
        self._going = -1  # the frame of the latest fragment released
        self._next_free_ns = -(1 << 62)
        self.late = 0
        self.dropped = 0

    def put(self, fragments: list[bytes], due_ns: int) -> None:
        """One frame's fragments."""
        self._frames += 1
        for f in fragments:
            slot = max(due_ns, self._next_free_ns)
            self._next_free_ns = slot + self.interval_ns
            self._waiting.append((slot, f, self._frames))
        while len(self._waiting) > MAX_FRAGMENTS and self._drop_oldest():
            pass

    def _drop_oldest(self) -> bool:
        kept = [x for x in self._waiting if x[2] == self._going]  # the frame going: at the head, if any
        rest = list(self._waiting)[len(kept):]
        if not rest:
            return False
        oldest = rest[0][2]
        dropped = [x for x in rest if x[2] == oldest]
        self._waiting = deque(kept + rest[len(dropped):])
        self.dropped += len(dropped)
        return True

    def release(self, now_ns: int) -> list[tuple[int, bytes]]:
        """The fragments to hand to the modem now: (hand-over time, fragment)."""
        out = []
        while self._waiting and self._waiting[0][0] <= now_ns + self.lead_ns:
            slot, f, self._going = self._waiting.popleft()
            if slot < now_ns:
                self.late += 1
            out.append((max(slot, now_ns), f))
        return out

    def __len__(self) -> int:
        return len(self._waiting)
