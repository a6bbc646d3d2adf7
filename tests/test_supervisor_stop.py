"""The supervisor's stop, without processes: what it publishes before it stops anything."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

from coopnav.config import Scenario
from coopnav.supervisor import Supervisor


class FakeNode:
    now_ns = 42_000_000_000

    def __init__(self):
        self.published = []

    def publish(self, key, msg):
        self.published.append((key, msg.node, msg.event))


def test_a_router_restart_in_the_last_second_has_its_events_published_before_the_stop(tmp_path):
    """Its crash and restart wait for the clock to run on 1 s (_check_router); a run that ends first
    publishes them at its stop, once the recorder is back on the bus."""
    sup = Supervisor(Scenario(), tmp_path, port=1)
    sup.node = FakeNode()
    sup.router.events = [("router", "crash", -9), ("router", "restart", 0, 1234)]
    sup.children = [SimpleNamespace(plan=SimpleNamespace(node_id="recorder", after=[]), proc=object())]
    back = threading.Timer(0.3, lambda: sup.status.alive.add("recorder"))  # the recorder's session reconnects
    t0 = time.monotonic()
    back.start()
    sup._publish_router_events_before_stopping()
    assert time.monotonic() - t0 >= 0.25  # it waited for the recorder
    assert sup.node.published == [("sys/events", "router", "crash"), ("sys/events", "router", "restart")]
    assert sup.router.events == []
    sup._publish_router_events_before_stopping()  # published once
    assert len(sup.node.published) == 2
