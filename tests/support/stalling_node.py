"""A lock-step test node that stops making progress: from `stall_at_s` of sim time on, its handler waits
for the stop signal, so it never reports later progress (a node whose input route was lost looks the same
to the lock-step)."""

from __future__ import annotations

import sys

from pydantic import Field

from coopnav.config import StrictModel
from coopnav.node import Node, ServiceSpec
from coopnav.service_main import run_service


class StallingConfig(StrictModel):
    stall_at_s: float = Field(2.0, ge=0)


SPEC = ServiceSpec(
    name="stalling_node",
    side="uuv",
    config=StallingConfig,
    subscribes=("uuv/sensors/depth",),
    description=__doc__,
)


def setup(node: Node) -> None:
    stall_at_ns = int(node.config.stall_at_s * 1e9)

    def on_depth(msg) -> None:
        if node.now_ns >= stall_at_ns:
            node.log.info("stalling at %.2f s of sim time", node.now_ns / 1e9)
            node.stop_event.wait()

    node.subscribe("uuv/sensors/depth", on_depth)


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
