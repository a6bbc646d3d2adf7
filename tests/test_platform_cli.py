"""`coopnav echo`, `coopnav topics`, `coopnav mcap info` and --help against real processes."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import pytest

from coopnav import bus
from coopnav.config import Scenario, StrictModel
from coopnav.node import Node, ServiceSpec
from coopnav.schemas import msgs
from tests.conftest import ROOT

CLOCK = ServiceSpec("sim", "sim", StrictModel, clock_source=True)


def cli(*args: str, router: str | None = None, timeout: float = 60) -> subprocess.CompletedProcess:
    extra = ["--router", router] if router else []
    return subprocess.run([sys.executable, "-m", "coopnav.cli", *args, *extra], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def publish_until(endpoint: str, stop: threading.Event) -> None:
    with bus.open_session(endpoint) as s:
        sim = Node(CLOCK, s, StrictModel(), Scenario())
        k = 0
        while not stop.is_set():
            k += 1
            sim.set_time(k * 20_000_000)
            sim.publish("uuv/sensors/depth", msgs.DepthSample(depth_m=float(k), std_m=0.2))
            sim.publish("sim/clock", msgs.Clock(sim_time_ns=k * 20_000_000))
            time.sleep(0.01)


@pytest.fixture
def publisher(router):
    stop = threading.Event()
    t = threading.Thread(target=publish_until, args=(router, stop), daemon=True)
    t.start()
    yield router
    stop.set()
    t.join(timeout=5)


def test_echo_prints_decoded_messages(publisher):
    r = cli("echo", "uuv/sensors/depth", "--count", "3", router=publisher)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 3
    assert all(ln.startswith("uuv/sensors/depth [coopnav.v1.DepthSample]") and "std_m: 0.2" in ln for ln in lines)


def test_topics_lists_live_keys_with_publishers(publisher):
    r = cli("topics", "--seconds", "1.5", router=publisher)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "uuv/sensors/depth" in out and "coopnav.v1.DepthSample" in out and "sim/clock" in out
    assert "sim" in out  # publisher column from the topic table


@pytest.mark.parametrize("cmd", [[], ["up"], ["mcap", "recover"], ["mission", "plan"], ["analyze"], ["sweep"],
                                 ["replay"], ["systemd", "generate"], ["node"], ["echo"], ["topics"]])
def test_every_command_has_help(cmd):
    r = cli(*cmd, "--help")
    assert r.returncode == 0 and "Usage" in r.stdout, (cmd, r.stderr)


def test_mcap_info_on_a_non_mcap_is_one_clear_error(tmp_path):
    bad = tmp_path / "x.mcap"
    bad.write_text("hello")
    r = cli("mcap", "info", str(bad))
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "not an MCAP" in r.stderr
