"""The acoustic link model: two half-duplex channels (usv_to_uuv, uuv_to_usv) on sim time.

Pure: no zenoh, no coopnav.node. The caller submits packets at their hand-over
time and calls `advance(now_ns)`; the core runs its own time-ordered event queue
(channel-free and delivery events at exact nanosecond times, not at clock ticks)
and returns the deliveries and transmission records due by `now_ns`.
The model and the profiles are documented in params.py.

A vehicle whose battery is cut off (`cut_off`, from the simulator's failsafe event) has no modem
from then on: a packet that would start while its sender or receiver is dark goes nowhere (fate
"dark", no channel time, no random draw), and one in flight when its receiver goes dark is not
delivered: a second record of it, fate "dark_in_flight" with the delivery's rx_ns, overrides the first
("delivered" or "duplicate", made when the channel's fate was drawn; counted `<direction>:dark_in_flight`).
"""

from __future__ import annotations

import heapq
import itertools
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from services.acoustic_link import channel as ch
from services.acoustic_link import scheduler
from services.acoustic_link.params import LinkParams

DIRECTIONS = ("usv_to_uuv", "uuv_to_usv")
ENDS = {"usv_to_uuv": ("usv", "uuv"), "uuv_to_usv": ("uuv", "usv")}  # (sender, receiver)
RangeFn = Callable[[int], float | None]  # slant range (m) between the vehicles at a time, None = unknown
# Acoustic travel time (s) of a signal emitted at a time in a direction, transducer to transducer, None = unknown
TravelFn = Callable[[str, int], float | None]


@dataclass
class Packet:
    seq: int
    kind: str
    size_bytes: int
    tx_ns: int  # handed to the modem (sim ns)
    payload: Any = None  # opaque to the core (the shell keeps its AcousticPacket here)


@dataclass
class Delivery:
    direction: str
    packet: Packet
    rx_ns: int
    duplicate: bool = False
    emitted_ns: int = 0  # the signal left the sending transducer (start of on-air time)
    arrival_ns: int = 0  # its first arrival at the receiving modem, by that modem's clock; 0 = not timed


# Every fate a transmission can have (schemas/link.proto LinkTransmission.fate says what each means); the fake
# link's scripted loss is "lost_script".
FATES = ("delivered", "lost_range", "lost_random", "lost_burst", "queue_drop", "expired", "oversize", "duplicate",
         "lost_script", "dark", "dark_in_flight")  # fmt: skip


@dataclass
class Record:
    """The fate of one transmission (-> LinkTransmission)."""

    direction: str
    seq: int
    kind: str
    size_bytes: int
    tx_ns: int
    fate: str
    rx_ns: int = 0
    range_m: float = 0.0
    propagation_s: float = 0.0
    queue_s: float = 0.0
    latency_s: float = 0.0
    serialization_s: float = 0.0
    hold_s: float = 0.0

    @property
    def delivered(self) -> bool:
        return self.fate in ("delivered", "duplicate")

    @property
    def delay_s(self) -> float:
        return (self.rx_ns - self.tx_ns) / 1e9 if self.delivered else 0.0


@dataclass
class _Channel:
    loss: ch.LossModel
    toa_rng: np.random.Generator  # arrival-time jitter: its own stream, so timing never moves the losses
    late_rng: np.random.Generator  # late arrivals (reflections): another, so they never move the jitter
    queue: deque = field(default_factory=deque)
    busy_until_ns: int = 0
    priority_run: int = 0  # priority packets started in a row (params.priority_burst)
    last_sent_ns: dict[str, int] = field(default_factory=dict)  # kind -> when one last went on air (scheduler.py)


class LinkCore:
    def __init__(self, params: LinkParams, seed: int, range_fn: RangeFn, travel_fn: TravelFn | None = None):
        """travel_fn: the physical travel time for the receivers' arrival stamps (one-way travel time
        ranging); without it deliveries carry no arrival time."""
        self.p = params
        self.range_fn = range_fn
        self.travel_fn = travel_fn
        self.time_ns = 0
        self.counters: Counter[str] = Counter()
        self._channels = {
            d: _Channel(ch.LossModel(params, np.random.default_rng([seed, 0x4C494E4B, i])),
                        np.random.default_rng([seed, 0x544F41, i]), np.random.default_rng([seed, 0x4C415445, i]))  # fmt: skip
            for i, d in enumerate(DIRECTIONS)
        }
        self._events: list[tuple[int, int, str, Any]] = []
        self._order = itertools.count()
        self._deliveries: list[Delivery] = []
        self._records: list[Record] = []
        self.dark_ns: dict[str, int] = {}  # vehicle -> when its battery was cut off

    # ------------------------------------------------------------------ API
    def cut_off(self, vehicle: str, t_ns: int) -> None:
        """The vehicle's pack is disconnected from t_ns on (told before the model runs past t_ns)."""
        self.dark_ns.setdefault(vehicle, t_ns)

    def _dark(self, vehicle: str, t_ns: int) -> bool:
        return t_ns >= self.dark_ns.get(vehicle, t_ns + 1)

    def submit(self, direction: str, packet: Packet) -> None:
        """Hand a packet to the sending modem at packet.tx_ns (clamped to the core's time)."""
        if direction not in self._channels:
            raise ValueError(f"unknown direction {direction!r}")
        packet.tx_ns = max(packet.tx_ns, self.time_ns)
        self._run_until(packet.tx_ns)
        self.counters[f"{direction}:submitted"] += 1
        if packet.size_bytes > self.p.max_payload_bytes:
            self._record(direction, packet, "oversize")
            return
        chan = self._channels[direction]
        t = packet.tx_ns
        self._expire(direction, chan, t)
        if chan.busy_until_ns <= t and not chan.queue:
            self._start(direction, packet, t)
            return
        if len(chan.queue) >= self.p.queue_max:
            victim = self._queue_victim(chan.queue, packet)
            if victim is None:
                self._record(direction, packet, "queue_drop")
                return
            chan.queue.remove(victim)
            self._record(direction, victim, "queue_drop", queue_s=(t - victim.tx_ns) / 1e9)
        if packet.kind in self.p.priority_kinds:  # ahead of the others, behind earlier priority packets
            ahead = sum(1 for p in chan.queue if p.kind in self.p.priority_kinds)
            chan.queue.insert(ahead, packet)
        else:
            chan.queue.append(packet)

    def _queue_victim(self, queue: deque, packet: Packet) -> Packet | None:
        """Which waiting packet a full queue drops to take `packet` (None: drop `packet` itself)."""
        if not queue:
            return None
        others = [p for p in queue if p.kind not in self.p.priority_kinds]
        if packet.kind in self.p.priority_kinds:
            candidates = others or ([queue[0]] if self.p.queue_policy == "drop-oldest" else [])
        else:
            candidates = others if self.p.queue_policy == "drop-oldest" else []
        if not candidates:
            return None
        return candidates[0] if self.p.queue_policy == "drop-oldest" else candidates[-1]

    def advance(self, now_ns: int) -> tuple[list[Delivery], list[Record]]:
        """Run the model to now_ns; returns (deliveries due, in rx order) and new records."""
        self._run_until(max(now_ns, self.time_ns))
        out = self._deliveries, self._records
        self._deliveries, self._records = [], []
        return out

    def queue_length(self, direction: str) -> int:
        return len(self._channels[direction].queue)

    # ------------------------------------------------------------------ model
    def _run_until(self, t_ns: int) -> None:
        while self._events and self._events[0][0] <= t_ns:
            when, _, kind, data = heapq.heappop(self._events)
            if kind == "free":
                chan = self._channels[data]
                self._expire(data, chan, when)
                if chan.queue and chan.busy_until_ns <= when:
                    self._start(data, scheduler.next_packet(chan, self.p, when), when)
            elif self._dark(ENDS[data.direction][1], when):  # its record said delivered: this one overrides it
                self._record(data.direction, data.packet, "dark_in_flight", rx_ns=data.rx_ns)
            else:
                self._deliveries.append(data)
        self.time_ns = max(self.time_ns, t_ns)

    def _expire(self, direction: str, chan: _Channel, t_ns: int) -> None:
        """Drop the waiting packets whose time to live (params.ttl_s) ran out before t_ns: fate "expired",
        in the order they expired, each having waited exactly its ttl."""
        if not self.p.ttl_s or not chan.queue:
            return
        kept, expired = deque(), []
        for p in chan.queue:
            ttl = self.p.ttl_ns(p.kind)
            if ttl is not None and t_ns > p.tx_ns + ttl:
                expired.append((p.tx_ns + ttl, p))
            else:
                kept.append(p)
        if not expired:
            return
        chan.queue = kept
        for at_ns, p in sorted(expired, key=lambda e: e[0]):
            self._record(direction, p, "expired", queue_s=(at_ns - p.tx_ns) / 1e9)

    def _push(self, when: int, kind: str, data: Any) -> None:
        heapq.heappush(self._events, (when, next(self._order), kind, data))

    def _start(self, direction: str, pkt: Packet, t: int) -> None:
        chan = self._channels[direction]
        scheduler.started(chan, self.p, pkt.kind, t)
        if any(self._dark(v, t) for v in ENDS[direction]):  # this and everything queued behind it
            for p in (pkt, *chan.queue):
                self._record(direction, p, "dark", queue_s=(t - p.tx_ns) / 1e9)
            chan.queue.clear()
            return
        rng = self.range_fn(t)
        if rng is None:
            self.counters["range_unknown"] += 1
            rng = 0.0
        fate = chan.loss.fate(rng, pkt.size_bytes)
        ser = ch.serialization_s(self.p, pkt.size_bytes)
        prop = ch.propagation_s(self.p, rng)
        lat = chan.loss.latency_s()
        hold = chan.loss.reorder_hold_s() if fate == "delivered" else 0.0
        chan.busy_until_ns = t + ch.ns(ser)
        if ser > 0:
            self._push(chan.busy_until_ns, "free", direction)
        rx = t + ch.ns(ser + prop + lat + hold)
        common = dict(
            range_m=rng, propagation_s=prop, queue_s=(t - pkt.tx_ns) / 1e9, latency_s=lat, serialization_s=ser
        )
        self._record(direction, pkt, fate, rx_ns=rx if fate == "delivered" else 0, hold_s=hold, **common)
        if fate != "delivered":
            return
        arrival = self._arrival_ns(direction, chan, t)
        self._push(rx, "deliver", Delivery(direction, pkt, rx, emitted_ns=t, arrival_ns=arrival))
        if chan.loss.duplicate():
            rx2 = rx + ch.ns(self.p.duplicate_delay_s)
            self._record(direction, pkt, "duplicate", rx_ns=rx2, hold_s=hold, **common)
            self._push(rx2, "deliver", Delivery(direction, pkt, rx2, duplicate=True, emitted_ns=t, arrival_ns=arrival))

    def _arrival_ns(self, direction: str, chan: _Channel, emitted_ns: int) -> int:
        """When the receiving modem stamps the signal's first arrival: emission + the physical travel
        time (whether or not the delivery models propagation) + detection jitter (+ now and then a later
        path) + its clock minus the sender's (the UUV's minus the USV's at the UUV, the negative at the USV)."""
        travel = self.travel_fn(direction, emitted_ns) if self.travel_fn is not None else None
        if travel is None:
            self.counters["arrival_untimed"] += 1
            return 0
        jitter = chan.toa_rng.normal(0.0, self.p.toa_jitter_s) if self.p.toa_jitter_s > 0 else 0.0
        p_late = self.p.late_arrival_probability
        if p_late > 0 and chan.late_rng.random() < p_late:
            jitter += chan.late_rng.uniform(0.0, self.p.late_arrival_max_s)
            self.counters[f"{direction}:late_arrival"] += 1
        offset = self.p.clock_offset_at(emitted_ns * 1e-9)
        return emitted_ns + ch.ns(travel + jitter + (offset if direction == "usv_to_uuv" else -offset))

    def _record(self, direction: str, pkt: Packet, fate: str, **kw) -> None:
        self.counters[f"{direction}:{fate}"] += 1
        self._records.append(Record(direction, pkt.seq, pkt.kind, pkt.size_bytes, pkt.tx_ns, fate, **kw))
