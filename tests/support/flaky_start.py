"""A test node that dies while starting: before it joins the bus it exits with code 3 (or `exit_code`,
after printing `last_words`), once (a `crash_marker` file remembers it) or every time (`always`), so its
supervisor's start-up restart policy can be watched."""

from __future__ import annotations

import os
import sys

from coopnav.config import StrictModel
from coopnav.node import Node, ServiceSpec
from coopnav.service_main import run_service


class FlakyStartConfig(StrictModel):
    crash_marker: str = ""
    always: bool = False
    exit_code: int = 3
    last_words: str = ""


SPEC = ServiceSpec(name="flaky_start", side="uuv", config=FlakyStartConfig, lockstep=False, description=__doc__)


def setup(node: Node) -> None:
    cfg: FlakyStartConfig = node.config
    if cfg.always or not os.path.exists(cfg.crash_marker):
        if cfg.crash_marker:
            open(cfg.crash_marker, "w").close()
        if cfg.last_words:
            print(cfg.last_words, file=sys.stderr, flush=True)
        os._exit(cfg.exit_code)  # before node.start(): no liveliness token was ever declared


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
