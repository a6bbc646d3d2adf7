"""Scripted operator: a ground station whose commands to the UUV follow a script on sim time.

Each command (config `commands`: at_s, command) goes as a signed COMMAND_LONG (an upload: the mission protocol;
through the USV, whose relay stores it for the UUV, also its verdict awaited) by `path`: "radio" straight
to the UUV (uuv/mavlink/in/operator; its answer on uuv/mavlink/out), or "acoustic" to the USV
(usv/mavlink/in/operator), whose modem relays it down the acoustic link and the COMMAND_ACK back up
(usv/mavlink/relayed): what operating a submerged UUV takes; or, with confirm_by_status, the UUV's own
status packet heard by the USV's modem (usv/link/rx) showing the mode asked for. The USV's commands (station, follow) go by radio
(usv/mavlink/in/operator; answers on usv/mavlink/out). Every send, answer and give-up is published on
sys/operator/commands (OperatorCommand), so a recording tells how long each command took to be answered.
A lock-step node: the simulator does not run past the script's times without it. A process started (or
restarted) mid-run skips the commands due more than 1 s before its first clock tick.
"""

from __future__ import annotations

import sys

from coopnav import mavlink, uuv_status
from coopnav.geoframe import geo_frame
from coopnav.node import Node, ServiceSpec
from coopnav.schemas import msgs
from coopnav.service_main import run_service

from .config import OperatorConfig
from .core import Event, OperatorCore

SEND_KEYS = {"radio": "uuv/mavlink/in/operator", "acoustic": "usv/mavlink/in/operator"}  # the UUV's commands
ANSWER_KEYS = {"radio": "uuv/mavlink/out", "acoustic": "usv/mavlink/relayed"}
USV_SEND_KEY, USV_ANSWER_KEY = "usv/mavlink/in/operator", "usv/mavlink/out"
START_SLACK_NS = 1_000_000_000  # commands due this little before the first clock tick still go (a first start)
SPEC = ServiceSpec(
    name="gcs_operator",
    side="gcs",  # a ground station: it talks to both vehicles' keys, routing by path, never data between them
    config=OperatorConfig,
    publishes=(*SEND_KEYS.values(), "sys/operator/commands"),
    subscribes=(*ANSWER_KEYS.values(), USV_ANSWER_KEY, "usv/link/rx"),
    description=__doc__,
)


def setup(node: Node) -> OperatorCore:
    cfg: OperatorConfig = node.config
    core = OperatorCore(cfg, mavlink.load_key(cfg.signing_key), geo_frame(node.scenario.scenario))
    send_keys = {"uuv": SEND_KEYS[cfg.path], "usv": USV_SEND_KEY}
    vehicles = {c.vehicle for c in cfg.commands}
    for v in vehicles:
        node.declare(send_keys[v])

    def report(events: list[Event]) -> None:
        for e in events:
            path = cfg.path if e.vehicle == "uuv" else "radio"
            m = msgs.OperatorCommand(index=e.index, command=e.command, vehicle=e.vehicle, path=path, event=e.event,
                                     tries=e.tries, due_ns=e.due_ns, acked_ns=e.acked_ns, result=e.result,
                                     result_name=e.result_name)  # fmt: skip
            m.header.stamp_ns = e.stamp_ns
            node.publish("sys/operator/commands", m)
            if e.event == "gave_up":
                node.log.warning("%s: no COMMAND_ACK after %d sends: given up", e.command, e.tries)
                node.count("gave_up")
            elif e.event == "confirmed":
                node.log.info("%s confirmed by the UUV's status at %.2f s (%d sends)", e.command, e.acked_ns / 1e9,
                              e.tries)  # fmt: skip
            elif e.event in ("delivered", "undelivered"):
                node.log.info("%s: %s (%.2f s)", e.command, e.result_name, e.acked_ns / 1e9)
            elif e.event == "acked":
                node.log.info("%s answered %s at %.2f s (%d sends)", e.command, e.result_name, e.acked_ns / 1e9,
                              e.tries)  # fmt: skip

    started = [False]

    def on_clock(now_ns: int) -> None:
        if not started[0]:  # a restart mid-run: what was due before is the previous process's
            started[0] = True
            skipped = core.start_at(now_ns - START_SLACK_NS)
            if skipped:
                node.log.warning("started at %.1f s: commands %s were due before, not sent", now_ns / 1e9, skipped)
                node.count("skipped_at_start", len(skipped))
        while True:  # a give-up frees the next command at once
            data, events, stamp_ns = core.step(now_ns)
            report(events)
            if data:
                frame = msgs.MavlinkFrame(data=data, source="operator")
                frame.header.stamp_ns = stamp_ns  # the scheduled time: what the relay hands over after
                node.publish(send_keys[events[-1].vehicle], frame)
                node.count("sent")
            if not events:
                return

    def on_answer(m) -> None:
        stamp_ns = m.header.stamp_ns or node.now_ns
        events, data = core.on_frames(m.data, stamp_ns)
        report(events)
        if data:  # an upload's next item, at the answer's time
            frame = msgs.MavlinkFrame(data=data, source="operator")
            frame.header.stamp_ns = stamp_ns
            node.publish(send_keys["uuv"], frame)
            node.count("sent")
        for k, v in core.codec.counters.items():
            node.counters[f"mavlink:{k}"] = v

    if "uuv" in vehicles:
        node.subscribe(ANSWER_KEYS[cfg.path], on_answer)
    if "usv" in vehicles:
        node.subscribe(USV_ANSWER_KEY, on_answer)

    def on_status(m) -> None:  # the UUV's status packets the USV's modem heard
        status = uuv_status.of_packet(m, lambda: node.count("uuv_status_malformed"))
        if status is not None:
            core.on_uuv_status(status, m.header.stamp_ns)  # decided at a later clock tick (core.step)

    if cfg.confirm_by_status and "uuv" in vehicles:
        node.subscribe("usv/link/rx", on_status)
    node.on_clock(on_clock)
    node.log.info("%d commands (the UUV's by %s)", len(cfg.commands), cfg.path)
    return core


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
