"""SIGTERM to every service: exit code 0 within 2 s (no unclosed-session hang)."""

from __future__ import annotations

import time

from tests.conftest import spawn, stop, wait_alive

# node id -> command line (each service as its own process, paper scenario config)
NODES = {
    "recorder": ["-m", "services.recorder"],
    "acoustic_link": ["-m", "services.acoustic_link"],
    "usv_usbl": ["-m", "services.usv_usbl"],
    "uuv_nav-coop": ["-m", "services.uuv_nav", "--instance", "coop"],
    "uuv_autopilot": ["-m", "services.uuv_autopilot"],
    "usv_follower": ["-m", "services.usv_follower"],
    "mavlink_gateway": ["-m", "services.mavlink_gateway"],
    "sim": ["-m", "services.sim"],
}


def test_every_service_exits_zero_within_two_seconds_of_sigterm(router, tmp_path):
    procs = {}
    for node, args in NODES.items():
        extra = ["--set", f"path={tmp_path / 'run.mcap'}"] if node == "recorder" else []
        procs[node] = spawn([*args, "--scenario", "paper-low", "--router", router, *extra], router,
                            tmp_path / f"{node}.log")
    alive = wait_alive(router, set(NODES), timeout=90)
    missing = set(NODES) - alive
    assert not missing, {n: (tmp_path / f"{n}.log").read_text()[-2000:] for n in missing}
    time.sleep(0.5)
    results = {node: stop(p) for node, p in procs.items()}
    slow_or_failed = {n: r for n, r in results.items() if r[0] != 0 or r[1] > 2.0}
    assert slow_or_failed == {}, {n: (tmp_path / f"{n}.log").read_text()[-1500:] for n in slow_or_failed}
