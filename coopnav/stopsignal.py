"""SIGTERM/SIGINT as a stop event, safely: every long-running process (services, the router, the
supervisor, a sweep) stops this way."""

from __future__ import annotations

import faulthandler
import logging
import os
import queue
import signal
import sys
import threading
from collections.abc import Callable

from coopnav import parent_watch

STUCK_STOP_DUMP_S = 4.0  # still running this long after SIGTERM/SIGINT: every thread's stack to stderr


def install_stop_handlers(
    stop: threading.Event,
    wake: list[Callable[[], None]] | None = None,
    dump_after_s: float | None = STUCK_STOP_DUMP_S,
) -> None:
    """SIGTERM/SIGINT set `stop` and call every function in `wake` (it may grow later).

    The handler only puts the signal into a SimpleQueue (whose put is reentrant, safe in a
    signal handler); a daemon thread takes it and does the rest. Setting the Event in the handler
    itself deadlocked now and then: the handler runs in the main thread between two bytecodes,
    and when those were inside stop.wait() or stop.set() the main thread already held the
    Event's lock (a plain, non-reentrant Lock), so stop.set() waited for itself forever (a
    recorder hung at shutdown this way and was killed).
    The wake-up is needed, not only tidy: CPython 3.11's SimpleQueue.get(timeout) waits
    forever when a signal handler runs during the wait and returns after the deadline (it
    then waits with a negative, i.e. infinite, timeout; threading's locks handle this case).
    A service blocked in Node.poll then never saw `stop` and was killed after its 5 s grace
    (1 in ~10 loaded runs of a link test); an item in the queue ends that wait.
    A process started by a run's supervisor or a sweep also stops so when that starter dies
    (coopnav/parent_watch.py)."""
    signals: queue.SimpleQueue[int] = queue.SimpleQueue()

    def stopper() -> None:
        while True:
            signals.get()
            if not stop.is_set() and dump_after_s is not None:
                # A shutdown that hangs (a zenoh call that never returns, say) says where: the
                # dump comes from a C watchdog thread, so it works even if the GIL is held.
                faulthandler.dump_traceback_later(dump_after_s, exit=False)
            stop.set()
            for fn in wake or ():
                fn()

    threading.Thread(target=stopper, name="stop-signal", daemon=True).start()

    def handler(signum, frame):
        signals.put(signum)

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    if parent_watch.stop_with_parent(signal.SIGTERM) == "gone":  # its starter died before it got here
        signals.put(signal.SIGTERM)


def end_process(code: int) -> None:
    """Flush the logs and standard streams and end the process now with `code`, skipping the interpreter's
    teardown. For a process whose zenoh session is closed and which has nothing else to finish: that teardown
    (zenoh's runtime threads, gtsam's, scipy's, pybullet's modules) costs 0.1-0.3 s of CPU per service at every
    stop, and once hung the router (3 of 59 loaded stops hung until killed; 0 of 90 without it)."""
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
