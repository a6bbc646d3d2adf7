"""The relay's fragments for the modem, each at its own hand-over time (pure).

A fragment is due at its frame's data time (a ground station's stamp plus the relay latency, a reply's age);
the modem takes one per frame's air time (`interval_ns`, 8 x frame bytes / bit rate: 0.51 s on `typical`, 1.02 s
on `harsh`), so each fragment's slot is its due time or one interval after the slot before, whichever is later:
handed over together, a frame's fragments and a stored upload's next item would overflow harsh's queue (two
packets). A fragment leaves the outbox (to the link, stamped with its slot) once its slot is at most `lead_ns`
ahead of the caller's clock (the link refuses stamps far ahead of its own); one that leaves after its slot (the
process ran late) is stamped with the clock instead, counted `late`. At most MAX_FRAGMENTS wait: the oldest
frame none of whose fragments has gone makes room, whole (coopnav/acoustic/frame_queue.py; counted `dropped`, in
fragments).
"""

from __future__ import annotations

from coopnav.acoustic.frame_queue import FrameQueue

LEAD_NS = 500_000_000
MAX_FRAGMENTS = 64


class ModemOutbox:
    def __init__(self, interval_ns: int = 0, lead_ns: int = LEAD_NS):
        self.interval_ns, self.lead_ns = interval_ns, lead_ns
        self._waiting = FrameQueue()  # frames of (slot, fragment), by slot
        self._next_free_ns = -(1 << 62)
        self.late = 0
        self.dropped = 0

    def put(self, fragments: list[bytes], due_ns: int) -> None:
        """One frame's fragments."""
        slotted = []
        for f in fragments:
            slot = max(due_ns, self._next_free_ns)
            self._next_free_ns = slot + self.interval_ns
            slotted.append((slot, f))
        self._waiting.add(slotted)
        while self._waiting.fragments > MAX_FRAGMENTS and (dropped := self._waiting.drop_oldest()):
            self.dropped += dropped

    def release(self, now_ns: int) -> list[tuple[int, bytes]]:
        """The fragments to hand to the modem now: (hand-over time, fragment)."""
        out = []
        while self._waiting and self._waiting.head()[0] <= now_ns + self.lead_ns:
            slot, f = self._waiting.pop()
            if slot < now_ns:
                self.late += 1
            out.append((max(slot, now_ns), f))
        return out

    def __len__(self) -> int:
        return self._waiting.fragments
