"""One UDP link of the gateway: a socket, the ground stations heard on it and the core that routes its frames.

The gateway has one link for the vehicles' radios (and, with uuv_via_usv, the UUV through the USV), and with
uuv_modem_udp_target a second, high-latency one for the UUV through the USV's modem only. Each is one UdpLink;
its counters go to the node's with a prefix ("" for the first link, "modem_link:" for the second).
"""

from __future__ import annotations

import socket

from coopnav.schemas import msgs

from .config import split_hostport
from .core import GatewayCore

MAX_PEERS = 8


class UdpLink:
    def __init__(self, node, core: GatewayCore, bind: str, target: str, prefix: str = ""):
        self.node, self.core, self.prefix = node, core, prefix
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(split_hostport(bind))
        self.sock.setblocking(False)
        self.peers = [split_hostport(target)]  # and every address that sends us a datagram (up to MAX_PEERS)
        node.log.info("UDP %s:%d -> %s%s", *self.sock.getsockname(), target,
                      " (the UUV through the USV's modem: a high-latency link)" if prefix else "")  # fmt: skip
        node.on_stop(self.sock.close)

    def send(self, data: bytes) -> None:
        for peer in self.peers if data else ():
            try:
                self.sock.sendto(data, peer)
            except OSError:
                self.node.count(f"{self.prefix}udp_send_error")  # e.g. nobody listening yet (ICMP unreachable)

    def receive(self) -> None:
        """Every datagram waiting: its frames to <carrier>/mavlink/in/qgc."""
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.node.count(f"{self.prefix}udp_recv_error")
                return
            if addr not in self.peers and len(self.peers) < MAX_PEERS:
                self.peers.append(addr)
            self.node.count(f"{self.prefix}udp_datagrams")
            for carrier, frames in self.core.udp_to_vehicles(data).items():
                self.node.publish(f"{carrier}/mavlink/in/qgc", msgs.MavlinkFrame(data=frames, source="qgc"))

    def sync_counters(self) -> None:
        for k, v in self.core.counters.items():
            self.node.counters[f"{self.prefix}{k}"] = v
        for k, v in self.core.rejected().items():
            self.node.counters[f"{self.prefix}mavlink:{k}"] = v
