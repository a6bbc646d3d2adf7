"""Deterministic time-ordered merge of the sensor streams.

Zenoh keeps each key's samples in order but not the order *across* keys: at --speed max
(and in replays) a DVL sample may arrive before an older AHRS one.  Estimates must not
depend on that, so inputs are released in sample-time order: the earliest queued sample is
released once every awaited stream has shown a sample at least as late (a k-way merge), or
has been silent for idle_s (it is then not waited for until it speaks again).  The latency
this adds is about one period of the slowest awaited stream (0.2 s at 5 Hz); GNSS is
awaited only while its last fix was valid (surfaced), sporadic streams (link) only when
their source publishes a horizon (`mark`: nothing earlier than t is still to come; the
acoustic link's LinkHorizon), which also exempts them from the idle rule up to promise_idle_s.
"""

from __future__ import annotations

import heapq
import itertools
from collections import defaultdict


class InputMerger:
    def __init__(self, awaited: tuple[str, ...], idle_s: float = 1.0, enabled: bool = True, promise_idle_s: float = 10.0,
                 promised: tuple[str, ...] = (), delay_ns: dict[str, int] | None = None):
        """awaited: stream kinds in tie-break order (equal sample times are released in this order); promised:
        those whose source will publish a horizon, waited for up to promise_idle_s from the start (not idle_s);
        delay_ns: kinds merged that long after their sample time (their horizon shifted with them)."""
        self.delay_ns = dict(delay_ns or {})
        self.awaited = set(awaited)
        self.rank = {k: i for i, k in enumerate(awaited)}
        self.idle_ns = int(idle_s * 1e9)
        self.promise_idle_ns = int(promise_idle_s * 1e9)  # a stream with a horizon: waited for this long
        self._promised: set[str] = set(promised)
        self.promises_broken = 0  # times a horizon stream went silent for promise_idle_s (a dead source)
        self.enabled = enabled
        self._heap: list = []
        self._order = itertools.count()
        self._last: dict[str, int] = {}
        self._queued: dict[str, int] = defaultdict(int)
        self._newest = None
        self._first = None
        self.optional: set[str] = set()  # awaited kinds currently not waited for (e.g. GNSS submerged)

    def push(self, kind: str, t_ns: int, msg) -> list[tuple[str, object]]:
        if not self.enabled:
            return [(kind, msg)]
        t_ns += self.delay_ns.get(kind, 0)
        heapq.heappush(self._heap, (t_ns, self.rank.get(kind, len(self.rank)), next(self._order), kind, msg))
        self._queued[kind] += 1
        last = self._last.get(kind)
        if last is None or t_ns > last:
            self._last[kind] = t_ns
        if self._newest is None or t_ns > self._newest:
            self._newest = t_ns
        if self._first is None or t_ns < self._first:
            self._first = t_ns
        return self._release()

    def _blocking(self, t_head: int, kind_head: str) -> bool:
        optional, queued, last_of = self.optional, self._queued, self._last
        for k in self.awaited:
            if k in optional or k == kind_head or queued[k] > 0:
                continue  # its queued samples are all >= t_head (each stream is in order)
            last = last_of.get(k)
            if last is None:  # never seen: wait for it (at most idle_s after the first input)
                last = self._first - 1
            if last >= t_head:
                continue
            if self._newest - last > (self.promise_idle_ns if k in self._promised else self.idle_ns):
                if k in self._promised:
                    self._promised.discard(k)  # its source is gone: wait no more until it marks again
                    self.promises_broken += 1
                continue  # silent stream: do not wait for it
            return True
        return False

    def mark(self, kind: str, t_ns: int) -> list[tuple[str, object]]:
        """The source of `kind` promises no sample earlier than t_ns is still to come (its horizon)."""
        if not self.enabled:
            return []
        t_ns += self.delay_ns.get(kind, 0)
        self._promised.add(kind)
        if self._last.get(kind) is None or t_ns > self._last[kind]:
            self._last[kind] = t_ns
        return self._release()

    def _release(self) -> list[tuple[str, object]]:
        out = []
        heap = self._heap
        while heap:
            head = heap[0]
            if self._blocking(head[0], head[3]):
                break
            heapq.heappop(heap)
            self._queued[head[3]] -= 1
            out.append((head[3], head[4]))
        return out

    def flush(self) -> list[tuple[str, object]]:
        out = []
        while self._heap:
            _, _, _, kind, msg = heapq.heappop(self._heap)
            self._queued[kind] -= 1
            out.append((kind, msg))
        return out


def merger_for(ordered_inputs: str, method: str, link_delay_s: float) -> InputMerger:
    """The navigation's merge for its config (NavConfig.ordered_inputs).

    delayed_link: the sensors come from one publisher in time order (its wire order). A link delivery is
    merged link_delay_s after its delivery time and waits there for the AHRS stream (the filter's clock);
    a sensor sample waits only for the link's horizon plus link_delay_s, which the horizon of a tick the
    simulator has stepped to has passed, so no wait needs a later tick (which waits for the pose this
    sample gives the autopilot). Before the mission starts the simulator runs ahead of the link's first
    horizon (nobody commands yet): the link is a promised stream from the start, or the idle rule would
    pass it by.
    """
    sensors = ("ahrs", "dvl", "depth", "gnss", "mbes")  # the simulator's order within a step
    if ordered_inputs == "delayed_link":
        if method != "coop":  # only coop takes link deliveries: arrival order is time order
            return InputMerger((), enabled=False)
        return InputMerger(("link", "ahrs"), idle_s=1.5, promised=("link",),
                           delay_ns={"link": int(round(link_delay_s * 1e9))})
    awaited = sensors + (("link",) if ordered_inputs == "all" and method == "coop" else ())
    return InputMerger(awaited, idle_s=1.5, enabled=ordered_inputs != "off")
