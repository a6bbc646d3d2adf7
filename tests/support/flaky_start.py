"""A test node that dies while starting: before it joins the bus it exits with code 3, once (a
`crash_marker` file remembers it) or every time (`always`), so its supervisor's start-up restart
policy can be watched."""

from __future__ import annotations

import os
import sys

from coopnav.config import StrictModel
from coopnav.node import Node, ServiceSpec
from coopnav.service_main import run_service


class FlakyStartConfig(StrictModel):
    crash_marker: str = ""
    always: bool = False


SPEC = ServiceSpec(name="flaky_start", side="uuv", config=FlakyStartConfig, lockstep=False, description=__doc__)


def setup(node: Node) -> None:
    cfg: FlakyStartConfig = node.config
    if cfg.always or not os.path.exists(cfg.crash_marker):
        if cfg.crash_marker:
            open(cfg.crash_marker, "w").close()
        os._exit(3)  # before node.start(): no liveliness token was ever declared


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
