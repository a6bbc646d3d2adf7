"""Multi-process: router + acoustic_link; this test plays the simulator and the USV side.

Delivery on uuv/link/rx happens at tx + range/c + latency + size*8/bitrate of *sim* time
(not before the clock reaches it), every fate is on link/transmissions, SIGTERM -> exit 0.
"""

import os
import queue
import signal
import subprocess
import sys
import time

import pytest

from coopnav import bus, schemas
from coopnav.schemas import msgs
from tests.conftest import put_msg as put

pytestmark = pytest.mark.system
S = 1_000_000_000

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
"""




def truth(vehicle, north, east, down):
    m = msgs.GroundTruth(vehicle=vehicle)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = north, east, down
    m.pose.orientation.w = 1.0
    return m


def test_acoustic_link_process_delivers_on_sim_time(router, tmp_path):
    scenario = tmp_path / "link-test.toml"
    scenario.write_text(SCENARIO)
    env = dict(os.environ, COOPNAV_ROUTER=router)
    got: queue.Queue = queue.Queue()
    with bus.open_session(router) as session:
        alive = queue.Queue()
        session.liveliness().declare_subscriber(
            "sys/alive/acoustic_link", lambda s: alive.put(s.kind), history=True
        )
        for key in ("uuv/link/rx", "usv/link/rx", "link/transmissions"):
            session.declare_subscriber(key, lambda s: got.put((str(s.key_expr), s.payload.to_bytes())))
        proc = subprocess.Popen(
            [sys.executable, "-m", "services.acoustic_link", "--scenario", str(scenario)], env=env
        )
        try:
            alive.get(timeout=20)
            time.sleep(0.3)  # its subscriptions are declared before the liveliness token; let routes settle
            # UUV 120 m north and 160 m down of the USV: slant range 200 m.
            put(session, "sim/truth/usv", truth("usv", 0.0, 0.0, 0.0), S)
            put(session, "sim/truth/uuv", truth("uuv", 120.0, 0.0, 160.0), S)
            put(session, "sim/clock", msgs.Clock(sim_time_ns=S), S)
            time.sleep(0.2)
            pkt = msgs.AcousticPacket(seq=1, source="usv", kind="usbl_fix", payload=bytes(range(30)), tx_ns=S)
            put(session, "usv/link/tx", pkt, S)
            big = msgs.AcousticPacket(seq=2, source="usv", kind="blob", payload=b"x" * 65, tx_ns=S)
            put(session, "usv/link/tx", big, S)

            expected_rx = S + round((200.0 / 1500.0 + 0.5 + 30 * 8 / 1000.0) * 1e9)
            records = {}
            deadline = time.monotonic() + 5
            while len(records) < 2 and time.monotonic() < deadline:
                key, data = got.get(timeout=5)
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
            key, data = got.get(timeout=5)
            assert key == "uuv/link/rx"
            rx = schemas.decode("coopnav.v1.AcousticPacket", data)
            assert rx.header.stamp_ns == expected_rx and rx.tx_ns == S
            assert rx.seq == 1 and rx.payload == bytes(range(30)) and rx.kind == "usbl_fix"

            start = time.monotonic()
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(timeout=2) == 0
            assert time.monotonic() - start < 2.0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
