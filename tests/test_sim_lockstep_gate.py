"""The lock-step gate waits for the nodes the clock source started with, even before they report."""

from __future__ import annotations

import threading
from types import SimpleNamespace

import zenoh

from coopnav import schemas
from coopnav.lockstep import LockstepGate

S = 1_000_000_000


class FakeSession:
    """Just what LockstepGate declares: a status subscriber and a liveliness subscriber."""

    def __init__(self):
        self.handlers = {}

    def declare_subscriber(self, key, handler, **kw):
        self.handlers[key] = handler
        return SimpleNamespace(undeclare=lambda: None)

    def liveliness(self):
        return self

    def alive(self, node: str) -> None:
        self.handlers["sys/alive/*"](SimpleNamespace(key_expr=f"sys/alive/{node}", kind=zenoh.SampleKind.PUT))

    def gone(self, node: str) -> None:
        self.handlers["sys/alive/*"](SimpleNamespace(key_expr=f"sys/alive/{node}", kind=zenoh.SampleKind.DELETE))

    def report(self, node: str, processed_s: float, lockstep: bool = True) -> None:
        st = schemas.msgs.NodeStatus(node=node, processed_ns=int(processed_s * S), lockstep=lockstep)
        self.handlers["sys/status/*"](SimpleNamespace(payload=SimpleNamespace(to_bytes=st.SerializeToString)))


def gate_with(session) -> LockstepGate:
    expected = ["uuv_nav-ins", "uuv_autopilot", "mavlink_gateway", "router"]
    return LockstepGate(session, "sim", max_lag_s=1.0, exclude=["router"], expected=expected)


def test_an_expected_node_is_waited_for_before_its_first_report():
    session = FakeSession()
    gate = gate_with(session)
    for node in ("uuv_nav-ins", "uuv_autopilot", "mavlink_gateway", "router", "late_joiner"):
        session.alive(node)
    assert gate._laggard(int(0.9 * S)) is None  # within max_lag of the start
    assert gate._laggard(int(1.1 * S)) == "mavlink_gateway"  # has not reported: counts as at 0 s
    session.report("mavlink_gateway", 0.3, lockstep=False)  # reports: not a lock-step node
    session.report("uuv_autopilot", 0.5)
    assert gate._laggard(int(1.1 * S)) == "uuv_nav-ins"
    session.report("uuv_nav-ins", 0.2)
    assert gate._laggard(int(1.1 * S)) is None  # the router never is; late_joiner only once it reports
    session.report("late_joiner", 0.0)
    assert gate._laggard(int(1.1 * S)) == "late_joiner"


def test_a_node_gone_before_it_reports_is_not_waited_for():
    session = FakeSession()
    gate = gate_with(session)
    session.alive("uuv_autopilot")  # uuv_nav-ins never came alive
    assert gate._laggard(int(5 * S)) == "uuv_autopilot"
    session.report("uuv_autopilot", 4.5)
    assert gate._laggard(int(5 * S)) is None


def test_the_cached_clear_bound_is_dropped_when_a_node_joins():
    """wait() skips the scan while now is below min(processed) + max_lag, and scans again as
    soon as a node joins (its first report, or its liveliness), so a joiner is never skipped."""
    session = FakeSession()
    gate = LockstepGate(session, "sim", max_lag_s=1.0)
    session.alive("uuv_autopilot")
    session.alive("late_joiner")  # alive, but joins the lock-step only with its first report
    session.report("uuv_autopilot", 2.0)
    stop = threading.Event()
    assert gate.wait(int(2.5 * S), stop) == 0.0
    assert gate._clear_until == 3 * S  # the autopilot's 2 s + 1 s of lag
    session.report("late_joiner", 0.5)  # behind: 2.5 s - 0.5 s > 1 s
    threading.Timer(0.2, stop.set).start()
    assert gate.wait(int(2.5 * S), stop) >= 0.15  # blocked (until stopped) instead of using the old bound
    assert gate.last_waited_for == "late_joiner"


def test_a_node_back_on_the_bus_rejoins_at_the_clocks_time_not_where_it_left():
    """Its session's lease expired (a frozen process) or it was restarted: the clock went on without it,
    and it gets no input while the clock waits for it. Counted where it left, it would hold the clock
    for good; it is waited for again from the clock's time on."""
    session = FakeSession()
    gate = gate_with(session)
    stop = threading.Event()
    others = ("uuv_nav-ins", "mavlink_gateway")
    for node in (*others, "uuv_autopilot"):
        session.alive(node)
        session.report(node, 2.0)
    session.gone("uuv_autopilot")  # at 2 s of sim time
    assert gate._laggard(int(3.5 * S)) == "mavlink_gateway"  # the others are still waited for (in name order)...
    for node in others:
        session.report(node, 9.5)
    assert gate.wait(int(10 * S), stop) == 0.0  # ...not the one that left
    session.report("uuv_autopilot", 0.0)  # a restarted process reports 0 s at its start, then its token
    session.alive("uuv_autopilot")
    for node in others:
        session.report(node, 10.5)
    assert gate._laggard(int(10.9 * S)) is None  # within max_lag of 10 s, where the clock was when it came back
    assert gate._laggard(int(11.1 * S)) == "uuv_autopilot"  # and waited for from there
    session.report("uuv_autopilot", 10.5)
    assert gate._laggard(int(11.1 * S)) is None


def test_a_departed_lock_step_node_is_waited_for_where_it_was_until_departed_wait_s_passes():
    session = FakeSession()
    gate = LockstepGate(session, "sim", max_lag_s=1.0, departed_wait_s=0.3)
    for node in ("uuv_nav-ins", "recorder"):
        session.alive(node)
    session.report("uuv_nav-ins", 5.0)
    session.report("recorder", 5.0, lockstep=False)
    session.gone("uuv_nav-ins")  # crashed at 5 s of sim time: its restart takes wall time
    session.gone("recorder")  # not a lock-step node: never waited for
    assert gate._laggard(int(6.5 * S)) == "uuv_nav-ins"  # the clock does not run on without it...
    session.report("uuv_nav-ins", 0.0)  # ...the restarted process starts, and comes back within the wait
    session.alive("uuv_nav-ins")
    assert gate._laggard(int(5.9 * S)) is None and gate._laggard(int(6.5 * S)) == "uuv_nav-ins"
    session.report("uuv_nav-ins", 6.0)
    assert gate._laggard(int(6.5 * S)) is None
    session.gone("uuv_nav-ins")  # gone for good: waited for departed_wait_s, then no longer
    stop, warnings = threading.Event(), []
    log = SimpleNamespace(warning=lambda *a: warnings.append(a[0] % a[1:]))
    assert 0.2 < gate.wait(int(8 * S), stop, log=log) < 2.0
    assert gate.departed_given_up == ["uuv_nav-ins"] and gate._laggard(int(9 * S)) is None
    assert warnings == ["uuv_nav-ins left the bus 0.3 s ago and is not back: no longer waited for"]


def test_without_departed_wait_s_a_departed_node_is_not_waited_for():
    session = FakeSession()
    gate = LockstepGate(session, "sim", max_lag_s=1.0)
    session.alive("uuv_nav-ins")
    session.report("uuv_nav-ins", 5.0)
    session.gone("uuv_nav-ins")
    assert gate._laggard(int(9 * S)) is None
