"""A lock-step test node that leaves the bus mid-run: at `pause_at_s` of sim time its whole process
stops (SIGSTOP to itself; a child shell resumes it `pause_s` of wall time later), so its zenoh session's
lease expires (as a process frozen by a debugger, or cut off from the router); or, with `crash_at_s`,
it exits with code 3 once (a `crash_marker` file remembers it), to be restarted by its supervisor."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

from pydantic import Field

from coopnav.config import StrictModel
from coopnav.node import Node, ServiceSpec
from coopnav.service_main import run_service


class PausingConfig(StrictModel):
    pause_at_s: float = Field(2.0, ge=0)
    pause_s: float = Field(5.0, gt=0)
    crash_at_s: float = -1.0  # >= 0: crash there instead of pausing
    crash_marker: str = ""


SPEC = ServiceSpec(
    name="pausing_node",
    side="uuv",
    config=PausingConfig,
    subscribes=("uuv/sensors/depth",),
    description=__doc__,
)


def setup(node: Node) -> None:
    pause_at_ns = int(node.config.pause_at_s * 1e9)
    paused = []

    def on_depth(msg) -> None:
        cfg = node.config
        if cfg.crash_at_s >= 0:
            if node.now_ns >= cfg.crash_at_s * 1e9 and not os.path.exists(cfg.crash_marker):
                open(cfg.crash_marker, "w").close()
                os._exit(3)
            return
        if node.now_ns >= pause_at_ns and not paused:
            paused.append(node.now_ns)
            node.log.info("pausing for %.1f s of wall time at %.2f s of sim time", node.config.pause_s, node.now_ns / 1e9)
            subprocess.Popen(["sh", "-c", f"sleep {node.config.pause_s}; kill -CONT {os.getpid()}"])
            os.kill(os.getpid(), signal.SIGSTOP)
            node.log.info("resumed")

    node.subscribe("uuv/sensors/depth", on_depth)


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
