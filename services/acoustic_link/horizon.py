"""How far the link model may run: the sim time up to which every sender's packets are in.

A sender (the one publisher of a tx key) stamps each packet with the data time it was made
from (`tx_ns`) and reports in `sys/status/<sender>` the sim time it has fully processed. Both
leave the sender's one session, and the bus keeps their order: once a status says P, every
packet the sender made from data up to P has arrived, and any later one is stamped at or
after P. Running the model only up to min(now, P of every live sender) therefore starts each
transmission at its own tx_ns, whatever the machine load; running it to `now` would start a
packet that came late at its arrival instead, adding the sender's processing lag to the
acoustic delay. The price is that deliveries leave up to one status period (0.25 s of sim
time) after their rx time; they are stamped with it exactly.

A sender that has not reported yet, or whose progress is more than `stale_s` behind `now`
(gone or restarting: the lock-step keeps a live one within about 1 s), is not waited for.
"""

from __future__ import annotations


class SenderHorizon:
    def __init__(self, senders: tuple[str, ...], stale_s: float = 3.0):
        self.senders = tuple(senders)
        self.stale_ns = int(round(stale_s * 1e9))
        self.processed: dict[str, int] = {}
        self.stale_skips = 0  # limit() calls that passed over a stale sender

    def report(self, sender: str, processed_ns: int) -> None:
        if sender in self.senders:
            self.processed[sender] = max(self.processed.get(sender, 0), int(processed_ns))

    def limit(self, now_ns: int) -> int:
        """The sim time the model may run to."""
        limit = now_ns
        for sender in self.senders:
            p = self.processed.get(sender)
            if p is None:
                continue
            if now_ns - p > self.stale_ns:
                self.stale_skips += 1
                continue
            limit = min(limit, p)
        return limit


class TruthHorizon:
    """How far ground truth is in: the model needs the range at each transmission's start.

    The simulator's burst at tick T carries sim/clock(T) before the truth series ending at T,
    and a sender's status can let the model start a packet stamped between T - period and T
    on that clock tick. Its range would then come from the truth at T - period or from the
    series for T, whichever had been handled: a race (runs of one seed differed by a few µs
    in their delivery times). So while truth flows, the model runs only up to the newest
    truth sample of both vehicles, and runs again when the series arrives.

    Truth that stops (a test driver that publishes it once, a simulator gone) is not waited
    for: once `now` is more than one series period (the last gap between series ends) past
    the newest truth, or before two series have come, the limit is None (no limit).
    """

    def __init__(self, vehicles: tuple[str, ...]):
        self.vehicles = tuple(vehicles)
        self.newest: dict[str, int] = {}  # vehicle -> its newest truth sample time
        self.period: dict[str, int] = {}  # vehicle -> gap between its last two series ends

    def observe(self, vehicle: str, newest_ns: int) -> None:
        """A truth series for `vehicle` has been handled; its newest sample is at newest_ns."""
        last = self.newest.get(vehicle)
        if last is not None:
            if newest_ns <= last:
                return
            self.period[vehicle] = newest_ns - last
        self.newest[vehicle] = newest_ns

    def limit(self, now_ns: int) -> int | None:
        """The sim time the model may run to, as far as truth goes (None: truth does not bound it)."""
        if any(v not in self.period for v in self.vehicles):
            return None
        through = min(self.newest[v] for v in self.vehicles)
        if now_ns - through > max(self.period[v] for v in self.vehicles):
            return None  # stopped flowing: run on with the newest truth there is
        return through
