"""A deterministic, scripted link for tests: same interface as LinkCore, no randomness.

A script is a list of rules (or one string with rules separated by ";"):

    drop 3-7              drop the 3rd..7th message (1-based, counted per direction)
    drop 5 | drop all
    delay 2.5             deliver every message 2.5 s after it was handed over
    delay 1.0 4-6         ... only messages 4..6 (the last matching delay rule wins)
    duplicate 4 [0.5]     deliver message 4 twice, the copy 0.5 s (default 0) later
    reorder pairs         swap each pair (1,2), (3,4), ...: the odd one is held until
                          the even one has been delivered (or was due, if dropped)

Prefix a rule with a direction to limit it: "usv_to_uuv: drop 3-7".
Oversize messages (> max_payload_bytes) are refused as with the real model.
Fate of scripted drops: "lost_script".
"""

from __future__ import annotations

import heapq
import itertools
from collections import Counter
from dataclasses import dataclass

from services.acoustic_link.core import DIRECTIONS, Delivery, Packet, RangeFn, Record


@dataclass(frozen=True)
class Rule:
    action: str  # drop | delay | duplicate | reorder
    first: int = 1
    last: int = 2**62
    seconds: float = 0.0
    direction: str = ""  # "" = both

    def matches(self, direction: str, n: int) -> bool:
        return (not self.direction or self.direction == direction) and self.first <= n <= self.last


def _selector(text: str) -> tuple[int, int]:
    if text == "all":
        return 1, 2**62
    a, _, b = text.partition("-")
    first, last = int(a), int(b or a)
    if first < 1 or last < first:
        raise ValueError(f"bad message range {text!r}")
    return first, last


def parse_rule(text: str) -> Rule:
    direction = ""
    if ":" in text:
        direction, text = (s.strip() for s in text.split(":", 1))
        if direction not in DIRECTIONS:
            raise ValueError(f"fake link: unknown direction {direction!r} (use {', '.join(DIRECTIONS)})")
    words = text.split()
    try:
        if words[0] == "drop" and len(words) == 2:
            return Rule("drop", *_selector(words[1]), direction=direction)
        if words[0] == "delay" and len(words) in (2, 3):
            sel = _selector(words[2]) if len(words) == 3 else (1, 2**62)
            return Rule("delay", *sel, seconds=_seconds(words[1]), direction=direction)
        if words[0] == "duplicate" and len(words) in (2, 3):
            secs = _seconds(words[2]) if len(words) == 3 else 0.0
            return Rule("duplicate", *_selector(words[1]), seconds=secs, direction=direction)
        if words == ["reorder", "pairs"]:
            return Rule("reorder", direction=direction)
    except (IndexError, ValueError) as e:
        raise ValueError(f"fake link: bad rule {text!r}: {e}") from None
    raise ValueError(
        f"fake link: bad rule {text!r} (drop N[-M]|all, delay S [N-M], duplicate N[-M] [S], reorder pairs)"
    )


def _seconds(word: str) -> float:
    s = float(word)
    if not s >= 0:
        raise ValueError(f"negative or NaN seconds {word!r}")
    return s


def parse_script(script: str | list[str]) -> list[Rule]:
    items = [script] if isinstance(script, str) else list(script)
    return [parse_rule(r.strip()) for item in items for r in item.split(";") if r.strip()]


class FakeLink:
    def __init__(
        self, script: str | list[str], max_payload_bytes: int = 1024, range_fn: RangeFn | None = None
    ):
        self.rules = parse_script(script)
        self.max_payload_bytes = max_payload_bytes
        self.range_fn = range_fn or (lambda t: 0.0)
        self.time_ns = 0
        self.counters: Counter[str] = Counter()
        self._n = Counter()
        self._held: dict[str, tuple[Packet, int, bool]] = {}  # reorder: odd message waiting for its pair
        self._events: list[tuple[int, int, Delivery]] = []
        self._order = itertools.count()
        self._records: list[Record] = []

    def _rules(self, action: str, direction: str, n: int) -> list[Rule]:
        return [r for r in self.rules if r.action == action and r.matches(direction, n)]

    def submit(self, direction: str, packet: Packet) -> None:
        packet.tx_ns = max(packet.tx_ns, self.time_ns)
        self._n[direction] += 1
        n = self._n[direction]
        self.counters[f"{direction}:submitted"] += 1
        if packet.size_bytes > self.max_payload_bytes:
            self._record(direction, packet, "oversize", 0)
            return
        delays = self._rules("delay", direction, n)
        rx = packet.tx_ns + int(round((delays[-1].seconds if delays else 0.0) * 1e9))
        dropped = bool(self._rules("drop", direction, n))
        if self._rules("reorder", direction, n):
            if n % 2 == 1:  # hold until its partner
                self._held[direction] = (packet, rx, dropped)
                return
            self._deliver(direction, packet, rx, dropped, n)
            if direction in self._held:
                odd, odd_rx, odd_dropped = self._held.pop(direction)
                self._deliver(direction, odd, max(odd_rx, rx), odd_dropped, n - 1)
            return
        self._deliver(direction, packet, rx, dropped, n)

    def _deliver(self, direction: str, packet: Packet, rx: int, dropped: bool, n: int) -> None:
        if dropped:
            self._record(direction, packet, "lost_script", 0)
            return
        self._record(direction, packet, "delivered", rx)
        heapq.heappush(self._events, (rx, next(self._order), Delivery(direction, packet, rx)))
        for dup in self._rules("duplicate", direction, n):
            rx2 = rx + int(round(dup.seconds * 1e9))
            self._record(direction, packet, "duplicate", rx2)
            heapq.heappush(self._events, (rx2, next(self._order), Delivery(direction, packet, rx2, True)))

    def _record(self, direction: str, packet: Packet, fate: str, rx_ns: int) -> None:
        self.counters[f"{direction}:{fate}"] += 1
        rng = self.range_fn(packet.tx_ns)
        self._records.append(
            Record(
                direction,
                packet.seq,
                packet.kind,
                packet.size_bytes,
                packet.tx_ns,
                fate,
                rx_ns,
                range_m=rng or 0.0,
            )
        )

    def advance(self, now_ns: int) -> tuple[list[Delivery], list[Record]]:
        self.time_ns = max(self.time_ns, now_ns)
        due = []
        while self._events and self._events[0][0] <= self.time_ns:
            due.append(heapq.heappop(self._events)[2])
        records, self._records = self._records, []
        return due, records
