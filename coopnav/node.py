"""The thin I/O shell every service runs in.

A service declares a `ServiceSpec` (name, side, config model, publications,
subscriptions) and a `setup(node)` function that builds its pure core and wires
handlers. `run_service` (coopnav.service_main) parses the command line, validates
config, opens the one Zenoh session, declares liveliness, and runs the loop:

  * every subscription callback only enqueues (directly on zenoh's receive thread, so
    samples keep their wire order across keys); handlers run in the main thread, in
    arrival order, so a handler never races another;
  * time is the simulator's: `sim/clock` (10 Hz) and the stamp of every other message
    the simulator publishes (sensors, truth) advance `node.now_ns`, so a node fed by
    the simulator sees time at its data's resolution without a fast clock; sim-time
    timers (`node.every`, `node.after`) fire as it advances, and a NodeStatus reports
    the sim time fully processed, which the simulator's lock-step waits on;
  * a malformed or wrong-type payload is dropped, counted, and logged once per key;
  * a service on a vehicle (side "uuv" or "usv") runs on that vehicle's power: when the
    simulator says its battery is cut off (`<side>/failsafe`, reason "battery_cutoff") the
    node stands for a computer without power: no handler, timer or clock handler of the
    service runs any more, and it publishes nothing but its own sys/** reports (which keep
    the lock-step going);
  * SIGTERM/SIGINT set a stop event; the session is closed and the process exits 0.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import zenoh
from pydantic import BaseModel

from coopnav import bus, schemas, topics
from coopnav.config import Scenario
from coopnav.sim_timers import SimTimers, Timer

CLOCK_KEY = "sim/clock"
VEHICLES = ("uuv", "usv")
CUTOFF_REASON = "battery_cutoff"  # the simulator's FailsafeEvent when a vehicle's pack is disconnected
# NodeStatus every 0.25 s of sim time: well inside the simulator's lock-step lag bound
# (1 s), and each status costs a put plus three deliveries (lock-step, supervisor, recorder).
STATUS_PERIOD_NS = 250_000_000
PULL_CAPACITY = 1 << 16  # samples a pulled subscription holds before zenoh's receive thread waits
_WAKE = object()  # queued by Node.wake: ends a blocked poll, handled as nothing
PULL_NAP_MIN_S, PULL_NAP_MAX_S = 0.0005, 0.005  # an empty pulled subscription is re-checked after these (doubling)


def _item(index: int, sample) -> tuple[int, str, str, bytes]:
    """What the main loop dispatches: (handler index, key, encoding, payload), copied off zenoh's sample."""
    return index, str(sample.key_expr), str(sample.encoding), sample.payload.to_bytes()


@dataclass(frozen=True)
class ServiceSpec:
    name: str
    side: str  # "sim" | "uuv" | "usv" | "link" | "sys" | "gcs"
    config: type[BaseModel]
    publishes: tuple[str, ...] = ()  # key templates from the topic table
    subscribes: tuple[str, ...] = ()
    lockstep: bool = True  # the simulator waits for this node at --speed max
    clock_source: bool = False  # only the simulator
    description: str = ""

    @property
    def vehicle(self) -> str:
        """The vehicle whose battery powers this service ("" for the simulator, link, ground station, ...)."""
        return self.side if self.side in VEHICLES else ""


class Node:
    def __init__(
        self,
        spec: ServiceSpec,
        session: zenoh.Session,
        config: BaseModel,
        scenario: Scenario,
        instance: str = "",
        stop: threading.Event | None = None,
    ):
        self.spec = spec
        self.session = session
        self.config = config
        self.scenario = scenario
        self.instance = instance
        self.id = topics.node_id(spec.name, instance)
        self.log = logging.getLogger(self.id)
        self.stop_event = stop or threading.Event()
        self.now_ns = 0
        self.processed_ns = 0
        self.counters: dict[str, int] = defaultdict(int)
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._publishers: dict[str, tuple[Any, str]] = {}
        self._handlers: list[tuple[str, Callable, bool]] = []
        self._subscribers: list[Any] = []
        self._timers = SimTimers()
        self._seq: dict[str, int] = defaultdict(int)
        self._warned: set[str] = set()
        self._last_status_ns = -STATUS_PERIOD_NS
        self._token = None
        self._clock_handlers: list[Callable[[int], None]] = []
        self._ticks_time: dict[str, bool] = {}  # key -> published by the clock source (its stamp is sim time)
        self._on_stop: list[Callable[[], None]] = []
        self._pulled: tuple[int, Any] | None = None  # (handler index, subscriber) of subscribe_raw(only=True)
        self.dark = False  # the vehicle's battery is cut off: nothing in, nothing out but sys/**

    # ------------------------------------------------------------------ keys
    def key(self, template: str) -> str:
        return topics.resolve(template, self.spec.name, self.instance)

    # ------------------------------------------------------------------ publish
    def publish(self, template: str, msg, sample_ns: int | None = None) -> None:
        """Publish a schema'd message; fills header stamp (now), version and seq."""
        key = self.key(template)
        if self.dark and not key.startswith("sys/"):
            self.counters["dark_unsent"] += 1
            return
        pub = self._publishers.get(key)
        if pub is None:
            pub = self._declare_publisher(key)
        publisher, type_name = pub
        if type_name.startswith("foxglove."):
            payload = msg.encode()
        else:
            if msg.DESCRIPTOR.full_name != type_name:
                raise TypeError(f"{key} carries {type_name}, not {msg.DESCRIPTOR.full_name}")
            h = msg.header
            if not h.stamp_ns:
                h.stamp_ns = self.now_ns
            if sample_ns is not None:
                h.sample_ns = sample_ns
            h.version = schemas.versions().get(type_name, 1)
            self._seq[key] += 1
            h.seq = self._seq[key]
            payload = msg.SerializeToString()
        publisher.put(payload)

    def declare(self, template: str) -> None:
        """Declare a publisher up front, so the first samples find subscribers already matched."""
        key = self.key(template)
        if key not in self._publishers:
            self._declare_publisher(key)

    def _declare_publisher(self, key: str):
        topic = topics.lookup(key)
        publisher = self.session.declare_publisher(
            key,
            encoding=bus.encoding_for(topic.type),
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE,
        )
        self._publishers[key] = (publisher, topic.type)
        return self._publishers[key]

    # ------------------------------------------------------------------ subscribe
    def subscribe(self, template: str, handler: Callable[[Any], None]) -> None:
        """handler(msg) runs in the main loop with the decoded message."""
        self._subscribe(self.key(template), handler, raw=False)

    def subscribe_raw(self, keyexpr: str, handler: Callable[[str, str, bytes], None], only: bool = False) -> None:
        """handler(key, type_name, payload) for every sample (the recorder).

        only=True: this is the node's one subscription. If it also brings sim/clock (the
        recorder's "**"), its samples are pulled from a zenoh FIFO channel in batches by the
        main loop instead of pushed through a Python callback each (a callback takes the GIL on
        zenoh's receive thread: ~20 us a sample, most of the recorder's CPU); one subscription
        keeps wire order by itself, and once pulled the node refuses any later subscription.
        Without sim/clock in it, it is an ordinary callback subscription."""
        if only and self._handlers:
            raise RuntimeError(f"{self.id}: subscribe_raw(only=True) must be the node's one subscription")
        pulled = only and zenoh.KeyExpr(keyexpr).includes(zenoh.KeyExpr(CLOCK_KEY))
        self._subscribe(keyexpr, handler, raw=True, pulled=pulled)

    def on_clock(self, handler: Callable[[int], None]) -> None:
        """handler(now_ns) each time now_ns advances (a clock tick or a later-stamped
        sample from the simulator), after due timers fired and before that sample is handled."""
        self._clock_handlers.append(handler)

    def on_stop(self, fn: Callable[[], None]) -> None:
        self._on_stop.append(fn)

    def _subscribe(self, keyexpr: str, handler, raw: bool, pulled: bool = False) -> None:
        if self._pulled is not None:
            raise RuntimeError(f"{self.id}: {keyexpr}: the node already has its one (pulled) subscription")
        index = len(self._handlers)
        self._handlers.append((keyexpr, handler, raw))
        if pulled:
            self._pulled = (index, self.session.declare_subscriber(keyexpr, zenoh.handlers.FifoChannel(PULL_CAPACITY)))
            self._subscribers.append(self._pulled[1])
            return
        q = self._queue

        def enqueue(sample, index=index):
            q.put(_item(index, sample))

        # Direct (bus.direct): one publisher's samples (the simulator's) queue in publish order.
        self._subscribers.append(self.session.declare_subscriber(keyexpr, bus.direct(enqueue)))

    # ------------------------------------------------------------------ timers
    def every(self, period_s: float, fn: Callable[[int], None], start_s: float | None = None) -> Timer:
        """Call fn(now_ns) every period_s of *simulation* time (coopnav/sim_timers.py)."""
        return self._timers.every(self.now_ns, period_s, fn, start_s)

    def after(self, delay_s: float, fn: Callable[[int], None]) -> Timer:
        """Call fn(now_ns) once, delay_s of simulation time from now."""
        return self._timers.after(self.now_ns, delay_s, fn)

    def set_time(self, now_ns: int) -> None:
        """Advance the clock (the simulator, and replay tools)."""
        self.now_ns = now_ns
        self._fire_timers()
        self.processed_ns = now_ns
        self._maybe_report()

    def _fire_timers(self) -> None:
        self._timers.fire(self.now_ns, self._guard)

    # ------------------------------------------------------------------ loop
    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] += n

    def warn_once(self, tag: str, text: str) -> None:
        if tag not in self._warned:
            self._warned.add(tag)
            self.log.warning("%s (further occurrences are only counted)", text)

    def _guard(self, tag: str, fn, *args) -> None:
        try:
            fn(*args)
        except Exception:
            self.count(f"handler_error:{tag}")
            if tag not in self._warned:
                self._warned.add(tag)
                self.log.exception("handler %s failed (further failures are only counted)", tag)

    def _dispatch(self, item) -> None:
        index, key, encoding, payload = item
        keyexpr, handler, raw = self._handlers[index]
        got_type = bus.type_from_encoding(encoding)
        if raw:
            if self._advances_time(key) and (stamp := schemas.header_stamp_ns(payload)):
                self._advance(stamp)
            self._guard(keyexpr, handler, key, got_type, payload)
            return
        try:
            want = topics.type_of(key)
        except KeyError:
            self.count(f"unknown_key:{key}")
            self.warn_once(f"unknown:{key}", f"dropping sample on {key}: not in the topic table")
            return
        if got_type != want:
            self.count(f"wrong_type:{key}")
            self.warn_once(f"type:{key}", f"dropping sample on {key}: encoding {encoding!r}, expected {want}")
            return
        try:
            msg = schemas.decode(want, payload)
            if not want.startswith("foxglove."):
                # An older version is read, so recordings made before a version change still replay: the
                # fields added since take their defaults, whose meaning each schema's version note gives.
                # A newer version is refused.
                v = schemas.versions().get(want, 1)
                if msg.header.version > v:
                    raise ValueError(f"schema version {msg.header.version} > {v}")
        except Exception as e:  # protobuf raises DecodeError, or our version check
            self.count(f"malformed:{key}")
            self.warn_once(f"malformed:{key}", f"dropping malformed {want} on {key}: {e}")
            return
        if key == CLOCK_KEY:
            if msg.sim_time_ns < self.now_ns:
                self.count("clock_backwards")
            self._advance(msg.sim_time_ns)
        else:
            if self._advances_time(key):
                self._advance(msg.header.stamp_ns)
            if self.dark:
                self.counters["dark_unheard"] += 1
                return
            self._guard(keyexpr, handler, msg)

    def _on_failsafe(self, msg) -> None:
        if msg.reason != CUTOFF_REASON:  # once dark, no handler runs: this one neither
            return
        self.dark = True
        self.count(CUTOFF_REASON)
        self.log.warning("%s battery cut off at %.2f s sim time: this service's computer is without power, "
                         "nothing of it runs any more", self.spec.vehicle.upper(), msg.header.stamp_ns / 1e9)

    def _advances_time(self, key: str) -> bool:
        """Whether samples on `key` come from the clock source (their Header.stamp_ns is its sim time)."""
        ticks = self._ticks_time.get(key)
        if ticks is None:
            try:
                topic = topics.lookup(key)
                ticks = topic.publisher == topics.lookup(CLOCK_KEY).publisher and not topic.type.startswith("foxglove.")
            except KeyError:
                ticks = False
            self._ticks_time[key] = ticks
        return ticks

    def _advance(self, now_ns: int) -> None:
        """Sim time reached now_ns: fire due timers, then the clock handlers (before the sample is handled)."""
        if now_ns <= self.now_ns:
            return
        self.now_ns = now_ns
        if self.dark:  # no power: time goes on (the reports), nothing of the service runs
            return
        self._fire_timers()
        for h in self._clock_handlers:
            self._guard("clock", h, now_ns)

    def poll(self, timeout: float = 0.0) -> int:
        """Handle queued samples; block up to `timeout` s for the first. Returns how many."""
        item = self._take(timeout)
        if item is None:
            if timeout > 0 and not self.spec.clock_source and self.processed_ns > self._last_status_ns:
                self._maybe_report(force=True)  # idle: report the last progress now, not 0.25 s of sim time later
            return 0
        n = 0
        while item is not None:
            if item is not _WAKE:
                self._dispatch(item)
                n += 1
            item = self._take(0.0)
        if not self.spec.clock_source:
            # Everything queued before now has been handled: report progress.
            self.processed_ns = self.now_ns
            self._maybe_report()
        return n

    def _take(self, timeout: float):
        """The next (handler index, key, encoding, payload) or _WAKE, waiting up to timeout s; None if none."""
        if self._pulled is None:
            try:
                return self._queue.get(timeout=timeout) if timeout > 0 else self._queue.get_nowait()
            except queue.Empty:
                return None
        index, subscriber = self._pulled  # drain the FIFO, napping while it is empty
        sample = subscriber.try_recv()
        if sample is None and timeout > 0:
            deadline, nap = time.monotonic() + timeout, PULL_NAP_MIN_S
            while sample is None and not self.stop_event.is_set() and time.monotonic() < deadline:
                self.stop_event.wait(nap)  # threading's timed wait: a signal cannot make it hang
                nap = min(2 * nap, PULL_NAP_MAX_S)
                sample = subscriber.try_recv()
        return None if sample is None else _item(index, sample)

    def _maybe_report(self, force: bool = False) -> None:
        if not force and self.processed_ns - self._last_status_ns < STATUS_PERIOD_NS:
            return
        self._last_status_ns = self.processed_ns
        status = schemas.msgs.NodeStatus(node=self.id, processed_ns=self.processed_ns, lockstep=self.spec.lockstep)
        for k, v in self.counters.items():
            status.counters[k] = v
        status.header.stamp_ns = self.now_ns or 1
        self.publish("sys/status/{node}", status)

    def wake(self) -> None:
        """End a blocked poll now (from a signal handler: SimpleQueue.put is reentrant)."""
        self._queue.put(_WAKE)

    def spin(self) -> None:
        while not self.stop_event.is_set():
            self.poll(timeout=0.05)

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        # Declared up front: a lazily declared publisher loses its first samples while routes form.
        for template in self.spec.publishes:
            if "*" not in template:
                self.declare(template)
        if not self.spec.clock_source and not self._hears_clock():
            self._subscribe(CLOCK_KEY, None, raw=False)
        if self.spec.vehicle and self._pulled is None:
            self._subscribe(f"{self.spec.vehicle}/failsafe", self._on_failsafe, raw=False)
        self.publish_config()
        self._maybe_report(force=True)
        self._token = self.session.liveliness().declare_token(f"sys/alive/{self.id}")

    def publish_config(self, stamp_ns: int = 1) -> None:
        """The effective config on sys/config/{node}: at the start, and again at its sim time when it changed
        while running (a ground station set a MAVLink parameter), so the recording holds every value it ran with."""
        cfg = schemas.msgs.NodeConfig(
            node=self.id, config_json=self.config.model_dump_json(), scenario=self.scenario.scenario.name
        )
        cfg.header.stamp_ns = stamp_ns
        self.publish("sys/config/{node}", cfg)

    def config_changed(self, changes: list[tuple[str, float, float]]) -> None:
        """Values a ground station set (MAVLink parameters: name, old, new): each in the log, and the config
        published again at this sim time."""
        for name, old, new in changes:
            self.log.info("parameter %s = %g (was %g)", name, new, old)
        if changes:
            self.publish_config(max(self.now_ns, 2))

    def _hears_clock(self) -> bool:
        """Whether a raw subscription already brings sim/clock (its stamp advances time there)."""
        clock = zenoh.KeyExpr(CLOCK_KEY)
        return any(raw and zenoh.KeyExpr(k).includes(clock) for k, _, raw in self._handlers)

    def close(self) -> None:
        for fn in self._on_stop:
            self._guard("on_stop", fn)
        self._maybe_report(force=True)
        if self._token is not None:
            self._token.undeclare()
        for s in self._subscribers:
            s.undeclare()
        self._subscribers.clear()
