"""The follower's delivery shim keeps the publish order across keys (real router, two sessions)."""

import queue
import time

import pytest

from coopnav import bus
from services.usv_follower import ordered_delivery

pytestmark = pytest.mark.system
KEYS = ("test/order/ahrs", "test/order/gnss", "test/order/usbl")


def test_samples_of_different_keys_are_queued_in_publish_order(router):
    assert ordered_delivery.supported()
    got: queue.SimpleQueue = queue.SimpleQueue()
    with bus.open_session(router) as sub_session, bus.open_session(router) as pub_session:
        session = ordered_delivery._DirectCallbackSession(sub_session)
        subs = [
            session.declare_subscriber(k, lambda s: got.put(int(s.payload.to_bytes()))) for k in KEYS
        ]
        deadline = time.monotonic() + 10
        while got.empty():  # routes ready: a probe on every key comes through
            assert time.monotonic() < deadline
            for k in KEYS:
                pub_session.put(k, b"-1")
            time.sleep(0.05)
        time.sleep(0.2)
        while not got.empty():
            got.get()
        n = 0
        for _ in range(30):  # bursts of interleaved samples, as the simulator publishes its streams
            for _ in range(20):
                for k in KEYS:
                    pub_session.put(k, str(n).encode())
                    n += 1
        seen = [got.get(timeout=5) for _ in range(n)]
        assert seen == list(range(n))
        for s in subs:
            s.undeclare()
