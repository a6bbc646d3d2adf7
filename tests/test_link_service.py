"""Multi-process: router + acoustic_link; this test plays the simulator and the USV side.

Delivery on uuv/link/rx happens at tx + range/c + latency + size*8/bitrate of *sim* time
(not before the clock reaches it), every fate is on link/transmissions, SIGTERM -> exit 0.
"""

import math
import os
import queue
import signal
import subprocess
import sys
import time
from contextlib import contextmanager

import numpy as np
import pytest
import zenoh

from coopnav import bus, schemas
from coopnav.acoustic import usbl_fix
from coopnav.schemas import msgs
from tests.conftest import put_msg as put
from tests.conftest import wait_routes

pytestmark = pytest.mark.system
S = 1_000_000_000
LINK_INPUTS = ("sim/clock", "sim/truth/usv", "sim/truth/uuv", "sys/status/usv_usbl", "usv/link/tx")  # what tests put
WAIT_S = 20  # the longest a test waits for an expected sample: a bound for a loaded host, not a speed check

SCENARIO = """
[scenario]
name = "link-test"
seed = 3
link_profile = "typical"

[nodes.acoustic_link.config]
latency_distribution = "constant"
latency_s = 0.5
bitrate_bps = 1000.0
p_max = 1.0
bit_error_rate = 0.0
burst_fraction = 0.0
max_range_m = 300.0
range_exponent = 50.0
toa_jitter_s = 0.0
"""




@contextmanager
def link_process(router, tmp_path, keys):
    """The acoustic_link service on SCENARIO, alive with its routes settled: (session, received, process)."""
    scenario = tmp_path / "link-test.toml"
    scenario.write_text(SCENARIO)
    env = dict(os.environ, COOPNAV_ROUTER=router)
    got: queue.Queue = queue.Queue()
    with bus.open_session(router) as session:
        alive: queue.Queue = queue.Queue()
        session.liveliness().declare_subscriber("sys/alive/acoustic_link", lambda s: alive.put(s.kind), history=True)
        for key in keys:  # direct callbacks: samples are queued in wire order across keys
            on_sample = zenoh.handlers.Callback(lambda s: got.put((str(s.key_expr), s.payload.to_bytes())), indirect=False)
            session.declare_subscriber(key, on_sample)
        proc = subprocess.Popen([sys.executable, "-m", "services.acoustic_link", "--scenario", str(scenario)], env=env)
        try:
            alive.get(timeout=20)
            wait_routes(session, *LINK_INPUTS)  # the link's subscriptions known here: no put of ours is lost
            yield session, got, proc
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def truth(vehicle, north, east, down, t_ns):
    """A ground-truth series of two samples ending at t_ns (the simulator publishes every physics step)."""
    m = msgs.GroundTruthSeries(vehicle=vehicle, sample_ns=[t_ns - 10_000_000, t_ns])
    m.position_m.extend([north, east, down] * 2)
    m.orientation_wxyz.extend([1.0, 0.0, 0.0, 0.0] * 2)
    m.velocity_map_mps.extend([0.0] * 6)
    return m


def test_acoustic_link_process_delivers_on_sim_time(router, tmp_path):
    with link_process(router, tmp_path, ("uuv/link/rx", "usv/link/rx", "link/transmissions")) as (session, got, proc):
        # UUV 120 m north and 160 m down of the USV: slant range 200 m.
        put(session, "sim/truth/usv", truth("usv", 0.0, 0.0, 0.0, S), S)
        put(session, "sim/truth/uuv", truth("uuv", 120.0, 0.0, 160.0, S), S)
        put(session, "sim/clock", msgs.Clock(sim_time_ns=S), S)
        time.sleep(0.2)
        pkt = msgs.AcousticPacket(seq=1, source="usv", kind="usbl_fix", payload=bytes(range(30)), tx_ns=S)
        put(session, "usv/link/tx", pkt, S)
        big = msgs.AcousticPacket(seq=2, source="usv", kind="blob", payload=b"x" * 65, tx_ns=S)
        put(session, "usv/link/tx", big, S)

        expected_rx = S + round((200.0 / 1500.0 + 0.5 + 30 * 8 / 1000.0) * 1e9)
        records = {}
        deadline = time.monotonic() + WAIT_S
        while len(records) < 2 and time.monotonic() < deadline:
            key, data = got.get(timeout=WAIT_S)
            assert key == "link/transmissions", "delivered before the sim clock reached the delivery time"
            rec = schemas.decode("coopnav.v1.LinkTransmission", data)
            records[rec.seq] = rec
        assert records[1].fate == "delivered" and records[1].rx_ns == expected_rx
        assert records[1].range_m == pytest.approx(200.0)
        assert records[2].fate == "oversize"  # typical allows 64 bytes

        t = S
        while t + 20_000_000 < expected_rx:  # the clock runs up to just before the delivery
            t += 20_000_000
            put(session, "sim/clock", msgs.Clock(sim_time_ns=t), t)
        time.sleep(0.5)
        assert got.empty(), "delivered before its sim time"
        put(session, "sim/clock", msgs.Clock(sim_time_ns=t + 20_000_000), t + 20_000_000)
        key, data = got.get(timeout=WAIT_S)
        assert key == "uuv/link/rx"
        rx = schemas.decode("coopnav.v1.AcousticPacket", data)
        assert rx.header.stamp_ns == expected_rx and rx.tx_ns == S
        assert rx.seq == 1 and rx.payload == bytes(range(30)) and rx.kind == "usbl_fix"
        # one-way travel time between the modems' transducers (USV transceiver 0.5 m ahead and 0.6 m below
        # its origin, the UUV transponder 0.2 m aft and 0.13 m above its own)
        transducers = math.dist((0.5, 0.0, 0.6), (120.0 - 0.2, 0.0, 160.0 - 0.13))
        assert rx.emitted_ns == S and rx.arrival_ns == S + round(transducers / 1500.0 * 1e9)

        start = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=2) == 0
        assert time.monotonic() - start < 2.0


def series(vehicle, samples):
    """A ground-truth series of (t_ns, north, east, down) samples."""
    m = msgs.GroundTruthSeries(vehicle=vehicle, sample_ns=[t for t, *_ in samples])
    for _, n, e, d in samples:
        m.position_m.extend([n, e, d])
        m.orientation_wxyz.extend([1.0, 0.0, 0.0, 0.0])
        m.velocity_map_mps.extend([0.0] * 3)
    return m


def test_a_transmission_waits_for_the_truth_at_its_tx_time_when_the_clock_comes_first(router, tmp_path):
    """The simulator's burst at a tick carries the clock before the truth series ending there, and the
    sender's status may already cover a packet stamped between the ticks: its range must still come
    from the truth at its tx time (run to run, whichever came first), not from the previous series."""
    T = S // 10
    with link_process(router, tmp_path, ("link/transmissions",)) as (session, got, proc):
        for t in (10 * T, 11 * T):  # truth flowing at 0.1 s, UUV 200 m from the USV
            put(session, "sim/truth/usv", series("usv", [(t, 0.0, 0.0, 0.0)]), t)
            put(session, "sim/truth/uuv", series("uuv", [(t, 120.0, 0.0, 160.0)]), t)
            put(session, "sim/clock", msgs.Clock(sim_time_ns=t), t)
        pkt = msgs.AcousticPacket(seq=3, source="usv", kind="usbl_fix", payload=bytes(30), tx_ns=int(11.5 * T))
        put(session, "usv/link/tx", pkt, int(11.5 * T))
        put(session, "sim/clock", msgs.Clock(sim_time_ns=12 * T), 12 * T)
        put(session, "sys/status/usv_usbl", msgs.NodeStatus(node="usv_usbl", processed_ns=12 * T), 12 * T)
        time.sleep(0.5)
        assert got.empty(), "transmitted before the truth at its tx time was in"
        # the series ending at 1.2 s: at 1.12 s (the sample at or before tx) the UUV is 250 m away
        put(session, "sim/truth/usv", series("usv", [(int(11.2 * T), 0.0, 0.0, 0.0), (12 * T, 0.0, 0.0, 0.0)]), 12 * T)
        put(session, "sim/truth/uuv", series("uuv", [(int(11.2 * T), 150.0, 0.0, 200.0), (12 * T, 0.0, 0.0, 10.0)]),
            12 * T)
        key, data = got.get(timeout=WAIT_S)
        rec = schemas.decode("coopnav.v1.LinkTransmission", data)
        assert rec.seq == 3 and rec.tx_ns == int(11.5 * T) and rec.fate == "delivered"
        assert rec.range_m == pytest.approx(250.0)
        assert rec.rx_ns == int(11.5 * T) + round((250.0 / 1500.0 + 0.5 + 30 * 8 / 1000.0) * 1e9)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5) == 0


def test_usbl_fix_reaches_the_uuv_through_the_link(router, tmp_path):
    """usv_usbl + acoustic_link (ideal): a USBL measurement becomes a fix on usv/usbl/fix and,
    packed in 30 bytes, on uuv/link/rx.

    The clock reaches 2.2 s at once, and the services receive each key on its own
    subscription thread, so the pose samples may be handled after the measurement and
    after the clock (this made the test flaky when usv_usbl judged by the clock): the fix
    must come from the pose at the ping anyway, stamped with its data-time ready time.
    """
    scenario = tmp_path / "chain.toml"
    scenario.write_text('[scenario]\nname = "chain"\nlink_profile = "ideal"\nsensor_profile = "low-cost"\n')
    env = dict(os.environ, COOPNAV_ROUTER=router)
    got: queue.Queue = queue.Queue()
    with bus.open_session(router) as session:
        alive = queue.Queue()
        session.liveliness().declare_subscriber(
            "sys/alive/*", lambda s: alive.put(str(s.key_expr)), history=True
        )
        for key in ("usv/usbl/fix", "usv/link/tx", "uuv/link/rx"):
            session.declare_subscriber(key, lambda s: got.put((str(s.key_expr), s.payload.to_bytes())))
        procs = [
            subprocess.Popen([sys.executable, "-m", f"services.{name}", "--scenario", str(scenario)], env=env)
            for name in ("acoustic_link", "usv_usbl")
        ]
        try:
            seen = set()
            want = {"sys/alive/acoustic_link", "sys/alive/usv_usbl"}  # (the router holds a token too)
            while not want <= seen:
                seen.add(alive.get(timeout=20))
            # Routes from this session to both services are ready once each reports a clock tick.
            processed: dict[str, int] = {}
            status = session.declare_subscriber("sys/status/*", lambda s: processed.__setitem__(
                str(s.key_expr), msgs.NodeStatus.FromString(s.payload.to_bytes()).processed_ns))
            deadline = time.monotonic() + 20
            while not all(processed.get(f"sys/status/{n}", 0) >= S // 2 for n in ("acoustic_link", "usv_usbl")):
                assert time.monotonic() < deadline, processed
                put(session, "sim/clock", msgs.Clock(sim_time_ns=S // 2), S // 2)
                time.sleep(0.05)
            status.undeclare()
            for k in range(8):  # USV at rest, level, heading north; antenna 1.2 m above the origin
                t = int((0.6 + 0.2 * k) * S)
                put(session, "sim/clock", msgs.Clock(sim_time_ns=t), t)
                g = msgs.GnssFix(valid=True, horizontal_std_m=0.0362)
                g.position_map.z = -1.2
                put(session, "usv/sensors/gnss", g, t)
                a = msgs.AhrsSample()
                a.orientation.w = 1.0
                put(session, "usv/sensors/ahrs", a, t)
            transponder = np.array([50.0, 20.0, 40.0])
            v = transponder - np.array([0.5, 0.0, 0.6])  # UsvGeometry.usbl_transceiver
            rho = float(np.linalg.norm(v))
            u = msgs.UsblMeasurement(
                ping_id=4,
                valid=True,
                slant_range_m=rho,
                horizontal_angle_rad=math.atan2(v[1], v[0]),
                vertical_angle_rad=math.asin(v[2] / rho),
            )
            u.header.sample_ns = S
            put(session, "usv/sensors/usbl", u, int(1.1 * S))
            put(session, "sim/clock", msgs.Clock(sim_time_ns=int(2.2 * S)), int(2.2 * S))
            out = dict(got.get(timeout=WAIT_S) for _ in range(3))
            fix = schemas.decode("coopnav.v1.UsblFix", out["usv/usbl/fix"])
            assert fix.header.sample_ns == S and fix.ping_id == 4
            assert fix.header.stamp_ns == int(1.1 * S)  # ready: the measurement's release (poses at 1.0 s)
            assert np.allclose([fix.position.x, fix.position.y, fix.position.z], transponder, atol=1e-6)
            handed = schemas.decode("coopnav.v1.AcousticPacket", out["usv/link/tx"])
            assert handed.tx_ns == handed.header.stamp_ns == int(1.1 * S)  # handed over at the ready time
            pkt = schemas.decode("coopnav.v1.AcousticPacket", out["uuv/link/rx"])
            assert pkt.kind == "usbl_fix" and pkt.source == "usv" and len(pkt.payload) == usbl_fix.SIZE
            remote = usbl_fix.decode(pkt.payload)
            assert remote.sample_ns == S and remote.ping_id == 4
            assert np.allclose(remote.position, transponder, atol=5e-4)
            cov = np.reshape(fix.covariance, (3, 3))
            assert np.allclose(np.diag(remote.covariance), np.diag(cov), rtol=1e-3)
            assert 0.67**2 * 0.9 < cov.trace() < 0.67**2 + 0.1  # low-cost: range noise dominates at 65 m
        finally:
            for p in procs:
                p.send_signal(signal.SIGTERM)
            for p in procs:
                assert p.wait(timeout=3) == 0


def test_a_late_packet_starts_at_its_tx_time_once_the_sender_horizon_passes_it(router, tmp_path):
    """The link's clock is at 3 s when a USBL fix made from data at 1 s arrives (a slow sender):
    it is held until usv_usbl's status says it has processed past 1 s, then transmitted from 1 s."""
    with link_process(router, tmp_path, ("uuv/link/rx", "link/transmissions")) as (session, got, proc):
        put(session, "sys/status/usv_usbl", msgs.NodeStatus(node="usv_usbl", processed_ns=S // 2), S // 2)
        for k in range(1, 151):  # truth (and so the link's clock) up to 3 s; the range stays 200 m
            t = k * 20_000_000
            put(session, "sim/truth/usv", truth("usv", 0.0, 0.0, 0.0, t), t)
            put(session, "sim/truth/uuv", truth("uuv", 120.0, 0.0, 160.0, t), t)
        pkt = msgs.AcousticPacket(seq=7, source="usv", kind="usbl_fix", payload=bytes(30), tx_ns=S)
        put(session, "usv/link/tx", pkt, S)
        time.sleep(0.5)
        assert got.empty(), "transmitted before the sender's horizon reached its tx time"
        put(session, "sys/status/usv_usbl", msgs.NodeStatus(node="usv_usbl", processed_ns=2 * S), 2 * S)
        expected_rx = S + round((200.0 / 1500.0 + 0.5 + 30 * 8 / 1000.0) * 1e9)
        seen = {}
        deadline = time.monotonic() + WAIT_S
        while len(seen) < 2 and time.monotonic() < deadline:
            key, data = got.get(timeout=WAIT_S)
            seen[key] = data
        rec = schemas.decode("coopnav.v1.LinkTransmission", seen["link/transmissions"])
        assert rec.tx_ns == S and rec.rx_ns == expected_rx and rec.fate == "delivered"
        rx = schemas.decode("coopnav.v1.AcousticPacket", seen["uuv/link/rx"])
        assert rx.header.stamp_ns == expected_rx and rx.tx_ns == S
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5) == 0


def test_the_link_publishes_its_delivery_horizon_after_the_deliveries_it_covers(router, tmp_path):
    keys = ("uuv/link/rx", "uuv/link/horizon")
    with link_process(router, tmp_path, keys) as (session, got, proc):
        put(session, "sim/truth/usv", truth("usv", 0.0, 0.0, 0.0, S), S)
        put(session, "sim/truth/uuv", truth("uuv", 120.0, 0.0, 160.0, S), S)
        put(session, "sim/clock", msgs.Clock(sim_time_ns=S), S)
        time.sleep(0.2)
        put(session, "usv/link/tx", msgs.AcousticPacket(seq=1, source="usv", kind="usbl_fix", payload=bytes(30), tx_ns=S), S)
        expected_rx = S + round((200.0 / 1500.0 + 0.5 + 30 * 8 / 1000.0) * 1e9)
        end = expected_rx + 500_000_000
        t = S
        while t < end:
            t += 20_000_000
            put(session, "sim/clock", msgs.Clock(sim_time_ns=t), t)
        arrivals = []
        deadline = time.monotonic() + WAIT_S
        while time.monotonic() < deadline:  # until the horizon has caught up with the clock, then 0.5 s quiet
            caught_up = any(k == "uuv/link/horizon" and m.through_ns >= end - 100_000_000 for k, m in arrivals)
            try:
                key, data = got.get(timeout=0.5 if caught_up else WAIT_S)
            except queue.Empty:
                break
            name = "coopnav.v1.AcousticPacket" if key == "uuv/link/rx" else "coopnav.v1.LinkHorizon"
            arrivals.append((key, schemas.decode(name, data)))
        horizons = [m.through_ns for k, m in arrivals if k == "uuv/link/horizon"]
        assert horizons == sorted(horizons) and min(np.diff(horizons)) >= 100_000_000
        assert horizons[-1] >= end - 100_000_000  # it keeps up with the clock
        i_rx = next(i for i, (k, _) in enumerate(arrivals) if k == "uuv/link/rx")
        assert arrivals[i_rx][1].header.stamp_ns == expected_rx
        # every horizon before the delivery is short of it; the first one at or past it comes after it
        before = [m.through_ns for k, m in arrivals[:i_rx] if k == "uuv/link/horizon"]
        assert before and max(before) < expected_rx
        assert any(h >= expected_rx for h in horizons)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5) == 0
