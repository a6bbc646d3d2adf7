"""Work-around: deliver this node's subscriptions in arrival order across keys.

coopnav.node enqueues every sample for the main loop from a zenoh callback, but
zenoh-python runs a plain Python callback on a thread of its own per subscription
(`zenoh.handlers.Callback(..., indirect=True)`, the default). The main loop then sees
samples of *different* keys in whatever order those threads got the GIL, not in the
order they came off the wire: in a loopback test with three keys published in turn,
50 of 50 bursts came out of order (0 of 50 with indirect=False). For the follower that
means a raw USBL ping can be handled after an AHRS sample published two seconds of sim
time later, so it cannot know which fixes to wait for.

`install(node)` wraps the node's session so the subscriptions the node declares run
their (tiny, non-blocking) enqueue callback directly on the zenoh receive thread:
samples from one publisher session (the simulator) are then queued in publish order.
The proper fix is the same one-line change in coopnav.node._subscribe (reported to the
lead); this shim only does it for the follower. `indirect` is marked unstable in
zenoh-python 1.x; on a zenoh without it the session is left as it is.
"""

from __future__ import annotations

import zenoh


class _DirectCallbackSession:
    """The node's session, except that declare_subscriber(key, fn) calls fn on the receive thread."""

    def __init__(self, session):
        self._session = session

    def declare_subscriber(self, key_expr, handler=None, **kw):
        if callable(handler) and not isinstance(handler, zenoh.handlers.Callback):
            handler = zenoh.handlers.Callback(handler, indirect=False)
        return self._session.declare_subscriber(key_expr, handler, **kw)

    def __getattr__(self, name):
        return getattr(self._session, name)


def supported() -> bool:
    try:
        zenoh.handlers.Callback(lambda _: None, indirect=False)
    except TypeError:
        return False
    return True


def install(node) -> bool:
    """Make the node's own subscriptions ordered; True if installed."""
    if not supported():
        node.log.warning("zenoh has no direct callbacks: cross-key arrival order not kept")
        return False
    node.session = _DirectCallbackSession(node.session)
    return True
