"""A navigation process killed mid-mission: restarted by the supervisor, it resumes from its checkpoint
while the clock waits for it, and the autopilot that steers by it carries on with the mission."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from coopnav import bus
from coopnav.schemas import msgs
from tests.conftest import ROOT, free_port

KILL_AT_S = 70.0  # after the old graph published a trajectory (keyframes every 60 s)


def ins_pid(port: int) -> int | None:
    """The run's INS navigation process (its command line names the run's router)."""
    for d in os.listdir("/proc"):
        try:
            argv = open(f"/proc/{d}/cmdline", "rb").read().split(b"\0")
        except (OSError, ValueError):
            continue
        if b"services.uuv_nav" in argv and b"ins" in argv and f"tcp/127.0.0.1:{port}".encode() in argv:
            return int(d)
    return None


@pytest.mark.system
def test_the_ins_killed_mid_mission_resumes_from_its_checkpoint_and_the_autopilot_stays_on_track(tmp_path):
    port, out = free_port(), tmp_path / "run"
    up = subprocess.Popen([sys.executable, "-m", "coopnav.cli", "up", "--scenario", "paper-high", "--duration", "150",
                           "--out", str(out), "--port", str(port), "--quiet"], cwd=ROOT,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed = threading.Event()
    try:
        with bus.open_session(f"tcp/127.0.0.1:{port}") as session:
            def on_status(sample):
                st = msgs.SimStatus.FromString(sample.payload.to_bytes())
                if st.header.stamp_ns >= KILL_AT_S * 1e9 and not killed.is_set():
                    pid = ins_pid(port)
                    if pid is not None:
                        os.kill(pid, signal.SIGKILL)
                        killed.set()

            sub = session.declare_subscriber("sim/status", on_status)
            stdout, stderr = up.communicate(timeout=400)
            sub.undeclare()
    finally:
        if up.poll() is None:
            up.kill()
    assert killed.is_set() and up.returncode == 0, stderr
    report = json.loads((out / "report.json").read_text())
    events = {e["event"]: e["t_s"] for e in report["supervision"] if e["node"] == "uuv_nav-ins"}
    assert set(events) == {"crash", "restart"}, report["supervision"]
    # The clock waited for the departed INS: restarted at about the sim time it died at, not some
    # 60 s later (the wall time of a restart at 20x real time).
    assert KILL_AT_S <= events["crash"] <= events["restart"] <= events["crash"] + 2.0
    log = (out / "logs" / "uuv_nav-ins.log").read_text()
    assert "resumed the filter from its checkpoint" in log
    ins = report["methods"]["ins"]
    # Aligned again at the origin, as before checkpoints, the INS was 50 m off after the restart and
    # the autopilot steered the UUV off its survey by it.
    assert ins["pose_rmse_m"] < 1.0 and ins["ate_rmse_m"] < 1.0
    assert report["distance_m"] > 140  # the UUV kept going along its mission at ~1 m/s
    tum = [float(line.split()[0]) for line in (out / "ins.tum").read_text().splitlines() if not line.startswith("#")]
    assert min(tum) < events["crash"] < max(tum)  # keyframes of both graphs, before and after the restart
    _ = stdout, time
