"""A run's zenoh router, kept up by the supervisor. The router is the bus: when it dies every node is cut
off, and the clock waits for them all (sim.lockstep_departed_wait_s). It is started again on the same port:
zenoh clients reconnect to it by themselves, declaring their subscriptions and liveliness tokens again."""

from __future__ import annotations

import logging
import subprocess
import sys
from pathlib import Path

from coopnav.run_processes import RunFailed, check_port_free, spawn

log = logging.getLogger("supervisor")  # the supervisor's log lines
ROUTER_RESTART_BURST, ROUTER_RESTART_WINDOW_S = 5, 60.0  # more restarts than this within the window: the run fails


class Router:
    def __init__(self, port: int, log_path: Path):
        self.port = port
        self.endpoint = f"tcp/127.0.0.1:{port}"
        self.log_path = log_path
        self.proc: subprocess.Popen | None = None
        self._restarts: list[float] = []  # monotonic times it was started again
        self.events: list[tuple] = []  # its crash and restart, published once the bus is back
        self.restart_ns = 0  # the sim time (the supervisor's view) when it was last restarted

    def start(self, env: dict[str, str]) -> None:
        check_port_free(self.port)
        argv = [sys.executable, "-m", "services.router", "--listen", self.endpoint]
        self.proc = spawn(argv, self.log_path, env)

    def restart(self, code: int, now: float, sim_ns: int, env: dict[str, str]) -> None:
        """Start it again after it exited with `code`, its crash and restart held in `events`; RunFailed if
        it keeps failing."""
        log.warning("router exited with code %s: starting it again on port %d", code, self.port)
        self._restarts = [t for t in self._restarts if now - t < ROUTER_RESTART_WINDOW_S] + [now]
        if len(self._restarts) > ROUTER_RESTART_BURST:
            raise RunFailed(f"router keeps failing (exit {code}); gave up after {ROUTER_RESTART_BURST} restarts "
                            "(see logs/router.log)")  # fmt: skip
        self.start(env)
        self.events += [("router", "crash", code), ("router", "restart", 0, self.proc.pid)]
        self.restart_ns = sim_ns
