"""QGroundControl gateway, end to end with real processes.

router + uuv_autopilot + usv_follower + mavlink_gateway run as separate processes; a
pymavlink UDP GCS in another process sees both heartbeats, uploads a mission and starts
it through the gateway. Vehicle timers run on simulation time, so this test process
publishes sim/clock (real-time pace) in place of the simulator.
"""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from coopnav import bus, schemas
from coopnav.mavlink import mavlink2

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable


def free_port(kind=socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def spawn(args, env):
    return subprocess.Popen([PY, *args], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)  # fmt: skip


def stop(procs):
    """The supervisor's order: the vehicles and the gateway at once, then the router (first in `procs`).
    Exit codes only, with a generous grace: the 2 s shutdown bound is tests/test_platform_shutdown.py's,
    and this runs under load (the router, stopped together with its clients in a loaded CI run, once
    took over 5 s)."""
    codes = {}
    waves = [procs[1:], procs[:1]]
    for wave in waves:
        for _, p in wave:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for name, p in wave:
            try:
                codes[name] = p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                codes[name] = "hung"
    return codes


def publish_clock(router: str, stop_event: threading.Event) -> None:
    with bus.open_session(router) as session:
        pub = session.declare_publisher("sim/clock", encoding=bus.encoding_for("coopnav.v1.Clock"))
        t0 = time.monotonic()
        while not stop_event.wait(0.05):
            t = int((time.monotonic() - t0) * 1e9)
            clock = schemas.msgs.Clock(sim_time_ns=t, real_time_factor=1.0)
            clock.header.stamp_ns = t
            clock.header.version = schemas.versions()["coopnav.v1.Clock"]
            pub.put(clock.SerializeToString())
        pub.undeclare()


@pytest.mark.system
def test_udp_gcs_sees_both_vehicles_uploads_and_starts_a_mission():
    router = f"tcp/127.0.0.1:{free_port()}"
    gcs_port = free_port(socket.SOCK_DGRAM)
    env = {**os.environ, "COOPNAV_ROUTER": router, "PYTHONPATH": str(ROOT)}
    procs = [("router", spawn(["-m", "services.router", "--listen", router], env))]
    time.sleep(0.5)
    for svc, extra in (
        ("uuv_autopilot", []),
        ("usv_follower", []),
        ("mavlink_gateway", ["--set", f"udp_target=127.0.0.1:{gcs_port}"]),
    ):
        procs.append((svc, spawn(["-m", f"services.{svc}", "--scenario", "paper-high", *extra], env)))
    stop_clock = threading.Event()
    clock = threading.Thread(target=publish_clock, args=(router, stop_clock), daemon=True)
    clock.start()
    try:
        peer = subprocess.run([PY, str(ROOT / "tests" / "gcs_udp_peer.py"), str(gcs_port)], cwd=ROOT, env=env,
                              capture_output=True, text=True, timeout=60)  # fmt: skip
    finally:
        stop_clock.set()
        clock.join(timeout=5)
        codes = stop(procs)
    logs = {name: p.stdout.read()[-1500:] for name, p in procs}
    assert peer.returncode == 0, peer.stderr
    seen = json.loads(peer.stdout.strip().splitlines()[-1])
    assert seen["heartbeats"] == {"1": mavlink2.MAV_TYPE_SUBMARINE, "2": mavlink2.MAV_TYPE_SURFACE_BOAT}, logs
    assert seen["mission_ack"] == mavlink2.MAV_MISSION_ACCEPTED, logs
    assert seen["arm_ack"] == mavlink2.MAV_RESULT_ACCEPTED
    assert seen["start_ack"] == mavlink2.MAV_RESULT_ACCEPTED
    assert seen["uuv_mode"] == {"custom_mode": 1, "armed": True}
    assert all(code == 0 for code in codes.values()), (codes, logs)
