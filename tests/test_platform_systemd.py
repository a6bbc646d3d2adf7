"""systemd units come from the launch manifest and pass systemd-analyze verify."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

from coopnav import DEPLOY_DIR
from coopnav.config import load_scenario
from coopnav.launch import plan
from coopnav.systemd import DEFAULT_BIN, generate, static_units


def test_checked_in_units_are_the_generated_ones():
    d = DEPLOY_DIR / "systemd"
    for name, text in static_units(DEFAULT_BIN).items():
        path = d / ("coopnav@.service.d/50-hardening.conf" if name == "hardening.conf" else name)
        assert path.read_text() == text, f"{path} is stale: regenerate it from coopnav/systemd.py"


def test_generated_units_verify(tmp_path):
    assert shutil.which("systemd-analyze"), "systemd-analyze is required (.ci/run installs the systemd package)"
    sc = load_scenario("paper-high")
    generate(sc, tmp_path)
    nodes = [p.node_id for p in plan(sc)]
    units = ["coopnav.target", "coopnav-router.service", *[f"coopnav@{n}.service" for n in nodes]]
    env = dict(os.environ, SYSTEMD_UNIT_PATH=f"{tmp_path}:")
    r = subprocess.run(["systemd-analyze", "verify", "--man=no", *units], capture_output=True, text=True, env=env,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    problems = [ln for ln in (r.stdout + r.stderr).splitlines() if str(tmp_path) in ln or "coopnav" in ln]
    assert problems == []
    # ordering from the manifest: the simulator starts after every other node
    sim_dropin = (tmp_path / "coopnav@sim.service.d" / "10-scenario.conf").read_text()
    for n in nodes:
        if n != "sim":
            assert f"coopnav@{n}.service" in sim_dropin
    assert "RestartPreventExitStatus=2\n" in sim_dropin  # a bad config (EXIT_CONFIG) is not restarted


def test_verify_catches_a_broken_unit(tmp_path):
    generate(load_scenario("paper-high"), tmp_path, bin_path="/nonexistent/coopnav")
    env = dict(os.environ, SYSTEMD_UNIT_PATH=f"{tmp_path}:")
    r = subprocess.run(["systemd-analyze", "verify", "--man=no", "coopnav@sim.service"], capture_output=True, text=True,
                       env=env, cwd=tmp_path)
    assert r.returncode != 0 and "not executable" in r.stderr


def test_node_command_execs_the_manifest_command_line(tmp_path):
    """`coopnav node X` (what systemd runs) fails cleanly for an unknown node."""
    r = subprocess.run([sys.executable, "-m", "coopnav.cli", "node", "nope", "--scenario", "paper-high"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "no enabled node 'nope'" in r.stderr


def test_the_simulator_waits_for_every_other_node_under_systemd_as_under_up():
    """`coopnav node sim` gets the same start gate as `coopnav up`: every other enabled node."""
    import json

    from coopnav.launch import start_gate_sets

    sc = load_scenario("paper-high")
    sc.nodes["uuv_nav-terrain"].enabled = False
    plans = plan(sc)
    (wait_for,) = start_gate_sets(plans, "sim")
    others = json.loads(wait_for.removeprefix("wait_for="))
    assert sorted(others) == sorted(p.node_id for p in plans if p.node_id != "sim")
    assert "uuv_nav-terrain" not in others and "uuv_autopilot" in others
    assert start_gate_sets(plans, "uuv_autopilot") == []


def test_background_nodes_get_the_idle_cpu_class_under_systemd_and_under_up(tmp_path):
    """cpu_class = "background" (the recorder, the estimators nobody steers by, the gateway):
    CPUSchedulingPolicy=idle in the node's drop-in; `coopnav up` gives the child SCHED_IDLE
    before it starts threads, so the threads it starts later have it too."""
    import time

    from coopnav.cpu_class import set_background

    sc = load_scenario("paper-high")
    generate(sc, tmp_path)
    background = {n for n, launch in sc.nodes.items() if launch.cpu_class == "background"}
    assert background == {"recorder", "uuv_nav-terrain", "uuv_nav-coop", "mavlink_gateway", "foxglove_bridge"}
    for p in plan(sc):
        dropin = (tmp_path / f"coopnav@{p.node_id}.service.d" / "10-scenario.conf").read_text()
        assert ("CPUSchedulingPolicy=idle" in dropin) == (p.node_id in background), p.node_id
        stop_ms = 30_000 if p.node_id == "recorder" else 5_000  # the recorder writes its file's end
        assert f"TimeoutStopSec={stop_ms}ms" in dropin, p.node_id
    code = (
        "import os, threading, time; time.sleep(0.5); out = []; "
        "t = threading.Thread(target=lambda: out.append(os.sched_getscheduler(0))); t.start(); t.join(); "
        "print(os.sched_getscheduler(0), out[0])"
    )
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    assert set_background(child.pid)
    assert time.monotonic() - t0 < 0.4  # before the child's thread exists
    main_policy, thread_policy = map(int, child.communicate(timeout=10)[0].split())
    assert main_policy == thread_policy == os.SCHED_IDLE


def test_a_background_child_is_put_back_in_the_normal_class_to_stop(tmp_path):
    """At the stop every thread of a background child leaves SCHED_IDLE (so the recorder gets the CPU
    to write its file's end), where the OS lets us: as root, or with a permissive RLIMIT_NICE."""
    import resource

    from coopnav.cpu_class import set_background, set_normal

    code = (
        "import os, sys, threading, time; ev = threading.Event(); "
        "t = threading.Thread(target=ev.wait, daemon=True); t.start(); print(t.native_id, flush=True); "
        "sys.stdin.readline()"
    )
    child = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert set_background(child.pid)
        tid = int(child.stdout.readline())
        assert os.sched_getscheduler(tid) == os.SCHED_IDLE
        set_normal(child.pid)  # never raises
        allowed = os.geteuid() == 0 or resource.getrlimit(resource.RLIMIT_NICE)[0] >= 20
        expected = os.SCHED_OTHER if allowed else os.SCHED_IDLE
        assert os.sched_getscheduler(child.pid) == os.sched_getscheduler(tid) == expected
    finally:
        child.stdin.close()
        child.wait(timeout=10)
