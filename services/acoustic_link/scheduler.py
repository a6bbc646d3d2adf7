"""Which waiting packet a free channel sends next (LinkParams.scheduler).

"priority" (the default): the queue in its order (core.submit puts packets of `priority_kinds` ahead of
the others, behind earlier ones of those kinds), except that after `priority_burst` priority packets in a
row the first of the others waiting goes.

"dynamic": by kind, as a modem driver's dynamic queue (Goby's acomms queue): a kind's priority grows
with the time since a packet of it last went on air,

    priority(kind, t) = value_base(kind) * (t - t_last(kind)) / ttl(kind)

(t_last: the link's start before its first; ttl: the kind's `ttl_s`, or RANK_TTL_S for a kind that never
expires). The oldest packet of the kind with the highest priority goes; between equal priorities, the packet
handed over first. A kind that waits gains on the others, the faster the more it is worth and the shorter
it lives: no kind is starved, and under a backlog each kind's share of the channel follows value / ttl.
`priority_kinds` still keep their place in a full queue (core._queue_victim), whichever scheduler runs.
"""

from __future__ import annotations

RANK_TTL_S = 1800.0  # a kind without a ttl ranks as if it lived this long (Goby's default ttl)


def next_packet(chan, params, t_ns: int):
    """Take the packet the free channel `chan` (core._Channel) sends at t_ns out of its queue."""
    if params.scheduler == "dynamic":
        return _by_value(chan, params, t_ns)
    return _by_priority(chan, params)


def started(chan, params, kind: str, t_ns: int) -> None:
    """A packet of `kind` went on air at t_ns (from the queue, or straight onto a free channel)."""
    chan.priority_run = chan.priority_run + 1 if kind in params.priority_kinds else 0
    chan.last_sent_ns[kind] = t_ns


def _by_priority(chan, params):
    burst, priority = params.priority_burst, params.priority_kinds
    if chan.priority_run >= burst and chan.queue[0].kind in priority:
        other = next((p for p in chan.queue if p.kind not in priority), None)
        if other is not None:
            chan.queue.remove(other)
            return other
    return chan.queue.popleft()


def _by_value(chan, params, t_ns: int):
    oldest: dict[str, object] = {}  # kind -> its packet handed over first
    for p in chan.queue:
        first = oldest.get(p.kind)
        if first is None or p.tx_ns < first.tx_ns:
            oldest[p.kind] = p

    def rank(p) -> tuple[float, int]:
        waited_s = (t_ns - chan.last_sent_ns.get(p.kind, 0)) / 1e9
        ttl_ns = params.ttl_ns(p.kind)
        ttl_s = RANK_TTL_S if ttl_ns is None else ttl_ns / 1e9
        return params.value_of(p.kind) * waited_s / ttl_s, -p.tx_ns

    best = max(oldest.values(), key=rank)
    chan.queue.remove(best)
    return best
