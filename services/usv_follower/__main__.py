"""USV follower service: trails the UUV within USBL range (LOS + PID on GNSS, AHRS, USBL fixes).

Control is event-driven on the USV's own AHRS samples (stepper.py): one ThrusterCommand per
control period of sensor time, stamped with that sample time; USBL fixes are used from
fix_age_s after their ping on, so the commands are a pure function of the data streams.
While usv_usbl is alive (liveliness), a command whose fix horizon passed a valid raw USBL
ping (usv/sensors/usbl) waits for that ping's fix (stepper.py): which fixes a command uses
does not rest on the fix being fast enough. The UUV's uuv_status packets (usv/link/rx) are
used likewise from status_age_s after their delivery, once the link's delivery horizon
(usv/link/horizon) has passed that time (while the link is alive): they steer a USV without
fresh fixes towards where the UUV reports itself (core.py, state seek). usv/follower/status goes out with the first command of each status period, stamped with
its sample time (a data-time snapshot, like the commands). With each HEARTBEAT goes the UUV as the USV knows
it, an ADSB_VEHICLE (traffic.py), for a ground station that cannot reach the submerged UUV.
"""

from __future__ import annotations

import sys

import zenoh

from coopnav import bus, mavlink, runstate, uuv_status
from coopnav.acoustic import usbl_measurement
from coopnav.geoframe import TrueNorth, geo_frame
from coopnav.geometry import quat, quat_to_euler
from coopnav.node import Node, ServiceSpec
from coopnav.schemas import msgs
from coopnav.service_main import run_service

from . import storage
from .config import FollowerConfig
from .core import FollowerCore
from .mavlink_side import UsvMavlink
from .stepper import FollowerStepper
from .tracker import Fix
from .traffic import UuvTraffic

SPEC = ServiceSpec(
    name="usv_follower",
    side="usv",
    config=FollowerConfig,
    publishes=("usv/cmd/thrusters", "usv/follower/status", "usv/mavlink/out"),
    subscribes=(
        "usv/sensors/gnss",
        "usv/sensors/ahrs",
        "usv/sensors/usbl",
        "usv/sensors/battery",
        "usv/usbl/fix",
        "usv/link/rx",
        "usv/link/horizon",
        "usv/mavlink/in/*",
    ),
    description=__doc__,
)


def attitude_in_map(m, true_north: TrueNorth, usv_at) -> tuple[float, float, float]:
    """Roll, pitch, yaw of an AhrsSample in the map's axes (the follower steers in them): a v2 sample's heading
    is true, turned at the USV's last GNSS position (usv_at: north, east); a v1 one is map-referenced."""
    return quat_to_euler(true_north.ahrs_in_map(quat(m.orientation), m.header.version, *usv_at))


def setup(node: Node) -> None:
    cfg: FollowerConfig = node.config
    core = FollowerCore(cfg)
    geo = geo_frame(node.scenario.scenario)
    mav = UsvMavlink(core, geo, mavlink.load_key(cfg.signing_key), cfg.sysid)
    traffic = UuvTraffic(geo)  # the UUV as the USV hears it, for the ground station (ADSB_VEHICLE)

    def send(data: bytes) -> None:
        if data:
            node.publish("usv/mavlink/out", msgs.MavlinkFrame(data=data, source="usv"))

    stepper = FollowerStepper(core)
    for template in SPEC.publishes:  # up front: the first command must not be lost while routes form
        node.declare(template)

    def publish(commands) -> None:
        for c in commands:
            cmd = msgs.ThrusterCommand(setpoints=c.setpoints, next_sample_ns=c.next_sample_ns)
            node.publish("usv/cmd/thrusters", cmd, sample_ns=c.sample_ns)
            if c.status is not None:
                node.counters["input_out_of_order"] = stepper.inputs.out_of_order
                st = msgs.FollowerStatus(**c.status)
                st.header.stamp_ns = c.sample_ns
                node.publish("usv/follower/status", st, sample_ns=c.sample_ns)

    true_north = TrueNorth(mav.geo)
    usv_at = [0.0, 0.0]  # map north, east of the last valid GNSS fix: where the AHRS heading is turned

    def on_gnss(m) -> None:
        t_ns = m.header.sample_ns or m.header.stamp_ns
        if m.valid:
            usv_at[:] = (m.position_map.x, m.position_map.y)
        publish(stepper.on_gnss(t_ns, m.position_map.x, m.position_map.y, m.valid))

    def on_ahrs(m) -> None:
        roll, pitch, yaw = attitude_in_map(m, true_north, usv_at)
        publish(stepper.on_ahrs(m.header.sample_ns or m.header.stamp_ns, yaw, m.angular_velocity.z, roll, pitch))

    def on_ping(m) -> None:
        expect = usbl_measurement.usable(m.valid, m.slant_range_m, m.horizontal_angle_rad, m.vertical_angle_rad)
        publish(stepper.on_ping(m.header.sample_ns or m.header.stamp_ns, expect, m.ping_id))

    def on_fix(m) -> None:
        t_ns = m.header.sample_ns or m.header.stamp_ns
        p = m.position
        traffic.on_fix(t_ns / 1e9, p.x, p.y, p.z)
        commands = stepper.on_fix(t_ns, Fix(t_ns / 1e9, p.x, p.y, p.z, m.slant_range_m), m.ping_id)
        node.counters["late_fixes"] = stepper.late_fixes  # > 0: a fix came after its use horizon
        if stepper.min_fix_margin_ns is not None:  # how close the closest fix came to being late (0: late)
            node.counters["fix_margin_min_ms"] = max(0, stepper.min_fix_margin_ns // 1_000_000)
        node.counters["held_for_fix"] = stepper.held_commands
        node.counters["fixes_given_up"] = stepper.fixes_given_up
        publish(commands)

    def on_link(m) -> None:
        status = uuv_status.of_packet(m, lambda: node.count("uuv_status_malformed"))
        if status is None:
            return
        node.count("uuv_status_rx")
        traffic.on_status(status)
        publish(stepper.on_status(m.header.stamp_ns, status))  # the delivery time (sample_ns: the tx time)
        node.counters["late_statuses"] = stepper.late_statuses  # > 0: delivered after its use horizon

    def on_link_horizon(m) -> None:
        publish(stepper.on_link_horizon(m.through_ns))
        node.counters["link_waits_given_up"] = stepper.link_waits_given_up

    keep_orders = kept_orders(node, core, mav)

    def on_frame(m) -> None:
        answers = mav.on_mavlink(m.data)
        keep_orders()  # first: an order is on disk before its ACK goes (a ground station may count on it)
        node.config_changed(mav.params.take_changes())  # parameters set: in the log, the config published again
        send(answers)
        for k, v in mav.codec.counters.items():
            node.counters[f"mavlink:{k}"] = v
        node.counters.update(mav.params.counters)

    node.subscribe("usv/sensors/gnss", on_gnss)
    node.subscribe("usv/sensors/ahrs", on_ahrs)
    node.subscribe("usv/sensors/usbl", on_ping)
    node.subscribe("usv/sensors/battery", core.on_battery)  # MAVLink telemetry only: not in the command's inputs
    node.subscribe("usv/usbl/fix", on_fix)
    node.subscribe("usv/link/rx", on_link)
    node.subscribe("usv/link/horizon", on_link_horizon)
    node.subscribe("usv/mavlink/in/*", on_frame)

    def watch_alive(peer: str, flag: str) -> None:
        """stepper.<flag> = whether <peer> is alive (on zenoh's thread: it only flips a flag the stepper reads)."""
        on_alive = bus.direct(lambda sample: setattr(stepper, flag, sample.kind == zenoh.SampleKind.PUT))
        watch = node.session.liveliness().declare_subscriber(f"sys/alive/{peer}", on_alive, history=True)
        node.on_stop(watch.undeclare)

    stepper.await_fixes = False  # until usv_usbl is seen alive
    watch_alive("usv_usbl", "await_fixes")
    watch_alive("acoustic_link", "await_link")
    def heartbeat(now_ns: int) -> None:
        uuv = traffic.message(mav.mav, now_ns / 1e9) if cfg.report_uuv_traffic else None
        send(mav.heartbeat_frames() + (mav.codec.pack(uuv) if uuv is not None else b""))

    node.every(cfg.heartbeat_period_s, heartbeat)
    node.every(cfg.telemetry_period_s, lambda now_ns: send(mav.telemetry_frames()))


def kept_orders(node: Node, core: FollowerCore, mav: UsvMavlink):
    """Take up the ground station's orders a previous process kept (storage.py); returns the writer to call after
    each MAVLink frame (it writes only when they changed)."""
    path = storage.path_for(node.id)
    if path is None:
        return lambda: None
    def take_up(state: dict) -> None:
        for why in storage.restore(core, mav.params, state):
            node.log.warning("stored parameter not set again: %s", why)

    runstate.take_up(node, path, storage.decode, take_up)
    written = [storage.orders(core, mav.params)]

    def write() -> None:
        now = storage.orders(core, mav.params)
        if now != written[0]:
            runstate.keep(node, path, lambda key: storage.encode(now, key))
            written[0] = now

    return write


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
