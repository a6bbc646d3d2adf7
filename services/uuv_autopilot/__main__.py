"""UUV autopilot service: MAVLink mission server + LOS/PID control of the simulated UUV.

Control is event-driven on the navigation source (stepper.py): one ThrusterCommand per
control period of NavPose sample time, stamped with that sample time, so the commands are
a pure function of the data streams (no sim-time timer races the navigation process).
"""

from __future__ import annotations

import sys

from coopnav import mavlink, runstate
from coopnav.acoustic import mavlink_frames
from coopnav.geoframe import geo_frame
from coopnav.geometry import quat, quat_to_euler
from coopnav.node import Node, ServiceSpec
from coopnav.schemas import msgs
from coopnav.service_main import run_service

from . import storage
from .config import AutopilotConfig
from .control import NavState
from .core import AutopilotCore
from .stepper import ControlStepper

SPEC = ServiceSpec(
    name="uuv_autopilot",
    side="uuv",
    config=AutopilotConfig,
    publishes=("uuv/cmd/thrusters", "uuv/autopilot/status", "uuv/mavlink/out", "uuv/link/tx"),
    subscribes=("uuv/nav/*/pose", "uuv/sensors/dvl", "uuv/sensors/battery", "uuv/mavlink/in/*", "uuv/link/rx"),
    description=__doc__,
)


def nav_state(m) -> NavState:
    roll, pitch, yaw = quat_to_euler(quat(m.pose.orientation))
    p, v = m.pose.position, m.velocity_body
    t_ns = m.header.sample_ns or m.header.stamp_ns
    current = (m.current.x, m.current.y) if m.current_covariance else None  # a filter with current states
    return NavState(t_ns / 1e9, p.x, p.y, p.z, roll, pitch, yaw, v.x, v.y, v.z, m.angular_velocity_body.z, current)


def setup(node: Node) -> None:
    cfg: AutopilotConfig = node.config
    core = AutopilotCore(cfg, geo_frame(node.scenario.scenario), mavlink.load_key(cfg.signing_key))
    tx_seq = [0]

    def send(data: bytes) -> None:
        if data and not core.radio_up:  # under water: the radio's frames go nowhere
            node.count("radio_submerged_unsent")
        elif data:
            node.publish("uuv/mavlink/out", msgs.MavlinkFrame(data=data, source="uuv"))

    store = keep_storage(node, core)

    def on_frame(m) -> None:
        if not core.radio_up:  # a ground station's radio does not reach it under water
            node.count("radio_submerged_unheard")
            return
        answers = core.on_mavlink(m.data)
        store()  # first: a mission is on disk before its ACK goes
        node.config_changed(core.params.take_changes())
        send(answers)
        for k, v in core.codec.counters.items():
            node.counters[f"mavlink:{k}"] = v

    stepper = ControlStepper(core, causal=cfg.dvl_order == "causal")
    for template in SPEC.publishes:  # up front: the first command must not be lost while routes form
        node.declare(template)

    def publish(commands) -> None:
        for c in commands:
            cmd = msgs.ThrusterCommand(setpoints=c.setpoints, next_sample_ns=c.next_sample_ns)
            node.publish("uuv/cmd/thrusters", cmd, sample_ns=c.sample_ns)
            if c.events or c.acoustic:  # an item reached, the mission complete, a relayed command: keep it
                store()  # before the events and answers go, as for a radio frame
            node.config_changed(core.params.take_changes())  # a relayed PARAM_SET, or the stored ones set again
            send(c.events)
            if c.status:
                acoustic(c, "uuv_status", c.status)
            for fragment in c.acoustic:
                acoustic(c, mavlink_frames.KIND, fragment)
            if core.restored:
                node.warn_once("restored", core.restored)

    def acoustic(c, kind: str, payload: bytes) -> None:
        """Hand a payload of the step (its uuv_status, answers to relayed MAVLink) to the link at the next
        command's sample time: a data time (the same every run) that no progress this node has reported can
        be past yet (the simulator waits for this step's command before it steps beyond it, when the
        actuation delay is one control period); the link starts a packet at its tx_ns once that progress is
        reported."""
        tx_seq[0] += 1
        tx_ns = max(c.next_sample_ns, node.now_ns)
        pkt = msgs.AcousticPacket(seq=tx_seq[0], source="uuv", kind=kind, payload=payload, tx_ns=tx_ns)
        pkt.header.stamp_ns = tx_ns  # not the node clock at publish, which varies with arrival order
        node.publish("uuv/link/tx", pkt)

    def on_nav(m) -> None:
        publish(stepper.on_pose(m.header.sample_ns or m.header.stamp_ns, nav_state(m)))

    def on_dvl(m) -> None:
        publish(stepper.on_dvl(m.header.sample_ns or m.header.stamp_ns, m.bottom_lock, m.altitude_m))

    def on_battery(m) -> None:  # telemetry, and the low-battery abort at its stamp + battery_age_s (data time)
        if not core.on_battery(m, (m.header.sample_ns or m.header.stamp_ns) / 1e9):
            node.count("battery_rejected")

    def status(now_ns: int) -> None:
        node.publish("uuv/autopilot/status", msgs.AutopilotStatus(**core.status()))

    node.subscribe(cfg.nav_source, on_nav)
    node.subscribe("uuv/sensors/dvl", on_dvl)
    node.subscribe("uuv/sensors/battery", on_battery)
    node.subscribe("uuv/mavlink/in/*", on_frame)
    def on_link(m) -> None:
        if core.link_watch.enabled:  # every packet from the USV is contact (the lost-contact failsafe)
            core.on_link_delivery(m.header.stamp_ns / 1e9)
        if cfg.acoustic_commands and m.kind == mavlink_frames.KIND:
            core.acoustic.on_fragment(m.payload, m.header.stamp_ns / 1e9, core.last_t)
            node.counters.update({f"acoustic:{k}": v for k, v in core.acoustic.counters.items()})

    if core.link_watch.enabled or cfg.acoustic_commands:
        node.subscribe("uuv/link/rx", on_link)
    def counters(now_ns: int) -> None:
        node.counters.update({"input_out_of_order": stepper.inputs.out_of_order, "battery_late": core.battery_late,
                              "link_late": core.link_watch.late, "acoustic_late": core.acoustic.late,
                              "acoustic_outbox_drop": core.acoustic.outbox_drops,
                              "acoustic_report_superseded": core.acoustic.telemetry_superseded,
                              "acoustic_stream_repeat": core.acoustic.stream_repeats, **core.params.counters})
        for k, v in core.codec.counters.items():  # relayed frames are parsed at control steps, not in on_frame
            node.counters[f"mavlink:{k}"] = v

    node.every(1.0, counters)
    node.every(cfg.heartbeat_period_s, lambda now_ns: send(core.heartbeat_frames(now_ns / 1e9)))
    node.every(cfg.telemetry_period_s, lambda now_ns: send(core.telemetry_frames()))
    node.every(cfg.status_period_s, status)


def keep_storage(node: Node, core: AutopilotCore):
    """Take up what a previous process of this autopilot stored; write it every storage_period_s of sim
    time. Returns the writer, for the shell's other moments (storage.py)."""
    path = storage.path_for(node.id) if node.config.storage_period_s > 0 else None
    if path is None:
        return lambda: None
    runstate.take_up(node, path, storage.decode, core.restore)
    written: list[dict] = [{}]

    def write(now_ns: int | None = None) -> None:
        """From the timer (now_ns given): always, so the stored time stays recent; otherwise only if
        something besides the time changed (a frame that was only a heartbeat, say)."""
        if core.restore_pending:  # not before the stored state is taken up
            return
        stored = core.storage()
        progress = {k: v for k, v in stored.items() if k != "t_s"}
        if now_ns is not None or progress != written[0]:
            runstate.keep(node, path, lambda key: storage.encode(stored, key))
            written[0] = progress

    node.every(node.config.storage_period_s, write)
    return lambda: write()


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
