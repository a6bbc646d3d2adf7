"""Fragments waiting for an acoustic modem, kept as the units they make up (pure).

A frame missing a fragment is lost at the other end, so a full outbox drops whole units, the oldest first, never
one that has begun to go (the rest of it would be air time for nothing). Used by the UUV autopilot's outbox
(services/uuv_autopilot/acoustic_commands.py) and the USV relay's (services/usv_usbl/modem_outbox.py).
"""

from __future__ import annotations

from collections import deque


class FrameQueue:
    """What waits for the modem, oldest first: units (one answer, one report, one relayed frame: its fragments, or
    anything standing for them), each sent and dropped whole; the first may have begun to go."""

    def __init__(self):
        self._units: deque[deque] = deque()
        self._started = False  # a fragment of the first unit has gone
        self.fragments = 0

    def __bool__(self) -> bool:
        return bool(self._units)

    def add(self, fragments: list) -> None:
        if fragments:
            self._units.append(deque(fragments))
            self.fragments += len(fragments)

    def head(self):
        """The next fragment, left where it is."""
        return self._units[0][0]

    def pop(self):
        """The next fragment."""
        head = self._units[0]
        fragment = head.popleft()
        self.fragments -= 1
        self._started = bool(head)
        if not head:
            self._units.popleft()
        return fragment

    def drop_oldest(self) -> int:
        """Drop the oldest unit not begun: its fragments (0: none to drop)."""
        i = 1 if self._started else 0
        if i >= len(self._units):
            return 0
        n = len(self._units[i])
        del self._units[i]
        self.fragments -= n
        return n

    def drop_waiting(self) -> int:
        """Drop every unit not begun: how many."""
        units = 0
        while self.drop_oldest():
            units += 1
        return units
