"""MAVLink gateway service: each vehicle's MAVLink stream <-> UDP for QGroundControl / any GCS.

Vehicle frames (uuv/mavlink/out, usv/mavlink/out) are sent to `udp_target` (QGroundControl
listens on 14550) and to every address that has sent us a datagram; GCS frames from UDP go
to uuv/mavlink/in/qgc or usv/mavlink/in/qgc by target system id (UUV 1, USV 2). With uuv_via_usv the UUV's
go to usv/mavlink/in/qgc for the USV's modem to relay (services/usv_usbl/relay.py) and the UUV's answers
come back from usv/mavlink/relayed (and its last HEARTBEAT from there again every second: core.py).
The gateway faces the outside world, so it works on the wall clock and is not part of the
simulator's lock-step (a slow GCS never stalls the simulation).
"""

from __future__ import annotations

import select
import socket
import sys
import time

from coopnav import mavlink
from coopnav.node import Node, ServiceSpec
from coopnav.schemas import msgs
from coopnav.service_main import run_service

from .config import GatewayConfig, split_hostport
from .core import GatewayCore

MAX_PEERS = 8
SPEC = ServiceSpec(
    name="mavlink_gateway",
    side="gcs",  # a ground-station bridge: it routes by target id, never UUV data to USV keys
    config=GatewayConfig,
    publishes=("uuv/mavlink/in/qgc", "usv/mavlink/in/qgc"),
    subscribes=("uuv/mavlink/out", "usv/mavlink/out", "usv/mavlink/relayed"),
    lockstep=False,
    description=__doc__,
)


def setup(node: Node) -> None:
    cfg: GatewayConfig = node.config
    core = GatewayCore(mavlink.load_key(cfg.signing_key), cfg.vehicles, cfg.accept_unsigned_udp, cfg.telemetry_max_hz,
                       cfg.uuv_via_usv, cfg.uuv_heartbeat_hold_s)  # fmt: skip
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(split_hostport(cfg.udp_bind))
    sock.setblocking(False)
    peers = [split_hostport(cfg.udp_target)]
    node.log.info("UDP %s:%d -> %s", *sock.getsockname(), cfg.udp_target)

    def to_udp(vehicle: str, m, via_modem: bool = False) -> None:
        send(core.vehicle_to_udp(vehicle, m.data, time.monotonic(), via_modem))

    def send(data: bytes) -> None:
        for peer in peers if data else ():
            try:
                sock.sendto(data, peer)
            except OSError:
                node.count("udp_send_error")  # e.g. nobody listening yet (ICMP unreachable)

    def from_udp() -> None:
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                node.count("udp_recv_error")
                return
            if addr not in peers and len(peers) < MAX_PEERS:
                peers.append(addr)
            node.count("udp_datagrams")
            for carrier, frames in core.udp_to_vehicles(data).items():
                node.publish(f"{carrier}/mavlink/in/qgc", msgs.MavlinkFrame(data=frames, source="qgc"))

    def sync_counters() -> None:
        for k, v in core.counters.items():
            node.counters[k] = v
        for k, v in core.rejected().items():
            node.counters[f"mavlink:{k}"] = v

    def loop() -> None:
        while not node.stop_event.is_set():
            ready, _, _ = select.select([sock], [], [], 0.02)
            if ready:
                from_udp()
            node.poll()
            send(core.held_heartbeat(time.monotonic()))
            sync_counters()

    for v in cfg.vehicles:
        node.subscribe(f"{v}/mavlink/out", lambda m, v=v: to_udp(v, m))
    if cfg.uuv_via_usv and "uuv" in cfg.vehicles:
        node.subscribe("usv/mavlink/relayed", lambda m: to_udp("uuv", m, via_modem=True))
    node.spin = loop  # wall-clock loop: UDP and the bus in one thread
    node.on_stop(sock.close)


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
