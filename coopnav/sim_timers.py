"""A node's timers on simulation time (pure: the node's clock drives them, `fire` at each advance).

`every` fires each period from a first due time (a period from now, or `start_s` from now), `after` once; a
timer due several times within one advance fires once and is due again a period after now (a backlog is never
fired in a burst); a cancelled timer is dropped when it comes due. Ties fire in the order they were made.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass(order=True)
class Timer:
    due_ns: int
    order: int
    period_ns: int = field(compare=False)
    fn: Callable[[int], None] = field(compare=False)
    cancelled: bool = field(default=False, compare=False)

    def cancel(self) -> None:
        self.cancelled = True


class SimTimers:
    def __init__(self):
        self._heap: list[Timer] = []
        self._order = itertools.count()

    def every(self, now_ns: int, period_s: float, fn: Callable[[int], None], start_s: float | None = None) -> Timer:
        period_ns = int(round(period_s * 1e9))
        first = now_ns + (period_ns if start_s is None else int(start_s * 1e9))
        return self._push(Timer(first, next(self._order), period_ns, fn))

    def after(self, now_ns: int, delay_s: float, fn: Callable[[int], None]) -> Timer:
        return self._push(Timer(now_ns + int(round(delay_s * 1e9)), next(self._order), 0, fn))

    def fire(self, now_ns: int, call: Callable[[str, Callable[[int], None], int], None]) -> None:
        """Every timer due at now_ns: call(tag, fn, now_ns) (the node's guard: a failing timer is counted)."""
        while self._heap and self._heap[0].due_ns <= now_ns:
            t = heapq.heappop(self._heap)
            if t.cancelled:
                continue
            call(f"timer:{getattr(t.fn, '__name__', 'fn')}", t.fn, now_ns)
            if t.period_ns > 0:
                t.due_ns += t.period_ns
                if t.due_ns <= now_ns:  # never fire a backlog in a burst
                    t.due_ns = now_ns + t.period_ns
                heapq.heappush(self._heap, t)

    def _push(self, t: Timer) -> Timer:
        heapq.heappush(self._heap, t)
        return t
