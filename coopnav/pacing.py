"""Data-driven command pacing for the vehicle commanders (pure: no I/O, no clock).

A commander's output must be a function of its input *data*, not of when messages happen to
arrive, so that the simulator's actuation rule (services/sim/actuation.py) makes whole runs
repeatable. Two pieces:

* `OrderedInputs` holds each trigger sample (the autopilot's NavPose, the follower's AHRS)
  until every auxiliary stream (DVL; GNSS) has shown a sample at least as late, then
  releases it with the auxiliary samples up to its time, in time order: which DVL sample
  goes with a pose is the latest with sample time <= the pose's, whatever the interleaving
  of the two streams on the bus. An auxiliary stream silent for idle_s of data time (the
  trigger stream that far ahead of its last sample, or of the first trigger if it never
  spoke) is not waited for.
  With `causal=True` nothing is held: a trigger is released as it arrives with the
  auxiliary samples stamped strictly *before* it. That is the same choice, without the
  wait, whenever every such sample is sure to have arrived first: the auxiliary stream and
  the trigger's own inputs come from one publisher (the simulator) and the bus keeps
  causal order (coopnav/node.py queues in wire order; the router forwards each link in
  order), so an auxiliary sample published in an earlier step than the data behind the
  trigger is always queued before the trigger. Samples stamped at the trigger's own time
  are left for the next trigger: whether they beat it is a race.
* `CommandGrid` picks the trigger samples that get a command: the first at or after each
  multiple of the control period. `next_due_ns` is the promise sent with each command
  (ThrusterCommand.next_sample_ns): the next command's sample time is at least that.

    inputs, grid = OrderedInputs(("dvl",)), CommandGrid(0.1)
    for r in inputs.push_trigger(t_ns, pose) + inputs.push_aux("dvl", t_dvl, dvl):
        ...apply r.aux (kind, t_ns, item) in order, then r.item...
        if grid.due(r.t_ns): command(r.t_ns, next_sample_ns=grid.next_due_ns)
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

MAX_QUEUED_AUX = 2000  # per stream, while no trigger comes (bounded memory)


@dataclass
class Release:
    t_ns: int
    item: Any
    aux: list[tuple[str, int, Any]] = field(default_factory=list)  # (kind, t_ns, item), time order


class OrderedInputs:
    def __init__(self, aux_kinds: tuple[str, ...], idle_s: float = 1.0, causal: bool = False):
        self.aux_kinds = tuple(aux_kinds)
        self.causal = causal
        self.idle_ns = int(round(idle_s * 1e9))
        self._triggers: deque[tuple[int, Any]] = deque()
        self._aux: dict[str, deque[tuple[int, Any]]] = {k: deque() for k in self.aux_kinds}
        self._aux_last: dict[str, int] = {}
        self._first_trigger: int | None = None
        self._last_trigger: int | None = None
        self.out_of_order = 0  # samples older than their stream's previous one (dropped)
        self.dropped_aux = 0

    def push_trigger(self, t_ns: int, item) -> list[Release]:
        if self._last_trigger is not None and t_ns <= self._last_trigger:
            self.out_of_order += 1
            return []
        if self._first_trigger is None:
            self._first_trigger = t_ns
        self._last_trigger = t_ns
        self._triggers.append((t_ns, item))
        return self._release()

    def push_aux(self, kind: str, t_ns: int, item) -> list[Release]:
        last = self._aux_last.get(kind)
        if last is not None and t_ns <= last:
            self.out_of_order += 1
            return []
        self._aux_last[kind] = t_ns
        q = self._aux[kind]
        q.append((t_ns, item))
        if len(q) > MAX_QUEUED_AUX:
            q.popleft()
            self.dropped_aux += 1
        return self._release()

    def _ready(self, t_ns: int) -> bool:
        if self.causal:
            return True
        for kind in self.aux_kinds:
            last = self._aux_last.get(kind)
            if last is not None and last >= t_ns:
                continue
            ref = last if last is not None else self._first_trigger
            if self._last_trigger - ref > self.idle_ns:
                continue  # silent stream: not waited for
            return False
        return True

    def _release(self) -> list[Release]:
        out = []
        while self._triggers and self._ready(self._triggers[0][0]):
            t_ns, item = self._triggers.popleft()
            aux = []
            for kind in self.aux_kinds:
                q = self._aux[kind]
                while q and (q[0][0] < t_ns if self.causal else q[0][0] <= t_ns):
                    ta, a = q.popleft()
                    aux.append((kind, ta, a))
            aux.sort(key=lambda x: x[1])  # stable: equal times keep the aux_kinds order
            out.append(Release(t_ns, item, aux))
        return out


class CommandGrid:
    def __init__(self, period_s: float):
        self.period_ns = max(1, int(round(period_s * 1e9)))
        self.next_due_ns = 0

    def due(self, t_ns: int) -> bool:
        """True for the first sample at or after the next multiple of the period."""
        if t_ns < self.next_due_ns:
            return False
        self.next_due_ns = (t_ns // self.period_ns + 1) * self.period_ns
        return True
