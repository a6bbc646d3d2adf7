"""Bus and recorder benchmark: latency p50/p99 through the router, throughput, recorder rate.

    python tools/bench/bus_bench.py [--messages 20000] [--speed 50]

Latency is publish -> subscriber callback -> decoded, across two Zenoh sessions
connected through a router process on loopback, for ~100 B and ~10 kB schema'd
messages (encode + decode included). The recorder part publishes the paper
scenario's message mix (from the topic table's nominal rates, three navigation
instances) at 3x its rate at the target speed and checks that the recorder wrote
every message.
"""

from __future__ import annotations

import argparse
import os
import queue
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import zenoh

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from coopnav import bus, mcaptools, topics  # noqa: E402
from coopnav.config import Scenario, StrictModel  # noqa: E402
from coopnav.node import Node, ServiceSpec  # noqa: E402
from coopnav.schemas import msgs  # noqa: E402


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def ping(n_beams: int):
    m = msgs.MbesPing(max_range_m=200, range_std_m=0.1)
    m.beam_angles_rad.extend(np.linspace(-1, 1, n_beams).tolist())
    m.ranges_m.extend(np.full(n_beams, 50.0).tolist())
    return m


def latency(endpoint: str, n_beams: int, count: int) -> tuple[int, float, float, float]:
    """(payload bytes, p50 us, p99 us, throughput msg/s)."""
    q: queue.SimpleQueue = queue.SimpleQueue()
    cls = msgs.MbesPing
    with bus.open_session(endpoint) as a, bus.open_session(endpoint) as b:
        sub = b.declare_subscriber("uuv/sensors/mbes", lambda s: q.put((cls.FromString(s.payload.to_bytes()), time.perf_counter_ns())))
        pub = a.declare_publisher("uuv/sensors/mbes", encoding=bus.encoding_for("coopnav.v1.MbesPing"),
                                  congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE)
        time.sleep(0.3)
        m = ping(n_beams)
        size = len(m.SerializeToString())
        lat = []
        for _ in range(min(count, 2000)):  # one at a time: latency
            m.header.stamp_ns = time.perf_counter_ns()
            pub.put(m.SerializeToString())
            got, t = q.get(timeout=5)
            lat.append((t - got.header.stamp_ns) / 1e3)
        t0 = time.perf_counter()
        for _ in range(count):  # back to back: throughput
            pub.put(m.SerializeToString())
        for _ in range(count):
            q.get(timeout=10)
        rate = count / (time.perf_counter() - t0)
        sub.undeclare()
    return size, float(np.percentile(lat, 50)), float(np.percentile(lat, 99)), rate


def paper_rate_hz() -> float:
    nav_instances = 3
    total = 0.0
    for t in topics.table():
        total += t.rate_hz * (nav_instances if "{instance}" in t.key else 1)
    return total


def recorder_rate(endpoint: str, target_rate: float, seconds: float) -> tuple[int, int, float]:
    """Publish a sensor mix at target_rate msg/s; return (published, recorded, achieved rate)."""
    path = Path(tempfile.mkdtemp()) / "bench.mcap"
    env = dict(os.environ, COOPNAV_ROUTER=endpoint, PYTHONPATH=str(ROOT))
    rec = subprocess.Popen([sys.executable, "-m", "services.recorder", "--scenario", "", "--set", f"path={path}"],
                           env=env, stderr=subprocess.DEVNULL)
    spec = ServiceSpec("sim", "sim", StrictModel, clock_source=True)
    mix = [("uuv/sensors/ahrs", msgs.AhrsSample()), ("uuv/sensors/dvl", msgs.DvlSample(altitude_m=20)),
           ("sim/truth/uuv", msgs.GroundTruthSeries(vehicle="uuv", sample_ns=range(5), position_m=[0.0] * 15)), ("sim/clock", msgs.Clock()),
           ("uuv/sensors/mbes", ping(256)), ("uuv/nav/coop/pose", msgs.NavPose(method="coop"))]
    sent = 0
    with bus.open_session(endpoint) as s:
        seen = {"alive": False}
        tok = s.liveliness().declare_subscriber("sys/alive/recorder", lambda _: seen.update(alive=True), history=True)
        while not seen["alive"]:
            time.sleep(0.05)
        node = Node(spec, s, StrictModel(), Scenario())
        t0 = time.perf_counter()
        n_total = int(target_rate * seconds)
        while sent < n_total:
            key, m = mix[sent % len(mix)]
            node.now_ns = sent * 1000 + 1
            if key == "sim/clock":
                m.sim_time_ns = node.now_ns
            m.header.stamp_ns = 0
            node.publish(key, m)
            sent += 1
            ahead = sent / target_rate - (time.perf_counter() - t0)
            if ahead > 0.002:
                time.sleep(ahead)
        achieved = sent / (time.perf_counter() - t0)
        time.sleep(1.0)
        tok.undeclare()
    rec.send_signal(signal.SIGTERM)
    rec.wait(timeout=10)
    info = mcaptools.info(path)
    recorded = sum(n for k, (_, n) in info.channels.items() if not k.startswith("sys/"))
    return sent, recorded, achieved


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--messages", type=int, default=20000)
    ap.add_argument("--speed", type=float, default=50.0, help="target real-time factor of the paper scenario")
    ap.add_argument("--seconds", type=float, default=5.0)
    args = ap.parse_args()
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    router = subprocess.Popen([sys.executable, "-m", "services.router", "--listen", endpoint], env=env,
                              stderr=subprocess.DEVNULL)
    try:
        with bus.open_session(endpoint):
            pass
        print("bus latency through the router (loopback, 2 sessions, protobuf encode+decode):")
        for beams in (8, 1200):
            size, p50, p99, rate = latency(endpoint, beams, args.messages)
            print(f"  {size:6d} B: p50 {p50:7.1f} us  p99 {p99:7.1f} us  throughput {rate:9.0f} msg/s")
        paper = paper_rate_hz()
        target = 3 * paper * args.speed
        print(f"paper scenario nominal rate: {paper:.0f} msg/s sim -> x{args.speed:g} = {paper * args.speed:.0f} msg/s; "
              f"recorder target 3x = {target:.0f} msg/s")
        sent, recorded, achieved = recorder_rate(endpoint, target, args.seconds)
        print(f"recorder: published {sent} at {achieved:.0f} msg/s, recorded {recorded} (lost {sent - recorded})")
    finally:
        router.send_signal(signal.SIGTERM)
        router.wait(timeout=5)


if __name__ == "__main__":
    main()
