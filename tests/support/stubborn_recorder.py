"""The real recorder, except that it ignores SIGTERM once set up: it never writes its file's end,
like a recorder stuck at shutdown, so the launcher has to kill it (tests/test_platform_up.py).
With $STUBBORN_RECORDER_CRASH_AT_S it instead crashes (exit 3) at that sim time."""

from __future__ import annotations

import os
import signal
import sys

from coopnav.node import Node
from coopnav.service_main import run_service
from services.recorder.__main__ import SPEC
from services.recorder.__main__ import setup as recorder_setup


def setup(node: Node) -> None:
    recorder_setup(node)
    crash_at = os.environ.get("STUBBORN_RECORDER_CRASH_AT_S")
    if crash_at:
        node.after(float(crash_at), lambda now_ns: os._exit(3))
    else:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
