"""The node runtime: typed pub/sub, bad payloads dropped and counted, sim-time timers."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from coopnav import bus, schemas
from coopnav.config import Scenario, StrictModel
from coopnav.node import Node, ServiceSpec
from coopnav.schemas import msgs
from coopnav.stopsignal import install_stop_handlers
from tests.conftest import ROOT, wait_routes

CLOCK = ServiceSpec("sim", "sim", StrictModel, clock_source=True)
NAV = ServiceSpec("uuv_nav", "uuv", StrictModel)


def drain(node: Node, until, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not until() and time.monotonic() < deadline:
        node.poll(timeout=0.05)


def wait_matched(node: Node, *templates: str, timeout: float = 10.0) -> None:
    """Until a subscriber of each key is known to the node's publisher (a fixed sleep is too
    short on a loaded machine: the first samples would be lost while routes form)."""
    for template in templates:
        node.declare(template)
    publishers = [node._publishers[node.key(t)][0] for t in templates]
    deadline = time.monotonic() + timeout
    while not all(p.matching_status.matching for p in publishers) and time.monotonic() < deadline:
        time.sleep(0.01)


def test_bad_payloads_are_dropped_counted_and_never_crash(router):
    got, boom = [], []
    with bus.open_session(router) as s1, bus.open_session(router) as s2:
        sim = Node(CLOCK, s1, StrictModel(), Scenario())
        nav = Node(NAV, s2, StrictModel(), Scenario(), instance="coop")

        def handler(m):
            if m.depth_m < 0:
                boom.append(m)
                raise RuntimeError("handler bug")
            got.append(m.depth_m)

        nav.subscribe("uuv/sensors/depth", handler)
        wait_routes(s1, "uuv/sensors/depth")  # the subscription has propagated through the router
        s1.put("uuv/sensors/depth", b"\xff\xff\xff", encoding=bus.encoding_for("coopnav.v1.DepthSample"))
        s1.put("uuv/sensors/depth", msgs.Clock(sim_time_ns=5).SerializeToString(), encoding=bus.encoding_for("coopnav.v1.Clock"))
        s1.put("uuv/sensors/depth", b"\x08\x01")  # no encoding at all
        sim.publish("uuv/sensors/depth", msgs.DepthSample(depth_m=-1))  # handler raises
        for d in (1.0, 2.0):
            sim.publish("uuv/sensors/depth", msgs.DepthSample(depth_m=d))
        drain(nav, lambda: len(got) == 2)
    assert got == [1.0, 2.0]  # the good messages all arrived, in order, after the bad ones
    assert nav.counters["malformed:uuv/sensors/depth"] == 1
    assert nav.counters["wrong_type:uuv/sensors/depth"] == 2
    assert nav.counters["handler_error:uuv/sensors/depth"] == 1


def test_a_newer_schema_version_is_rejected_an_older_one_read(router):
    got = []
    with bus.open_session(router) as s1, bus.open_session(router) as s2:
        nav = Node(NAV, s2, StrictModel(), Scenario(), instance="ins")
        nav.subscribe("uuv/sensors/depth", lambda m: got.append(m))
        nav.subscribe("uuv/sensors/dvl", lambda m: got.append(m))
        wait_routes(s1, "uuv/sensors/depth", "uuv/sensors/dvl")
        m = msgs.DepthSample(depth_m=1)
        m.header.version = 99
        s1.put("uuv/sensors/depth", m.SerializeToString(), encoding=bus.encoding_for("coopnav.v1.DepthSample"))
        old = msgs.DvlSample(bottom_lock=True)  # v1, as recorded before water track (DvlSample v2)
        old.header.version = 1
        assert schemas.versions()["coopnav.v1.DvlSample"] > 1
        s1.put("uuv/sensors/dvl", old.SerializeToString(), encoding=bus.encoding_for("coopnav.v1.DvlSample"))
        drain(nav, lambda: nav.counters.get("malformed:uuv/sensors/depth", 0) > 0 and got, timeout=2)
    assert nav.counters["malformed:uuv/sensors/depth"] == 1
    assert [m.DESCRIPTOR.name for m in got] == ["DvlSample"] and got[0].header.version == 1


def test_timers_follow_sim_time_not_wall_time(router):
    fired: list[int] = []
    with bus.open_session(router) as s1, bus.open_session(router) as s2:
        sim = Node(CLOCK, s1, StrictModel(), Scenario())
        nav = Node(NAV, s2, StrictModel(), Scenario(), instance="ins")
        nav.start()
        nav.every(0.5, fired.append)
        once = []
        nav.after(1.25, once.append)
        wait_matched(sim, "sim/clock")
        for k in range(1, 151):  # 3 s of sim time, published as fast as possible
            sim.set_time(k * 20_000_000)
            sim.publish("sim/clock", msgs.Clock(sim_time_ns=k * 20_000_000))
        drain(nav, lambda: nav.now_ns >= 3_000_000_000)
        nav.close()
    assert fired == [500_000_000 * i for i in range(1, 7)]
    assert once == [1_260_000_000]  # first clock tick at or after 1.25 s
    assert nav.processed_ns == 3_000_000_000


def test_publish_fills_header_and_checks_type(router):
    got = []
    with bus.open_session(router) as s1, bus.open_session(router) as s2:
        sim = Node(CLOCK, s1, StrictModel(), Scenario())
        nav = Node(NAV, s2, StrictModel(), Scenario(), instance="ins")
        nav.subscribe("uuv/sensors/depth", got.append)
        wait_matched(sim, "uuv/sensors/depth")
        sim.set_time(42_000_000)
        sim.publish("uuv/sensors/depth", msgs.DepthSample(depth_m=3), sample_ns=41_000_000)
        drain(nav, lambda: got)
        try:
            sim.publish("uuv/sensors/depth", msgs.Clock())
            raised = False
        except TypeError:
            raised = True
    h = got[0].header
    assert (h.stamp_ns, h.sample_ns, h.version, h.seq) == (42_000_000, 41_000_000, 1, 1)
    assert raised


def test_simulator_samples_advance_time_between_clock_ticks(router):
    """A 10 Hz clock, 50 Hz depth samples from the simulator: timers fire at the samples'
    stamps, before the sample that reached their time is handled; other nodes' stamps do not count."""
    events: list[tuple[str, int]] = []
    with bus.open_session(router) as s1, bus.open_session(router) as s2, bus.open_session(router) as s3:
        sim = Node(CLOCK, s1, StrictModel(), Scenario())
        other = Node(ServiceSpec("uuv_autopilot", "uuv", StrictModel), s3, StrictModel(), Scenario())
        nav = Node(NAV, s2, StrictModel(), Scenario(), instance="ins")
        nav.start()
        nav.every(0.05, lambda now: events.append(("timer", now)))
        nav.subscribe("uuv/sensors/depth", lambda m: events.append(("depth", m.header.stamp_ns)))
        nav.subscribe("uuv/autopilot/status", lambda m: events.append(("status", nav.now_ns)))
        wait_matched(sim, "sim/clock", "uuv/sensors/depth")
        wait_matched(other, "uuv/autopilot/status")
        other.set_time(10_000_000_000)  # a node's stamp is its own clock: never a time source
        other.publish("uuv/autopilot/status", msgs.AutopilotStatus())
        # handled before the simulator's samples: from another session it could otherwise land between a
        # clock tick (which fires the timer) and the sample stamped at the same time
        drain(nav, lambda: any(kind == "status" for kind, _ in events))
        for k in range(1, 11):  # 0.2 s of sim time
            sim.set_time(k * 20_000_000)
            if k % 5 == 0:
                sim.publish("sim/clock", msgs.Clock(sim_time_ns=k * 20_000_000))
            sim.publish("uuv/sensors/depth", msgs.DepthSample(depth_m=float(k)))
        drain(nav, lambda: nav.now_ns >= 200_000_000 and len(events) >= 15)
        nav.close()
    status_now = [t for kind, t in events if kind == "status"]
    assert len(status_now) == 1 and status_now[0] <= 200_000_000 and nav.now_ns == 200_000_000
    depth_times = [t for kind, t in events if kind == "depth"]
    assert depth_times == [k * 20_000_000 for k in range(1, 11)]
    timers = [t for kind, t in events if kind == "timer"]
    assert timers == [60_000_000, 100_000_000, 160_000_000, 200_000_000]  # first sample at/after each due time
    # each timer fired right before the depth sample that carried its time
    for t in timers:
        i = events.index(("timer", t))
        assert events[i + 1] == ("depth", t)


def test_samples_of_different_keys_keep_their_publish_order(router):
    """One publisher, three keys interleaved in bursts: the node's queue keeps wire order."""
    seen: list[float] = []
    keys = ("uuv/sensors/ahrs", "uuv/sensors/depth", "uuv/sensors/dvl")
    with bus.open_session(router) as s1, bus.open_session(router) as s2:
        sim = Node(CLOCK, s1, StrictModel(), Scenario())
        nav = Node(NAV, s2, StrictModel(), Scenario(), instance="ins")
        nav.subscribe("uuv/sensors/ahrs", lambda m: seen.append(m.header.sample_ns))
        nav.subscribe("uuv/sensors/depth", lambda m: seen.append(m.header.sample_ns))
        nav.subscribe("uuv/sensors/dvl", lambda m: seen.append(m.header.sample_ns))
        wait_matched(sim, *keys)
        n = 0
        for _ in range(30):
            for _ in range(10):
                for key in keys:
                    n += 1
                    cls = {"uuv/sensors/ahrs": msgs.AhrsSample, "uuv/sensors/depth": msgs.DepthSample,
                           "uuv/sensors/dvl": msgs.DvlSample}[key]  # fmt: skip
                    sim.publish(key, cls(), sample_ns=n)
        drain(nav, lambda: len(seen) == n, timeout=10)
    assert seen == list(range(1, n + 1))


def test_a_stop_signal_ends_a_blocked_poll_even_when_its_handler_outlasts_the_timeout(router):
    """CPython 3.11's SimpleQueue.get(timeout) waits forever if a signal handler runs during
    the wait and returns after the deadline; the stop handler's wake-up item ends the wait."""
    stop = threading.Event()
    saved = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    with bus.open_session(router) as s:
        nav = Node(NAV, s, StrictModel(), Scenario(), instance="ins", stop=stop)
        slow = [lambda: time.sleep(0.2)]  # a handler slower than poll's 50 ms timeout
        # No stuck-stop dump in the test process: 4 s later its watchdog writes every thread's stack to the file
        # descriptor this test's captured stderr had, by then another test's (reproduced: the xdist worker died,
        # "node down: Not properly terminated", in a test running 3-4 s after this one)
        install_stop_handlers(stop, slow, dump_after_s=None)
        done = threading.Event()
        try:
            slow.append(nav.wake)
            threading.Timer(0.02, os.kill, (os.getpid(), signal.SIGTERM)).start()
            threading.Timer(3.0, lambda: done.is_set() or os.kill(os.getpid(), signal.SIGINT)).start()  # a hung spin
            t0 = time.monotonic()
            nav.spin()  # returns once stop is set and the blocked poll has ended
            done.set()
            assert stop.is_set() and time.monotonic() - t0 < 1.0
        finally:
            done.set()  # never a SIGINT into the next test, once the handlers are the worker's again
            for sig, h in saved.items():
                signal.signal(sig, h)


def test_a_pulled_only_subscription_keeps_wire_order_takes_time_from_the_clock_and_stops(router):
    """subscribe_raw(only=True) on "**" (the recorder): samples of every key in publish
    order, sim time from the simulator's stamps (the clock among them, no second clock
    subscription), timers on it; a later subscription is refused; a stop ends a blocked poll."""
    seen: list[tuple[str, int]] = []
    ticks: list[int] = []
    stop = threading.Event()
    with bus.open_session(router) as s1, bus.open_session(router) as s2:
        sim = Node(CLOCK, s1, StrictModel(), Scenario())
        rec = Node(ServiceSpec("recorder", "sys", StrictModel), s2, StrictModel(), Scenario(), stop=stop)
        rec.subscribe_raw("**", lambda key, type_name, payload: seen.append((key, rec.now_ns)), only=True)
        rec.every(0.1, ticks.append)
        rec.start()
        assert len(rec._handlers) == 1  # "**" brings sim/clock: no clock subscription of its own
        with pytest.raises(RuntimeError, match="one \\(pulled\\) subscription"):
            rec.subscribe("uuv/sensors/depth", lambda m: None)
        wait_matched(sim, "sim/clock", "uuv/sensors/depth", "uuv/sensors/ahrs")
        for k in range(1, 21):  # 0.4 s of sim time, a clock tick every 0.1 s
            sim.set_time(k * 20_000_000)
            if k % 5 == 0:
                sim.publish("sim/clock", msgs.Clock(sim_time_ns=k * 20_000_000))
            sim.publish("uuv/sensors/depth", msgs.DepthSample(depth_m=float(k)))
            sim.publish("uuv/sensors/ahrs", msgs.AhrsSample())
        sim_keys = ("sim/clock", "uuv/sensors/depth", "uuv/sensors/ahrs")
        drain(rec, lambda: sum(k in sim_keys for k, _ in seen) >= 44)
        mine = [(k, t) for k, t in seen if k in sim_keys]
        expect = []
        for k in range(1, 21):
            t = k * 20_000_000
            expect += ([("sim/clock", t)] if k % 5 == 0 else []) + [("uuv/sensors/depth", t), ("uuv/sensors/ahrs", t)]
        assert mine == expect
        assert ticks == [100_000_000, 200_000_000, 300_000_000, 400_000_000]
        threading.Timer(0.05, stop.set).start()
        t0 = time.monotonic()
        rec.spin()
        assert time.monotonic() - t0 < 1.0
        rec.close()


def test_direct_callbacks_keep_their_thread_state_across_samples(router):
    """bus.direct pins the Python thread state of zenoh's receive thread: what a callback
    keeps in thread-local storage is still there at the next sample (without the pin, pyo3
    created and destroyed a thread state per sample, and the storage with it)."""
    import zenoh

    local = threading.local()
    kept: list[bool] = []

    def on_sample(sample) -> None:
        kept.append(getattr(local, "seen", False))
        local.seen = True

    with bus.open_session(router) as s, bus.open_session(router) as s_pub:  # two sessions: a
        sub = s.declare_subscriber("test/pin", bus.direct(on_sample))  # local put would call back here
        pub = s_pub.declare_publisher("test/pin", congestion_control=zenoh.CongestionControl.BLOCK)
        deadline = time.monotonic() + 10
        while not pub.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.01)
        for _ in range(50):
            pub.put(b"x")
            time.sleep(0.002)
        deadline = time.monotonic() + 5
        while len(kept) < 50 and time.monotonic() < deadline:
            time.sleep(0.01)
        sub.undeclare()
    assert len(kept) == 50
    # zenoh may use more than one receive thread: each starts without the attribute once
    assert kept.count(False) <= len(bus._PINNED) and kept.count(True) >= 40


def test_zenoh_settings_from_the_environment_apply_to_every_session_and_bad_ones_say_where(monkeypatch):
    monkeypatch.setenv(bus.ZENOH_SET_ENV, "transport/link/tx/lease=2500; transport/unicast/lowlatency=true")
    conf = bus.make_config("client", connect=["tcp/127.0.0.1:7447"])
    assert conf.get_json("transport/link/tx/lease") == "2500"
    assert conf.get_json("transport/unicast/lowlatency") == "true"
    monkeypatch.setenv(bus.ZENOH_SET_ENV, "transport/link/tx/lease")
    with pytest.raises(ValueError, match="COOPNAV_ZENOH_SET: 'transport/link/tx/lease' is not PATH=JSON5"):
        bus.make_config("client")
    monkeypatch.setenv(bus.ZENOH_SET_ENV, "transport/no_such_setting=1")
    with pytest.raises(ValueError, match="COOPNAV_ZENOH_SET: transport/no_such_setting=1"):
        bus.make_config("client")


def _zenoh_threads(pid: int) -> list[str]:
    names = []
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{tid}/comm") as f:
                names.append(f.read().strip())
        except FileNotFoundError:  # a thread that ended meanwhile
            pass
    return sorted({n.split("-")[0] for n in names if n.split("-")[0] in ("rx", "tx", "acc", "app", "net")})


def _zenoh_pools(pid: int, expected: list[str], timeout_s: float = 10.0) -> list[str]:
    """The pools of _zenoh_threads once they are `expected` or, after timeout_s, as they are then (zenoh starts a
    pool's threads with its first task: a session just opened may not have its receive thread yet)."""
    deadline = time.monotonic() + timeout_s
    while (pools := _zenoh_threads(pid)) != expected and time.monotonic() < deadline:
        time.sleep(0.05)
    return pools


CLIENT_THREADS = """
import os, sys
from coopnav import bus
from tests.test_platform_node import _zenoh_pools
with bus.open_session(sys.argv[1]):
    print(" ".join(_zenoh_pools(os.getpid(), ["app", "net", "rx", "tx"])), bus.RUNTIME_ENV in os.environ)
"""


def test_the_router_polls_its_sockets_and_runs_its_receive_tasks_on_its_receive_pool_and_clients_keep_zenohs(router):
    """bus.ROUTER_THREADS: no acceptor or application pool in the router waking a receive thread per sample (the
    pools by their threads' names; a pool's blocking threads carry its name too, so its worker count is not seen)."""
    pid = int(subprocess.check_output(["pgrep", "-f", f"services.router --listen {router}"], text=True).split()[0])
    assert _zenoh_pools(pid, ["net", "rx", "tx"]) == ["net", "rx", "tx"]  # the router fixture's probe connected
    out = subprocess.run([sys.executable, "-c", CLIENT_THREADS, router], capture_output=True, text=True, cwd=ROOT,
                         timeout=60, check=True).stdout  # fmt: skip
    assert out.split() == ["app", "net", "rx", "tx", "False"]  # a client: zenoh's pools, and the variable unset


def test_a_stop_signal_while_the_main_thread_holds_the_stop_events_lock_still_stops():
    """The signal lands while the main thread is inside stop.wait() / stop.set(), i.e. holds the Event's
    (non-reentrant) lock: a handler that set the Event itself would wait for that lock forever."""
    script = (
        "import os, signal, threading, time\n"
        "from coopnav.stopsignal import install_stop_handlers\n"
        "stop = threading.Event()\n"
        "install_stop_handlers(stop)\n"
        "with stop._cond:\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    time.sleep(0.1)  # the Python handler runs here, in this thread, holding the lock\n"
        "assert stop.wait(5.0)\n"
        "print('stopped')\n"
    )
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=30, cwd=ROOT)
    assert r.returncode == 0 and "stopped" in r.stdout, r.stderr
