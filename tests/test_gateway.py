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

from coopnav import bus, mavlink, schemas
from coopnav.mavlink import (
    LINK_ACOUSTIC_TELEMETRY,
    LINK_GATEWAY,
    LINK_GATEWAY_MODEM,
    LINK_VEHICLE,
    MavlinkCodec,
    mavlink2,
)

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
    from services.usv_follower.params import PARAMS as USV_PARAMS
    from services.uuv_autopilot.params import PARAMS as UUV_PARAMS

    assert seen["params"] == {"1": [p.name for p in UUV_PARAMS], "2": [p.name for p in USV_PARAMS]}  # its editor
    assert seen["modes"] == ["Idle", "Mission", "Hold", "Abort (surface)", "Complete", "Return"]
    mission_int = mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert all(c is not None and c & mission_int for c in seen["capabilities"].values()), seen["capabilities"]
    assert seen["mission_ack"] == mavlink2.MAV_MISSION_ACCEPTED, logs
    assert seen["arm_ack"] == mavlink2.MAV_RESULT_ACCEPTED
    assert seen["start_ack"] == mavlink2.MAV_RESULT_ACCEPTED
    assert seen["uuv_mode"] == {"custom_mode": 1, "armed": True}
    assert all(code == 0 for code in codes.values()), (codes, logs)



def _datagrams(sock: socket.socket, wait_s: float) -> list:
    """(message, sender) of every MAVLink message that came on sock within wait_s (signatures checked)."""
    parser, out, deadline = MavlinkCodec(0, 0, mavlink.load_key(mavlink.DEFAULT_KEY)), [], time.monotonic() + wait_s
    while time.monotonic() < deadline:
        sock.settimeout(max(0.01, deadline - time.monotonic()))
        try:
            data, sender = sock.recvfrom(65535)
        except TimeoutError:
            break
        out += [(m, sender) for m in parser.parse(data)]
    return out


@pytest.mark.system
def test_the_submerged_uuv_through_the_modem_has_a_udp_link_of_its_own_beside_its_radio():
    """uuv_modem_udp_target: the UUV's radio on the first link, what the USV's modem relays on the second (a link a
    ground station marks high latency), and each link's frames for the UUV go the way they came."""
    router = f"tcp/127.0.0.1:{free_port()}"
    radio_port, modem_port = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)
    env = {**os.environ, "COOPNAV_ROUTER": router, "PYTHONPATH": str(ROOT)}
    procs = [("router", spawn(["-m", "services.router", "--listen", router], env))]
    time.sleep(0.5)
    procs.append(("mavlink_gateway", spawn(["-m", "services.mavlink_gateway", "--scenario", "paper-high",
                                            "--set", f"udp_target=127.0.0.1:{radio_port}",
                                            "--set", f"uuv_modem_udp_target=127.0.0.1:{modem_port}"], env)))  # fmt: skip
    sockets = []
    for port in (radio_port, modem_port):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", port))
        sockets.append(s)
    radio, modem = sockets
    key = mavlink.load_key(mavlink.DEFAULT_KEY)
    uuv_radio, uuv_acoustic = MavlinkCodec(1, 1, key, LINK_VEHICLE), MavlinkCodec(1, 1, key, LINK_ACOUSTIC_TELEMETRY)
    qgc = MavlinkCodec(255, 190, None, require_signed=False)  # QGroundControl signs nothing
    frame_type = "coopnav.v1.MavlinkFrame"
    into = {"uuv/mavlink/in/qgc": [], "usv/mavlink/in/qgc": []}
    heard = {"radio": [], "modem": []}
    try:
        with bus.open_session(router) as session:
            pubs = {k: session.declare_publisher(k, encoding=bus.encoding_for(frame_type))
                    for k in ("uuv/mavlink/out", "usv/mavlink/relayed")}  # fmt: skip
            subs = [session.declare_subscriber(k, lambda s, k=k: into[k].append(
                schemas.decode(frame_type, s.payload.to_bytes()).data)) for k in into]  # fmt: skip
            deadline = time.monotonic() + 30
            while not (heard["radio"] and heard["modem"]) and time.monotonic() < deadline:  # until the gateway is up
                beat = uuv_radio.mav.heartbeat_encode(mavlink2.MAV_TYPE_SUBMARINE, 0, 0, 1, 4)
                report = uuv_acoustic.mav.high_latency2_encode(
                    1000, mavlink2.MAV_TYPE_SUBMARINE, 0, 1, 375000000, 1295000000, -20, 0, 0, 0, 0, 0, 0, 0, 0, 0,
                    0, 0, 0, 0, 0, 80, 1, 0, 0, 0, 0)  # fmt: skip
                for topic, codec, m in (("uuv/mavlink/out", uuv_radio, beat), ("usv/mavlink/relayed", uuv_acoustic, report)):
                    pubs[topic].put(schemas.msgs.MavlinkFrame(data=codec.pack(m), source="uuv").SerializeToString())
                heard["radio"] += _datagrams(radio, 0.3)
                heard["modem"] += _datagrams(modem, 0.3)
            heard["radio"] += _datagrams(radio, 1.5)  # long enough for a held heartbeat (1 s), were there one
            heard["modem"] += _datagrams(modem, 1.5)
            rtl = qgc.pack(qgc.mav.command_long_encode(1, 1, mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, *[0] * 7))
            to_usv = qgc.pack(qgc.mav.command_long_encode(2, 1, mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, *[0] * 7))
            if heard["radio"] and heard["modem"]:
                modem.sendto(rtl + to_usv, heard["modem"][0][1])  # to the socket the gateway sends from
                radio.sendto(rtl, heard["radio"][0][1])
            deadline = time.monotonic() + 10
            while not (into["uuv/mavlink/in/qgc"] and into["usv/mavlink/in/qgc"]) and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(0.3)
            for s in subs:
                s.undeclare()
            for p in pubs.values():
                p.undeclare()
    finally:
        for s in sockets:
            s.close()
        codes = stop(procs)
    logs = {name: p.stdout.read()[-1500:] for name, p in procs}
    assert {m.get_type() for m, _ in heard["radio"]} == {"HEARTBEAT"}, logs  # the radio's, nothing relayed
    assert {m.get_type() for m, _ in heard["modem"]} == {"HIGH_LATENCY2"}  # the modem's, and no held heartbeats
    parser = MavlinkCodec(0, 0, key)
    (by_radio,), (by_modem,) = into["uuv/mavlink/in/qgc"], into["usv/mavlink/in/qgc"]
    assert [m.target_system for m in parser.parse(by_radio)] == [1] and by_radio[-13] == LINK_GATEWAY
    assert [m.target_system for m in parser.parse(by_modem)] == [1]  # the USV's frame is not the modem link's
    assert by_modem[-13] == LINK_GATEWAY_MODEM  # a signing stream of its own beside the radio link's
    assert all(code == 0 for code in codes.values()), (codes, logs)
