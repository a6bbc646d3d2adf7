"""Acoustic link emulator: the only path between uuv/** and usv/**.

Subscribes each side's tx key, delivers on the other side's rx key after the
link model (core.py, params.py) or a scripted fake (fake.py), all on sim time;
publishes every transmission's fate on link/transmissions. A sim-side service:
it reads ground truth (sim/truth/uuv, sim/truth/usv) for the vehicles' range. The model
runs only as far as every sender's packets are in (horizon.py: the senders' NodeStatus),
so each transmission starts at its own tx_ns whatever the machine load, and only as far as
both vehicles' truth is in, so its range is the truth's at that tx_ns (horizon.TruthHorizon).
A vehicle's battery cut-off (<vehicle>/failsafe "battery_cutoff", which the simulator publishes
before the truth of that step) silences its modem from then on (core.py).
"""

from __future__ import annotations

import bisect
import heapq
import itertools
import sys
from collections import deque

import numpy as np

from coopnav import geometry, schemas, topics
from coopnav.node import CUTOFF_REASON, Node, ServiceSpec
from coopnav.service_main import run_service
from coopnav.truth import truth_samples
from services.acoustic_link.config import AcousticLinkConfig
from services.acoustic_link.core import Delivery, LinkCore, Packet, Record
from services.acoustic_link.fake import FakeLink
from services.acoustic_link.horizon import SenderHorizon, TruthHorizon
from services.acoustic_link.viz import link_scene, transmission_entity

TX_KEYS = {"usv/link/tx": "usv_to_uuv", "uuv/link/tx": "uuv_to_usv"}
DIRECTION_ORDER = {"usv_to_uuv": 0, "uuv_to_usv": 1}  # equal tx times: a fixed order
RX_KEYS = {"usv_to_uuv": "uuv/link/rx", "uuv_to_usv": "usv/link/rx"}
HORIZON_KEYS = ("uuv/link/horizon", "usv/link/horizon")
HORIZON_PERIOD_NS = 100_000_000  # a receiver merging deliveries in time order waits at most this long extra
MAX_TX_AHEAD_NS = 1_000_000_000
TRUTH_HISTORY_NS = 10_000_000_000  # truth kept for range_at: the model runs < 3 s behind now
TRUTH_KEYS = {"sim/truth/uuv": "uuv", "sim/truth/usv": "usv"}

SPEC = ServiceSpec(
    name="acoustic_link",
    side="link",
    config=AcousticLinkConfig,
    publishes=("uuv/link/rx", "usv/link/rx", *HORIZON_KEYS, "link/transmissions", "link/viz"),
    subscribes=("uuv/link/tx", "usv/link/tx", "sim/truth/uuv", "sim/truth/usv", "uuv/failsafe", "usv/failsafe",
                "sys/status/{node}"),
    description=__doc__,
)


class LinkService:
    def __init__(self, node: Node):
        self.node = node
        cfg: AcousticLinkConfig = node.config
        # vehicle -> (stamp, body position, modem transducer position, velocity), map, m and m/s
        self.positions: dict[str, deque[tuple[int, np.ndarray, np.ndarray, np.ndarray]]] = {}
        self.levers = {v: np.asarray(m, dtype=float) for v, m in cfg.transducers_m().items()}
        self.sound_speed = cfg.params().sound_speed_model()  # the arrival times' profile (None: constant)
        self.senders = tuple(topics.lookup(key).publisher for key in TX_KEYS)  # node ids
        self.horizon = SenderHorizon(self.senders)
        self.truth_horizon = TruthHorizon(tuple(TRUTH_KEYS.values()))
        self.pending: list = []  # packets not yet inside the horizon: ((tx_ns, direction, arrival), direction, Packet)
        self._arrivals = itertools.count()
        self.horizon_published_ns = -HORIZON_PERIOD_NS
        if cfg.fake_script:
            self.link = FakeLink(cfg.fake_script, cfg.max_payload_bytes, self.range_at)
        else:
            self.link = LinkCore(cfg.params(), node.scenario.scenario.seed, self.range_at, self.travel_s)

    def range_at(self, t_ns: int) -> float | None:
        """Slant range between the vehicle body origins at t_ns (truth at or just before it)."""
        at = [self._position_at(v, t_ns) for v in ("uuv", "usv")]
        if at[0] is None or at[1] is None:
            return None
        return float(np.linalg.norm(at[0] - at[1]))

    def travel_s(self, direction: str, emitted_ns: int) -> float | None:
        """Travel time of a signal emitted at emitted_ns from the sender's transducer to where the
        receiver's transducer is when the wavefront reaches it (truth up to emitted_ns only, the
        receiver carried on at its velocity then: the result never depends on how much truth is in)."""
        sender, receiver = ("usv", "uuv") if direction == "usv_to_uuv" else ("uuv", "usv")
        s, r = self._sample_at(sender, emitted_ns), self._sample_at(receiver, emitted_ns)
        if s is None or r is None:
            return None
        src, rx, v = s[2], r[2], r[3]
        tau = self._straight_ray_s(src, rx)
        for _ in range(2):  # fixed point of tau = travel(s(t), r(t + tau)): contracts by |v| / c
            tau = self._straight_ray_s(src, rx + v * tau)
        return tau

    def _straight_ray_s(self, a: np.ndarray, b: np.ndarray) -> float:
        """Travel time from a to b: through the sound-speed profile, or at the constant speed."""
        if self.sound_speed is None:
            return float(np.linalg.norm(b - a)) / self.node.config.sound_speed_mps
        return self.sound_speed.travel_time(a, b)

    def _position_at(self, vehicle: str, t_ns: int) -> np.ndarray | None:
        sample = self._sample_at(vehicle, t_ns)
        return None if sample is None else sample[1]

    def _sample_at(self, vehicle: str, t_ns: int):
        history = self.positions.get(vehicle)
        if not history:
            return None
        i = bisect.bisect_right(history, t_ns, key=lambda e: e[0])  # the model runs behind the newest truth
        return history[max(i - 1, 0)]

    def on_truth(self, vehicle: str, msg) -> None:
        try:
            series = truth_samples(msg)
        except ValueError:
            self.node.count("truth_malformed")
            return
        history = self.positions.setdefault(vehicle, deque())
        finite = np.isfinite(series.position).all(axis=1) & np.isfinite(series.quat_wxyz).all(axis=1)
        finite &= np.isfinite(series.velocity_map).all(axis=1)
        transducer = series.position + geometry.rotate_by_quats(series.quat_wxyz, self.levers[vehicle])
        for t_ns, p, x, v, ok in zip(series.t_ns.tolist(), series.position, transducer, series.velocity_map, finite,
                                     strict=True):  # fmt: skip
            if not ok:
                self.node.count("truth_not_finite")
                continue
            if history and t_ns <= history[-1][0]:
                self.node.count("truth_out_of_order")
                continue
            history.append((t_ns, p, x, v))
        while history and history[0][0] < history[-1][0] - TRUTH_HISTORY_NS:
            history.popleft()
        if history:
            now = self.node.now_ns
            before = self.truth_horizon.limit(now)
            self.truth_horizon.observe(vehicle, history[-1][0])
            if self.truth_horizon.limit(now) != before:  # the model may have been waiting for this series
                self.flush(now)

    def on_failsafe(self, msg) -> None:
        if msg.reason != CUTOFF_REASON or not hasattr(self.link, "cut_off"):  # a scripted link: its script decides
            return
        self.link.cut_off(msg.vehicle, msg.header.stamp_ns)
        self.node.log.info("%s battery cut off at %.2f s: its modem is silent from then on", msg.vehicle.upper(),
                           msg.header.stamp_ns / 1e9)

    def on_tx(self, direction: str, msg) -> None:
        now = self.node.now_ns
        # The sender's hand-over time; our clock may lag it a little (lock-step allows a lag),
        # but a stamp far ahead of our clock is not trusted (it would stall the channel).
        handed = msg.tx_ns or msg.header.stamp_ns or now
        if handed > now + MAX_TX_AHEAD_NS:
            self.node.count("tx_stamp_ahead")
            handed = now
        if handed < self.link.time_ns:
            self.node.count("tx_behind_model")  # will start at the model time (a sender broke the contract)
        order = (handed, DIRECTION_ORDER[direction], next(self._arrivals))
        heapq.heappush(self.pending, (order, direction, Packet(msg.seq, msg.kind, len(msg.payload), handed, payload=msg)))
        self.flush(now)

    def on_status(self, msg) -> None:
        self.horizon.report(msg.node, msg.processed_ns)
        self.flush(self.node.now_ns)

    def flush(self, now_ns: int) -> None:
        """Hand the model every packet up to the senders' (and the truth's) horizon, in tx order, and run it there."""
        limit = self.horizon.limit(now_ns)
        truth_limit = self.truth_horizon.limit(now_ns)
        if truth_limit is not None:
            limit = min(limit, truth_limit)
        while self.pending and self.pending[0][0][0] <= limit:
            _, direction, packet = heapq.heappop(self.pending)
            self.link.submit(direction, packet)
        deliveries, records = self.link.advance(limit)
        for d in deliveries:
            self._deliver(d)
        for r in records:
            self.node.publish("link/transmissions", self._transmission(r))
        drawn = [e for e in map(self._drawn, records) if e is not None]
        if drawn:
            self.node.publish("link/viz", link_scene(drawn))
        if self.link.time_ns >= self.horizon_published_ns + HORIZON_PERIOD_NS:
            self._publish_horizon(self.link.time_ns)
        for name, value in self.link.counters.items():
            self.node.counters[f"link:{name}"] = value
        if self.horizon.stale_skips:
            self.node.counters["sender_stale"] = self.horizon.stale_skips

    def _drawn(self, r: Record):
        """A transmission's line between the modems' transducers: the sender's at tx, the receiver's at its arrival
        (at tx if it never arrived; the truth kept for the range model, or the nearest before it). None without truth."""
        sender, receiver = ("usv", "uuv") if r.direction == "usv_to_uuv" else ("uuv", "usv")
        s, rx = self._sample_at(sender, r.tx_ns), self._sample_at(receiver, max(r.rx_ns, r.tx_ns))
        if s is None or rx is None:
            return None
        return transmission_entity(r, s[2], rx[2], self.node.config.viz_hold_s)

    def _publish_horizon(self, through_ns: int) -> None:
        """Every delivery up to through_ns is out (published before this, on the rx keys)."""
        self.horizon_published_ns = through_ns
        for key in HORIZON_KEYS:
            msg = schemas.msgs.LinkHorizon(through_ns=through_ns)
            msg.header.stamp_ns = through_ns
            self.node.publish(key, msg)

    def _deliver(self, d: Delivery) -> None:
        src = d.packet.payload
        out = schemas.msgs.AcousticPacket()
        out.CopyFrom(src)
        out.tx_ns = d.packet.tx_ns
        out.header.stamp_ns = d.rx_ns  # the exact model delivery time (published at the first tick >= it)
        out.header.sample_ns = d.packet.tx_ns
        out.emitted_ns, out.arrival_ns = d.emitted_ns, d.arrival_ns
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
    for sender in svc.senders:
        node.subscribe(f"sys/status/{sender}", svc.on_status)
    for key in ("uuv/failsafe", "usv/failsafe"):
        node.subscribe(key, svc.on_failsafe)
    node.on_clock(svc.flush)
    mode = (
        f"fake script {node.config.fake_script}"
        if node.config.fake_script
        else f"profile {node.config.profile}"
    )
    node.log.info("acoustic link: %s", mode)
    return svc


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
