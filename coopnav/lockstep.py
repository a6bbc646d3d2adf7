"""Lock-step for `--speed max`: the clock source waits for lagging consumers.

Every node reports the sim time it has fully processed (NodeStatus on
sys/status/<node>); alive nodes come from liveliness tokens (sys/alive/<node>).
The simulator calls `wait(now_ns)` before each step: it returns once every alive
lock-step node is within `max_lag_ns` of `now_ns`, so nothing is dropped for lag
and results do not depend on machine load.

An alive node joins the lock-step with its first report, except the `expected` ones (the
nodes the clock source waited for before starting its clock): those count as lock-step
nodes at 0 s until they report. A node reports once at start, before its liveliness token
and usually before the clock source subscribed (it starts last), and then only when its
clock advances; without `expected` the clock source ran free at the start until each
node's first report arrived, and a node stalled at its first message fell seconds behind.
`exclude` lists alive ids never waited for (the router).

A lock-step node whose liveliness goes (a crash, a frozen process whose session's lease
expired) is still waited for, where it was, for `departed_wait_s` of wall time (0: not at all):
a restarted process then resumes about where the old one stopped instead of the clock having
run on for as long as the restart took (wall time, which would make the run depend on it).
One that comes back is waited for from the clock's time on.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable

import zenoh

from coopnav import bus, schemas


class LockstepGate:
    def __init__(
        self,
        session: zenoh.Session,
        self_id: str,
        max_lag_s: float = 0.5,
        stall_warn_s: float = 10.0,
        exclude: Iterable[str] = (),
        expected: Iterable[str] = (),
        departed_wait_s: float = 0.0,
    ):
        self.self_id = self_id
        self.departed_wait_s = departed_wait_s
        self.max_lag_ns = int(max_lag_s * 1e9)
        self.stall_warn_s = stall_warn_s
        self.exclude = set(exclude) | {self_id}
        self.expected = set(expected) - self.exclude
        self._cond = threading.Condition()
        self._processed: dict[str, int] = {}
        self._lockstep: dict[str, bool] = {}
        self._alive: set[str] = set()
        self.waited_s = 0.0
        self.last_waited_for = ""
        # Sim times up to which no node can lag (min processed + max lag, as last computed):
        # reports only raise it, so it stays valid until a node joins (then it is reset).
        self._clear_until = -1
        self._now_ns = 0  # the latest time wait() was asked for: where the clock source is
        self._left: dict[str, float] = {}  # nodes whose liveliness went away -> monotonic time it went
        self.departed_given_up: list[str] = []  # departed nodes no longer waited for (departed_wait_s passed)
        self._given_up_logged = 0
        status_cls = schemas.msgs.NodeStatus
        self._subs = [
            session.declare_subscriber("sys/status/*", bus.direct(lambda s: self._on_status(status_cls, s))),
            session.liveliness().declare_subscriber("sys/alive/*", bus.direct(self._on_alive), history=True),
        ]

    def _on_status(self, cls, sample) -> None:
        try:
            st = cls.FromString(sample.payload.to_bytes())
        except Exception:
            return
        with self._cond:
            if st.node not in self._processed or st.lockstep != self._lockstep[st.node]:
                self._clear_until = -1  # a node joins (or leaves) the lock-step
            self._processed[st.node] = max(self._processed.get(st.node, 0), st.processed_ns)
            self._lockstep[st.node] = st.lockstep
            self._cond.notify_all()

    def _on_alive(self, sample) -> None:
        node = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._cond:
            self._clear_until = -1
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(node)
                if node in self._left and node in self._processed:
                    # Back (a restarted process, or one whose session's lease expired): the clock went on
                    # without it, and what it missed will not come again. Waiting for the time it had
                    # reached would hold the clock for input that only the clock can bring: it rejoins
                    # at the clock's time and is waited for from there.
                    self._processed[node] = max(self._processed[node], self._now_ns)
                self._left.pop(node, None)
                if node in self.departed_given_up:
                    self.departed_given_up.remove(node)
            else:
                self._alive.discard(node)
                self._left[node] = time.monotonic()
            self._cond.notify_all()

    def alive(self) -> set[str]:
        with self._cond:
            return set(self._alive)

    def processed(self) -> dict[str, int]:
        """The sim time (ns) each node last reported as processed."""
        with self._cond:
            return dict(self._processed)

    def is_alive(self, node: str) -> bool:
        return node in self._alive  # a set membership test is atomic under the GIL: no lock, no copy

    def _departed_waited_for(self) -> set[str]:
        """Lock-step nodes gone for less than departed_wait_s: the clock waits for them to come back (a
        restarting process, a frozen one), where they were, instead of running on without them."""
        if not self.departed_wait_s or not self._left:
            return set()
        now = time.monotonic()
        out = set()
        for node, left_at in list(self._left.items()):
            if not self._lockstep.get(node, False) or node in self.departed_given_up:
                continue
            if now - left_at < self.departed_wait_s:
                out.add(node)
            else:
                self.departed_given_up.append(node)
        return out

    def _counted(self) -> dict[str, int]:
        """Processed sim time of every node the lock-step waits for."""
        out = {}
        for node in sorted((self._alive | self._departed_waited_for()) - self.exclude):
            if node in self._processed:
                if self._lockstep[node]:
                    out[node] = self._processed[node]
            elif node in self.expected:
                out[node] = 0
            # else: joins with its first report (alive peers that never report: the router)
        return out

    def _laggard(self, now_ns: int) -> str | None:
        """The first counted node more than max_lag behind now_ns; with none, it also
        records the bound up to which wait() may skip this scan."""
        counted = self._counted()
        for node, processed in counted.items():
            if now_ns - processed > self.max_lag_ns:
                return node
        self._clear_until = min(counted.values(), default=now_ns) + self.max_lag_ns
        return None

    def wait(self, now_ns: int, stop: threading.Event, log=None, on_block=None, on_stall=None) -> float:
        """Block until no alive lock-step node lags more than max_lag behind now_ns.

        on_block() runs once, outside the lock, before blocking (the clock source sends what
        it still holds: the laggard may need it). on_stall() runs, outside the lock, every
        stall_warn_s of waiting (the simulator reports whom it waits for: a run stuck here is
        failed by its supervisor, naming that node)."""
        self._now_ns = now_ns
        if now_ns <= self._clear_until:  # read without the lock: it only grows between resets
            return 0.0
        with self._cond:
            if self._laggard(now_ns) is None:
                return 0.0
        if on_block is not None:
            on_block()
        t0 = time.perf_counter()
        stalls = 0
        while not stop.is_set():
            with self._cond:
                lag = self._laggard(now_ns)
                if lag is None:
                    break
                self.last_waited_for = lag
                self._cond.wait(timeout=0.05)
            if time.perf_counter() - t0 > (stalls + 1) * self.stall_warn_s:
                stalls += 1
                if log and stalls == 1:
                    log.warning("waiting %.0f s for %s to catch up with sim time", self.stall_warn_s, lag)
                if on_stall is not None:
                    on_stall()
        dt = time.perf_counter() - t0
        self.waited_s += dt
        if log and len(self.departed_given_up) > self._given_up_logged:
            for node in self.departed_given_up[self._given_up_logged:]:
                log.warning("%s left the bus %.3g s ago and is not back: no longer waited for", node,
                            self.departed_wait_s)
            self._given_up_logged = len(self.departed_given_up)
        return dt

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
