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


# tgkill(2): a signal to one thread of a process (os.kill lets the kernel choose the thread)
SYS_TGKILL = {"x86_64": 234, "aarch64": 131}


def test_a_router_stops_on_a_sigterm_that_one_of_zenohs_threads_received(tmp_path):
    """The kernel may hand a process's SIGTERM to any thread that does not block it; Python runs the handler
    in the main thread only, which must still wake for it and stop."""
    import ctypes
    import os
    import signal

    from coopnav import bus
    from coopnav.bus import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = spawn(["-m", "services.router", "--listen", endpoint], endpoint, tmp_path / "router.log")
    try:
        with bus.open_session(endpoint) as s:  # it listens: its threads are up
            s.close()
        others = [int(t) for t in os.listdir(f"/proc/{proc.pid}/task") if int(t) != proc.pid]
        assert others  # zenoh's runtime threads
        libc = ctypes.CDLL(None, use_errno=True)
        assert libc.syscall(SYS_TGKILL[os.uname().machine], proc.pid, others[-1], signal.SIGTERM) == 0
        assert proc.wait(timeout=5) == 0, (tmp_path / "router.log").read_text()
    finally:
        stop(proc)
