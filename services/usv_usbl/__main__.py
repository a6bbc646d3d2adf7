"""USBL fix service (USV): raw USBL measurement + USV GNSS/AHRS pose -> UUV transponder fix.

With beacon_period_s > 0 it also sends the USV's modem transducer position every period as a
range beacon (kind "usv_beacon", beacon.py) for one-way travel time ranging on the UUV.

Publishes each fix locally on usv/usbl/fix (no delay, for the USV follower) and,
packed into the 30-byte payload of coopnav.acoustic.usbl_fix (36 bytes with send_line_of_sight:
the vector from the transceiver to the fix, for a UUV estimating the range scale; 42 with
send_transceiver_attitude: also the transceiver frame's attitude, for a UUV estimating its mounting error), as an
AcousticPacket (kind "usbl_fix") on usv/link/tx for the UUV. Both are stamped with the
fix's ready time (the data time from which it was computable, core.py), and that is the
packet's hand-over time tx_ns: a function of the data, not of when this process ran.

The USBL transceiver is the USV's modem, so this service also relays MAVLink (relay.py, with
relay_mavlink): the ground station's frames for the UUV from usv/mavlink/in/* down the link (kind
"mavlink"), the UUV's answers from usv/link/rx up on usv/mavlink/relayed; a mission upload for the UUV it takes
at once in the UUV's name and hands on to the UUV itself (relay_store_uploads).
"""

from __future__ import annotations

import sys

import numpy as np

from coopnav import geometry, mavlink, runstate, schemas
from coopnav.acoustic import mavlink_frames, usbl_fix, usv_beacon
from coopnav.geoframe import TrueNorth, geo_frame
from coopnav.node import Node, ServiceSpec
from coopnav.service_main import run_service
from services.usv_usbl import relay_storage
from services.usv_usbl.beacon import Beacon, BeaconSchedule
from services.usv_usbl.config import UsblServiceConfig
from services.usv_usbl.core import Fix, Measurement, UsblCore
from services.usv_usbl.relay import MavlinkRelay
from services.usv_usbl.viz import fix_scene

SPEC = ServiceSpec(
    name="usv_usbl",
    side="usv",
    config=UsblServiceConfig,
    publishes=("usv/usbl/fix", "usv/usbl/viz/fix", "usv/link/tx", "usv/mavlink/relayed"),
    subscribes=("usv/sensors/usbl", "usv/sensors/gnss", "usv/sensors/ahrs", "usv/mavlink/in/*", "usv/link/rx"),
    description=__doc__,
)


def sample_time(msg) -> int:
    return msg.header.sample_ns or msg.header.stamp_ns


def make_core(cfg: UsblServiceConfig) -> UsblCore:
    return UsblCore(
        cfg.mounts(),
        cfg.noise(),
        cfg.ahrs_rotation_bs(),
        max_wait_ns=int(cfg.max_wait_s * 1e9),
        max_extrapolation_ns=int(cfg.max_extrapolation_s * 1e9),
        buffer_ns=int(cfg.buffer_s * 1e9),
        compensation=cfg.motion_compensation,
        turnaround_ns=int(round(cfg.transponder_turnaround_s * 1e9)),
    )


class UsblService:
    def __init__(self, node: Node):
        self.node = node
        cfg: UsblServiceConfig = node.config
        self.core = make_core(cfg)
        self.true_north = TrueNorth(geo_frame(node.scenario.scenario))
        self.usv_at = (0.0, 0.0)  # map north, east of the last GNSS fix: where the AHRS heading is turned
        self.link_seq = 0
        self.beacons = (BeaconSchedule(int(cfg.beacon_period_s * 1e9), int(cfg.beacon_velocity_baseline_s * 1e9),
                                       cfg.mounts(), cfg.gnss_std_m, cfg.gnss_vertical_std_m, cfg.attitude_std_rad)
                        if cfg.beacon_period_s > 0 else None)  # fmt: skip
        self.relay = (MavlinkRelay(mavlink.load_key(cfg.signing_key), cfg.modem_frame_bytes,
                                   round(cfg.relay_latency_s * 1e9), mavlink_frames.TIMEOUT_NS,
                                   round(cfg.relay_resend_min_s * 1e9), round(cfg.fragment_interval_s * 1e9),
                                   cfg.relay_store_uploads, cfg.relay_upload_max_items,
                                   round(cfg.relay_reply_age_s * 1e9), round(cfg.relay_upload_retry_s * 1e9),
                                   cfg.relay_upload_tries, cfg.relay_upload_window, cfg.modem_parity)
                      if cfg.relay_mavlink else None)  # fmt: skip
        self.storage_path = None
        self.resume_upload = None  # an upload a previous process stored, for the first clock tick

    def on_gcs_frames(self, msg) -> None:
        """The ground station's MAVLink (usv/mavlink/in/*): the frames for the UUV down the acoustic link (a
        stored upload answered at once)."""
        now = self.node.now_ns
        answers = self.relay.down(msg.data, msg.header.stamp_ns, now)
        self.relay_out(now)  # first: a stored upload is on disk before its ACK goes
        self.publish_up(answers, self.relay.answers_ns)

    def on_link(self, msg) -> None:
        """A delivery from the UUV (usv/link/rx): its MAVLink answers up to the ground station."""
        if msg.kind != mavlink_frames.KIND:
            return
        self.publish_up(self.relay.up(msg.payload, msg.header.stamp_ns), msg.header.stamp_ns)  # a data time
        self.relay_out(self.node.now_ns)

    def on_relay_clock(self, now_ns: int) -> None:
        if self.resume_upload is not None:  # a previous process's upload, not delivered: again from its start
            self.relay.resume(self.resume_upload, now_ns)
            self.node.log.info("relay: the stored upload of %d items goes to the UUV again",
                               len(self.resume_upload.items))
            self.resume_upload = None
        if self.relay.idle:  # most clock ticks: nothing waits
            return
        verdict, stamp_ns = self.relay.tick(now_ns)
        self.publish_up(verdict, stamp_ns)  # at its data time (up to the outbox's lead ahead of the clock)
        self.relay_out(now_ns)

    def publish_up(self, data: bytes, stamp_ns: int) -> None:
        if data:
            frame = schemas.msgs.MavlinkFrame(data=data, source="uuv")
            frame.header.stamp_ns = stamp_ns
            self.node.publish("usv/mavlink/relayed", frame)

    def relay_out(self, now_ns: int) -> None:
        """The relay's fragments due at the modem, its notes to the log, its counters."""
        for tx_ns, f in self.relay.release(now_ns):
            self.send(mavlink_frames.KIND, f, tx_ns)
        for note in self.relay.notes:
            self.node.log.info("relay: %s", note)
        self.relay.notes.clear()
        for name, value in self.relay.all_counters().items():
            self.node.counters[f"relay:{name}"] = value
        if self.relay.stored_changed and self.storage_path is not None:
            upload = self.relay.pending_upload
            runstate.keep(self.node, self.storage_path, lambda key: relay_storage.encode(upload, key))
        self.relay.stored_changed = False

    def take_up_storage(self) -> None:
        """What a previous process of this relay kept: an upload still on its way to the UUV (relay_storage.py)."""
        self.storage_path = runstate.path_for(self.node.id, "json")
        if self.storage_path is not None:
            runstate.take_up(self.node, self.storage_path, relay_storage.decode,
                             lambda state: setattr(self, "resume_upload", state["upload"]))  # fmt: skip

    def on_gnss(self, msg) -> None:
        if msg.valid:
            self.core.add_gnss(sample_time(msg), geometry.vec(msg.position_map))
            self.usv_at = (msg.position_map.x, msg.position_map.y)
        else:
            self.core.gnss_invalid(sample_time(msg))
            self.node.count("gnss_invalid")
        self.flush()

    def on_ahrs(self, msg) -> None:
        q = self.true_north.ahrs_in_map(geometry.quat(msg.orientation), msg.header.version, *self.usv_at)
        self.core.add_ahrs(sample_time(msg), np.asarray(q, dtype=float))
        self.flush()

    def on_usbl(self, msg) -> None:
        if not msg.valid:
            self.node.count("usbl_no_reply")
            return
        m = Measurement(
            msg.ping_id,
            sample_time(msg),
            msg.slant_range_m,
            msg.horizontal_angle_rad,
            msg.vertical_angle_rad,
            released_ns=msg.header.stamp_ns,
            travel_time_s=msg.travel_time_s,
        )
        self.core.add_measurement(m)
        self.flush()

    def flush(self) -> None:
        for fix in self.core.poll(self.node.now_ns):
            self.publish(fix)
        if self.beacons is not None:
            for b in self.beacons.poll(self.core.gnss, self.core.attitude):
                self.send_beacon(b)
            self.node.counters["beacon_no_pose"] = self.beacons.skipped
        for name, value in self.core.counters.items():
            self.node.counters[name] = value

    def send_beacon(self, b: Beacon) -> None:
        try:
            payload = usv_beacon.encode(usv_beacon.UsvBeacon(b.sample_ns, *b.transceiver.tolist(), *b.velocity.tolist(),
                                                             b.horizontal_std_m, b.vertical_std_m))  # fmt: skip
        except ValueError as e:
            self.node.count("encode_error")
            self.node.warn_once("encode_beacon", f"cannot pack the beacon of {b.sample_ns} ns: {e}")
            return
        self.send(usv_beacon.KIND, payload, b.ready_ns)
        self.node.count("beacons_sent")

    def send(self, kind: str, payload: bytes, tx_ns: int) -> None:
        """Hand a payload to the modem at its data time tx_ns."""
        self.link_seq += 1
        pkt = schemas.msgs.AcousticPacket(seq=self.link_seq, source="usv", kind=kind, payload=payload, tx_ns=tx_ns)
        pkt.header.stamp_ns = tx_ns
        self.node.publish("usv/link/tx", pkt)

    def publish(self, fix: Fix) -> None:
        msg = schemas.msgs.UsblFix(ping_id=fix.ping_id, slant_range_m=fix.slant_range_m)
        msg.header.frame_id = "map"
        msg.header.stamp_ns = fix.ready_ns
        geometry.set_vec(msg.position, fix.position)
        geometry.set_vec(msg.usv_position, fix.transceiver_position)
        msg.covariance.extend(float(v) for v in fix.covariance.ravel())
        self.node.publish("usv/usbl/fix", msg, sample_ns=fix.sample_ns)
        self.node.publish("usv/usbl/viz/fix", fix_scene(fix.ping_id, fix.sample_ns, fix.position, fix.covariance,
                                                        fix.transceiver_position, self.node.config.viz_trail_s))
        if not self.node.config.send_over_link:
            return
        cfg = self.node.config
        los = fix.position - fix.transceiver_position if cfg.send_line_of_sight or cfg.send_transceiver_attitude else None
        rpy = geometry.rot_to_euler(fix.transceiver_rotation) if cfg.send_transceiver_attitude else None
        try:
            payload = usbl_fix.encode(
                usbl_fix.UsblFixPayload(fix.sample_ns, fix.ping_id, fix.position, fix.covariance, los, rpy)
            )
        except ValueError as e:
            self.node.count("encode_error")
            self.node.warn_once("encode", f"cannot pack USBL fix {fix.ping_id}: {e}")
            return
        self.send(usbl_fix.KIND, payload, fix.ready_ns)


def setup(node: Node) -> UsblService:
    svc = UsblService(node)
    node.subscribe("usv/sensors/gnss", svc.on_gnss)
    node.subscribe("usv/sensors/ahrs", svc.on_ahrs)
    node.subscribe("usv/sensors/usbl", svc.on_usbl)
    node.on_clock(lambda now_ns: svc.flush())
    if svc.relay is not None:
        svc.take_up_storage()
        node.on_clock(svc.on_relay_clock)
        node.subscribe("usv/mavlink/in/*", svc.on_gcs_frames)
        node.subscribe("usv/link/rx", svc.on_link)
    return svc


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
