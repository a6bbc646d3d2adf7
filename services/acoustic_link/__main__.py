"""Acoustic link emulator: the only path between uuv/** and usv/**.

Subscribes each side's tx key, delivers on the other side's rx key after the
link model (core.py, params.py) or a scripted fake (fake.py), all on sim time;
publishes every transmission's fate on link/transmissions. A sim-side service:
it reads ground truth (sim/truth/uuv, sim/truth/usv) for the vehicles' range.
"""

from __future__ import annotations

import sys

import numpy as np

from coopnav import geometry, schemas
from coopnav.node import Node, ServiceSpec, run_service
from services.acoustic_link.config import AcousticLinkConfig
from services.acoustic_link.core import Delivery, LinkCore, Packet, Record
from services.acoustic_link.fake import FakeLink

TX_KEYS = {"usv/link/tx": "usv_to_uuv", "uuv/link/tx": "uuv_to_usv"}
RX_KEYS = {"usv_to_uuv": "uuv/link/rx", "uuv_to_usv": "usv/link/rx"}
MAX_TX_AHEAD_NS = 1_000_000_000
TRUTH_KEYS = {"sim/truth/uuv": "uuv", "sim/truth/usv": "usv"}

SPEC = ServiceSpec(
    name="acoustic_link",
    side="link",
    config=AcousticLinkConfig,
    publishes=("uuv/link/rx", "usv/link/rx", "link/transmissions"),
    subscribes=("uuv/link/tx", "usv/link/tx", "sim/truth/uuv", "sim/truth/usv"),
    description=__doc__,
)


class LinkService:
    def __init__(self, node: Node):
        self.node = node
        cfg: AcousticLinkConfig = node.config
        self.positions: dict[str, np.ndarray] = {}
        if cfg.fake_script:
            self.link = FakeLink(cfg.fake_script, cfg.max_payload_bytes, self.range_at)
        else:
            self.link = LinkCore(cfg.params(), node.scenario.scenario.seed, self.range_at)

    def range_at(self, t_ns: int) -> float | None:
        """Slant range between the vehicle body origins (latest truth)."""
        if len(self.positions) < 2:
            return None
        return float(np.linalg.norm(self.positions["uuv"] - self.positions["usv"]))

    def on_truth(self, vehicle: str, msg) -> None:
        p = geometry.vec(msg.pose.position)
        if np.all(np.isfinite(p)):
            self.positions[vehicle] = p
        else:
            self.node.count("truth_not_finite")

    def on_tx(self, direction: str, msg) -> None:
        now = self.node.now_ns
        # The sender's hand-over time; our clock may lag it a little (lock-step allows a lag),
        # but a stamp far ahead of our clock is not trusted (it would stall the channel).
        handed = msg.tx_ns or msg.header.stamp_ns or now
        if handed > now + MAX_TX_AHEAD_NS:
            self.node.count("tx_stamp_ahead")
            handed = now
        self.link.submit(direction, Packet(msg.seq, msg.kind, len(msg.payload), handed, payload=msg))
        self.flush(now)

    def flush(self, now_ns: int) -> None:
        deliveries, records = self.link.advance(now_ns)
        for d in deliveries:
            self._deliver(d)
        for r in records:
            self.node.publish("link/transmissions", self._transmission(r))
        for name, value in self.link.counters.items():
            self.node.counters[f"link:{name}"] = value

    def _deliver(self, d: Delivery) -> None:
        src = d.packet.payload
        out = schemas.msgs.AcousticPacket()
        out.CopyFrom(src)
        out.tx_ns = d.packet.tx_ns
        out.header.stamp_ns = d.rx_ns  # the exact model delivery time (published at the first tick >= it)
        out.header.sample_ns = d.packet.tx_ns
        self.node.publish(RX_KEYS[d.direction], out)

    @staticmethod
    def _transmission(r: Record):
        m = schemas.msgs.LinkTransmission(
            direction=r.direction,
            seq=r.seq,
            kind=r.kind,
            size_bytes=r.size_bytes,
            tx_ns=r.tx_ns,
            rx_ns=r.rx_ns,
            delivered=r.delivered,
            fate=r.fate,
            range_m=r.range_m,
            delay_s=r.delay_s,
            propagation_s=r.propagation_s,
            queue_s=r.queue_s,
            latency_s=r.latency_s,
            serialization_s=r.serialization_s,
            hold_s=r.hold_s,
        )
        m.header.frame_id = "map"
        return m


def setup(node: Node) -> LinkService:
    svc = LinkService(node)
    for key, vehicle in TRUTH_KEYS.items():
        node.subscribe(key, lambda m, v=vehicle: svc.on_truth(v, m))
    for key, direction in TX_KEYS.items():
        node.subscribe(key, lambda m, d=direction: svc.on_tx(d, m))
    node.on_clock(lambda clock: svc.flush(node.now_ns))
    mode = (
        f"fake script {node.config.fake_script}"
        if node.config.fake_script
        else f"profile {node.config.profile}"
    )
    node.log.info("acoustic link: %s", mode)
    return svc


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
