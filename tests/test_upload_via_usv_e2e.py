"""Re-tasking the submerged UUV through the USV's modem, as a person at a ground station would: `coopnav up` of
the short mission (the `typical` link, the UUV's radio working only near the surface) paced at 4x real time, and
while the UUV is under water `coopnav mission upload --via usv` of a new one-waypoint mission (the USV's relay takes
it at once and hands it on to the UUV; the command waits for the UUV's verdict) and `coopnav mission start --via
usv`: the UUV drives to the new waypoint and the run ends on that mission's completion. The relay's process is
killed the moment it has said "stored": its successor takes the upload up from its storage and hands it on."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np

from coopnav import bus, mavlink, schemas
from coopnav import mission as M
from coopnav.config import load_scenario
from coopnav.geoframe import geo_frame
from coopnav.mavlink import MavlinkCodec
from coopnav.mission_upload import RELAY_STORED
from coopnav.recording import iter_records
from coopnav.truth import truth_samples
from tests.conftest import ROOT, free_port
from tests.test_mission_end_e2e import short_mission_scenario
from tests.test_operator_e2e import last_counters

sys.path.insert(0, str(ROOT / "tools"))
import kill_run  # noqa: E402 - tools/kill_run.py

NEW_WAYPOINT = (70.0, 10.0)  # map north, east, m: off the short mission's track (0, 0) -> (40, 40) -> (90, 40)
UPLOAD_AT_S = 30.0  # sim time: the UUV is on its way, under water


def sim_time_reaches(router: str, t_s: float, timeout_s: float) -> bool:
    reached = threading.Event()

    def on_clock(sample):
        if schemas.decode("coopnav.v1.Clock", sample.payload.to_bytes()).sim_time_ns >= t_s * 1e9:
            reached.set()

    with bus.open_session(router) as session:
        sub = session.declare_subscriber("sim/clock", on_clock)
        ok = reached.wait(timeout_s)
        sub.undeclare()
    return ok


def kill_on_stored(router: str, port: int, killed: list, stop: threading.Event) -> None:
    """SIGKILL the relay (usv_usbl) when its "stored" STATUSTEXT goes up to the ground station."""
    key, seen = mavlink.load_key(mavlink.DEFAULT_KEY), threading.Event()

    def on_relayed(sample):
        frame = schemas.decode("coopnav.v1.MavlinkFrame", sample.payload.to_bytes())
        if any(m.get_type() == "STATUSTEXT" and m.text.startswith(RELAY_STORED)
               for m in MavlinkCodec(0, 0, key).parse(frame.data)):  # fmt: skip
            seen.set()

    with bus.open_session(router) as session:
        sub = session.declare_subscriber("usv/mavlink/relayed", on_relayed)
        while not stop.is_set():
            if seen.wait(0.05):
                pid = kill_run.pid_of(port, "usv_usbl")
                if pid is not None:
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                break
        sub.undeclare()


def mission_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "coopnav.cli", "mission", *args], capture_output=True, text=True,
                          timeout=180, cwd=ROOT)  # fmt: skip


def test_a_new_mission_reaches_the_submerged_uuv_through_the_usv_and_it_drives_there(tmp_path):
    scenario_path = short_mission_scenario(tmp_path)
    scenario = load_scenario(str(scenario_path))
    geo = geo_frame(scenario.scenario)
    lat, lon = geo.to_geodetic(*NEW_WAYPOINT)
    mission = M.write_wpl(tmp_path / "new.waypoints", [M.waypoint(0, lat, lon, 20.0, radius_m=3.0)])
    port = free_port()
    router = f"tcp/127.0.0.1:{port}"
    out = tmp_path / "run"
    killed, stop, killer = [], threading.Event(), threading.Thread()
    up = subprocess.Popen([sys.executable, "-m", "coopnav.cli", "up", "--scenario", str(scenario_path), "--out",
                           str(out), "--port", str(port), "--quiet", "--no-analyze", "--speed", "4",
                           "--set", "scenario.link_profile=typical", "--set", "uuv_autopilot.radio_max_depth_m=0.5"],
                          cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert sim_time_reaches(router, UPLOAD_AT_S, timeout_s=120), "the run did not reach the upload time"
        killer = threading.Thread(target=kill_on_stored, args=(router, port, killed, stop))
        killer.start()
        time.sleep(0.5)  # its subscription up
        uploaded = mission_cli("upload", str(mission), "--via", "usv", "--router", router, "--delivery-timeout", "90")
        assert uploaded.returncode == 0, uploaded.stderr
        said = uploaded.stdout.strip()
        print(said)
        assert said.startswith("uuv: mission of 1 items stored at the USV; UUV took the mission: 1 items, "), said
        started = mission_cli("start", "--via", "usv", "--router", router, "--timeout", "90")
        assert started.returncode == 0, started.stderr
        stdout, stderr = up.communicate(timeout=300)
    finally:
        stop.set()
        killer.join()
        if up.poll() is None:  # a failure: the supervisor stops its processes on SIGTERM (a SIGKILL would orphan them)
            up.terminate()
            try:
                up.wait(timeout=60)
            except subprocess.TimeoutExpired:
                up.kill()
                up.wait()
    assert up.returncode == 0, stderr[-3000:] + stdout[-2000:]
    mcap = str(out / "run.mcap")
    assert killed, "the relay was not killed"
    log = (out / "logs" / "usv_usbl.log").read_text()
    assert "the stored upload of 1 items goes to the UUV again" in log, log[-2000:]
    relay = last_counters(mcap, "usv_usbl")  # its second process's: it delivered what the first had stored
    assert (relay.get("relay:upload_stored", 0), relay.get("relay:upload_delivered")) == (0, 1), relay
    # through the modem: the count, the item, the arm and the start (each resent only after 10 s of wall)
    assert last_counters(mcap, "uuv_autopilot").get("acoustic:frames", 0) >= 4
    statuses = [m.decode() for m in iter_records(mcap, {"uuv/autopilot/status"})]
    assert statuses[-1].mission_complete
    ends = [truth_samples(m.decode()) for m in iter_records(mcap, {"sim/truth/uuv"})][-1]
    assert np.hypot(*(ends.position[-1][:2] - np.array(NEW_WAYPOINT))) < 10.0  # done at the new waypoint
