"""MAVLink gateway service: each vehicle's MAVLink stream <-> UDP for QGroundControl / any GCS.

Vehicle frames (uuv/mavlink/out, usv/mavlink/out) are sent to `udp_target` (QGroundControl
listens on 14550) and to every address that has sent us a datagram; GCS frames from UDP go
to uuv/mavlink/in/qgc or usv/mavlink/in/qgc by target system id (UUV 1, USV 2). With uuv_via_usv the UUV's
go to usv/mavlink/in/qgc for the USV's modem to relay (services/usv_usbl/relay.py) and the UUV's answers
come back from usv/mavlink/relayed (and its last HEARTBEAT from there again every second: core.py). With
uuv_modem_udp_target those go on a second UDP link of their own (udp_link.py), a high-latency link for the ground
station, and the first carries the UUV's radio.
The gateway faces the outside world, so it works on the wall clock and is not part of the
simulator's lock-step (a slow GCS never stalls the simulation).
"""

from __future__ import annotations

import select
import sys
import time

from coopnav import mavlink
from coopnav.node import Node, ServiceSpec
from coopnav.service_main import run_service

from .config import GatewayConfig
from .core import GatewayCore
from .udp_link import UdpLink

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
    key = mavlink.load_key(cfg.signing_key)
    core = GatewayCore(key, cfg.vehicles, cfg.accept_unsigned_udp, cfg.telemetry_max_hz, cfg.uuv_via_usv,
                       cfg.uuv_heartbeat_hold_s)  # fmt: skip
    radio = UdpLink(node, core, cfg.udp_bind, cfg.udp_target)
    links = [radio]
    modem = None
    if cfg.modem_link:  # the UUV through the USV's modem on a link of its own: no held heartbeats (not checked)
        modem_core = GatewayCore(key, ["uuv"], cfg.accept_unsigned_udp, cfg.telemetry_max_hz, uuv_via_usv=True,
                                 signing_link=mavlink.LINK_GATEWAY_MODEM)  # fmt: skip
        modem = UdpLink(node, modem_core, cfg.uuv_modem_udp_bind, cfg.uuv_modem_udp_target, prefix="modem_link:")
        links.append(modem)

    def to_udp(link: UdpLink, vehicle: str, m, via_modem: bool = False) -> None:
        link.send(link.core.vehicle_to_udp(vehicle, m.data, time.monotonic(), via_modem))

    def loop() -> None:
        sockets = {link.sock: link for link in links}
        while not node.stop_event.is_set():
            ready, _, _ = select.select(list(sockets), [], [], 0.02)
            for sock in ready:
                sockets[sock].receive()
            node.poll()
            radio.send(core.held_heartbeat(time.monotonic()))
            for link in links:
                link.sync_counters()

    for v in cfg.vehicles:
        node.subscribe(f"{v}/mavlink/out", lambda m, v=v: to_udp(radio, v, m))
    if modem is not None:
        node.subscribe("usv/mavlink/relayed", lambda m: to_udp(modem, "uuv", m, via_modem=True))
    elif cfg.uuv_via_usv and "uuv" in cfg.vehicles:
        node.subscribe("usv/mavlink/relayed", lambda m: to_udp(radio, "uuv", m, via_modem=True))
    node.spin = loop  # wall-clock loop: UDP and the bus in one thread


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
