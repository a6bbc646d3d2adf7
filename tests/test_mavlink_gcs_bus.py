"""The ground-station client over a real router + uuv_autopilot process, before any sim clock runs."""

import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from coopnav import bus, mavlink
from coopnav import mission as M
from coopnav.gcs import GcsClient, GcsError, upload_and_start
from coopnav.geoframe import TangentPlane
from coopnav.survey import MissionSpec, plan_lawnmower
from tests.test_gateway import free_port

ROOT = Path(__file__).resolve().parents[1]
GEO = TangentPlane((37.5, 129.5))


@pytest.fixture(scope="module")
def stack():
    router = f"tcp/127.0.0.1:{free_port()}"
    env = {**os.environ, "COOPNAV_ROUTER": router, "PYTHONPATH": str(ROOT)}
    procs = [subprocess.Popen([sys.executable, "-m", "services.router", "--listen", router], cwd=ROOT, env=env)]
    time.sleep(0.4)
    for service in ("services.uuv_autopilot", "services.usv_follower"):
        procs.append(subprocess.Popen([sys.executable, "-m", service, "--scenario", "paper-high"],
                                      cwd=ROOT, env=env, stderr=subprocess.DEVNULL))  # fmt: skip
    yield router, env
    for p in reversed(procs):
        p.send_signal(signal.SIGTERM)
    # exit codes only: the 2 s shutdown bound is tests/test_platform_shutdown.py's (this runs under load)
    assert [p.wait(timeout=30) for p in procs] == [0, 0, 0]


def items():
    return plan_lawnmower(MissionSpec(area_north_m=(50, 150), area_east_m=(50, 100)), GEO).items


def test_upload_and_start_then_status(stack):
    router, _ = stack
    with bus.open_session(router) as session:
        upload_and_start(session, "uuv", items(), "default", timeout_s=20)
        with GcsClient(session, "uuv") as gcs:
            s = gcs.status(timeout_s=5)
            assert s["armed"] and s["custom_mode"] == 1 and s["mission_total"] == len(items())
            assert s["mav_type"] == mavlink.mavlink2.MAV_TYPE_SUBMARINE
            back = gcs.download()
            assert [(i.command, i.frame, i.z) for i in back] == [(i.command, i.frame, i.z) for i in items()]


def test_refused_mission_raises_a_clear_error(stack):
    router, _ = stack
    bad = list(items())
    bad[3] = replace(bad[3], z=math.nan)
    with bus.open_session(router) as session, GcsClient(session, "uuv") as gcs:
        gcs.upload(items(), timeout_s=20)  # its own good mission: under xdist the module's tests may run apart
        with pytest.raises(GcsError, match="MAV_MISSION_INVALID_PARAM7 after 4 items"):
            gcs.upload(bad, timeout_s=10)
        assert gcs.status(timeout_s=5)["mission_total"] == len(items())  # previous mission kept


def test_wrong_key_gets_no_answer(stack):
    router, _ = stack
    with bus.open_session(router) as session, GcsClient(session, "uuv", key=bytes(32)) as gcs:
        with pytest.raises(GcsError, match="no answer"):
            gcs.command(mavlink.mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, timeout_s=1.5)


def test_cli_upload_status_and_bad_file(stack, tmp_path):
    router, env = stack
    cli = [sys.executable, "-m", "coopnav.cli_mission"]
    good = M.write_wpl(tmp_path / "m.waypoints", items())
    r = subprocess.run([*cli, "upload", str(good), "--router", router], env=env, capture_output=True, text=True)
    assert r.returncode == 0 and "accepted" in r.stdout, r.stderr
    r = subprocess.run([*cli, "status", "--router", router], env=env, capture_output=True, text=True)
    assert r.returncode == 0 and "uuv (sysid 1)" in r.stdout, r.stderr
    bad = tmp_path / "bad.waypoints"
    bad.write_text(good.read_text().replace("\t16\t", "\tsixteen\t", 1))
    r = subprocess.run([*cli, "upload", str(bad), "--router", router], env=env, capture_output=True, text=True)
    assert r.returncode == 2  # bad input, as in every coopnav command
    assert r.stderr.strip() == f"error: {bad}:3: index, current, frame, command and autocontinue must be integers"
    refused = list(items())
    refused[3] = replace(refused[3], z=math.nan)  # a well-formed file the vehicle refuses: exit 1
    M.write_wpl(tmp_path / "refused.waypoints", refused)
    r = subprocess.run([*cli, "upload", str(tmp_path / "refused.waypoints"), "--router", router], env=env,
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 1 and "MAV_MISSION_INVALID_PARAM7" in r.stderr, r.stderr


def test_cli_moves_the_usvs_station_and_sends_it_following(stack):
    router, env = stack
    cli = [sys.executable, "-m", "coopnav.cli_mission", "station"]
    r = subprocess.run([*cli, "260", "-155", "--router", router], env=env, capture_output=True, text=True)
    lat, lon = GEO.to_geodetic(260.0, -155.0)
    assert r.returncode == 0 and f"({lat:.7f}, {lon:.7f})" in r.stdout, r.stderr
    r = subprocess.run([*cli, "--follow", "--router", router], env=env, capture_output=True, text=True)
    assert r.returncode == 0 and "following the UUV" in r.stdout, r.stderr
    r = subprocess.run([*cli, "260", "--router", router], env=env, capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip() == "error: give NORTH and EAST (map, m), or --follow"
    with bus.open_session(router) as session, GcsClient(session, "usv") as gcs:
        with pytest.raises(GcsError, match="reposition refused"):
            gcs.reposition(95.0, 129.5)  # no such latitude


def test_cli_lists_reads_and_sets_the_uuvs_parameters_and_the_config_it_runs_with_is_published_again(stack):
    import json

    from coopnav import schemas
    from services.uuv_autopilot.params import PARAMS

    router, env = stack

    def run(*args):
        return subprocess.run([sys.executable, "-m", "coopnav.cli_mission", "param", *args, "--router", router],
                              env=env, capture_output=True, text=True)  # fmt: skip

    r = run()
    assert r.returncode == 0 and [line.split() for line in r.stdout.splitlines()][:2] == [["CRUISE_SPEED", "1"],
                                                                                          ["WP_RADIUS", "5"]], r.stderr
    assert len(r.stdout.splitlines()) == len(PARAMS)
    configs = []
    with bus.open_session(router) as session:
        sub = session.declare_subscriber("sys/config/uuv_autopilot", lambda s: configs.append(
            schemas.decode("coopnav.v1.NodeConfig", s.payload.to_bytes())))  # fmt: skip
        time.sleep(0.3)
        r = run("HDG_P", "3")
        assert r.returncode == 0 and r.stdout.strip() == "uuv: HDG_P 3 (was 2.5)", r.stderr
        deadline = time.monotonic() + 10
        while not configs and time.monotonic() < deadline:
            time.sleep(0.05)
        sub.undeclare()
    (changed,) = configs  # published again when it changed (the start's went before we listened)
    assert json.loads(changed.config_json)["heading"]["kp"] == 3.0 and changed.header.stamp_ns > 1
    assert run("HDG_P").stdout.strip() == "HDG_P 3"
    r = run("WP_RADIUS", "-1")
    assert r.returncode == 1 and r.stderr.strip() == "error: uuv: WP_RADIUS -1: should be greater than 0"
    r = run("WPNAV_SPEED", "2")
    assert r.returncode == 1 and r.stderr.strip() == "error: uuv: no parameter WPNAV_SPEED"
    assert run("HDG_P", "2.5").returncode == 0  # as it was, for the module's other tests
    assert run("FOLLOW_DIST", "--vehicle", "usv").stdout.strip() == "FOLLOW_DIST 15"  # the USV's, the same way


def test_cli_asks_for_the_uuvs_mode_by_name(stack):
    router, env = stack
    cli = [sys.executable, "-m", "coopnav.cli_mission", "mode"]
    r = subprocess.run([*cli, "return", "--router", router], env=env, capture_output=True, text=True)
    assert r.returncode == 1 and r.stderr.strip() == "error: uuv: mode return refused (MAV_RESULT_DENIED)"  # no estimate
    r = subprocess.run([*cli, "dive", "--router", router], env=env, capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip() == "error: mode 'dive': expected one of mission, hold, abort, return"


def test_cli_turns_the_uuvs_reports_up_the_modem_off_and_on(stack):
    router, env = stack
    cli = [sys.executable, "-m", "coopnav.cli_mission", "reports"]
    for state in ("off", "on"):  # by radio here (the stack has no modem): the same command the modem carries
        r = subprocess.run([*cli, state, "--via", "radio", "--router", router], env=env, capture_output=True, text=True)
        assert r.returncode == 0 and r.stdout.strip() == f"uuv: reports up the modem {state}", r.stderr
    r = subprocess.run([*cli, "maybe", "--router", router], env=env, capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip() == "error: reports 'maybe': expected on or off"


def test_cli_moves_the_uuvs_home_and_a_return_without_an_estimate_is_refused(stack):
    router, env = stack
    cli = [sys.executable, "-m", "coopnav.cli_mission"]
    r = subprocess.run([*cli, "home", "--router", router, "12.5", "-30"], env=env, capture_output=True, text=True)
    lat, lon = GEO.to_geodetic(12.5, -30.0)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"uuv: home at north 12.50 m, east -30.00 m ({lat:.7f}, {lon:.7f})"
    r = subprocess.run([*cli, "home", "--here", "--router", router], env=env, capture_output=True, text=True)
    assert r.returncode == 1 and "set home refused (MAV_RESULT_DENIED)" in r.stderr  # no estimate yet: no "here"
    r = subprocess.run([*cli, "home", "1", "--here", "--router", router], env=env, capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip() == "error: give NORTH and EAST (map, m), or --here"
    r = subprocess.run([*cli, "return", "--router", router], env=env, capture_output=True, text=True)
    assert r.returncode == 1 and "return to launch refused (MAV_RESULT_DENIED)" in r.stderr
    with bus.open_session(router) as session, GcsClient(session, "uuv") as gcs:
        got = gcs.request(mavlink.mavlink2.MAVLINK_MSG_ID_HOME_POSITION)
        assert (round(got.x, 2), round(got.y, 2), got.z) == (12.5, -30.0, 0.0)


def test_cli_uploads_and_clears_the_uuvs_rally_points(stack):
    router, env = stack
    cli = [sys.executable, "-m", "coopnav.cli_mission", "rally", "--router", router]
    with bus.open_session(router) as session, GcsClient(session, "uuv") as gcs:
        gcs.upload(items(), timeout_s=20)
    r = subprocess.run([*cli, "-120,-40", "60.5,10"], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "uuv: 2 rally points; 0: north -120 m, east -40 m; 1: north 60.5 m, east 10 m"
    with bus.open_session(router) as session, GcsClient(session, "uuv") as gcs:
        got = gcs.download(mission_type=M.RALLY_TYPE)
        assert [i.command for i in got] == [mavlink.mavlink2.MAV_CMD_NAV_RALLY_POINT] * 2
        assert [GEO.to_ned(i.x, i.y) for i in got] == [pytest.approx((-120.0, -40.0), abs=0.02),
                                                       pytest.approx((60.5, 10.0), abs=0.02)]  # fmt: skip
        assert len(gcs.download()) == len(items())  # the mission's own list is untouched
    r = subprocess.run([*cli, "--", "120;-40"], env=env, capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip() == "error: rally point '120;-40': expected NORTH,EAST in metres"
    r = subprocess.run([*cli, "--rally-point", "1,2"], env=env, capture_output=True, text=True)  # not an option
    assert r.returncode == 2 and r.stderr.strip() == "error: rally point '--rally-point': expected NORTH,EAST in metres"
    r = subprocess.run([*cli, "--clear"], env=env, capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "uuv: 0 rally points", r.stderr
    with bus.open_session(router) as session, GcsClient(session, "uuv") as gcs:
        assert gcs.download(mission_type=M.RALLY_TYPE) == []


def test_a_restarted_follower_takes_up_the_station_a_ground_station_sent(stack, tmp_path):
    """With a run directory the follower keeps the ground station's orders (services/usv_follower/storage.py)."""
    import json

    from coopnav.topics import node_id

    router, env = stack
    env = {**env, "COOPNAV_RUN_DIR": str(tmp_path)}
    follower = [sys.executable, "-m", "services.usv_follower", "--scenario", "paper-high", "--instance", "kept",
                "--set", "sysid=3"]  # fmt: skip
    state = tmp_path / "state" / f"{node_id('usv_follower', 'kept')}.json"
    log = tmp_path / "second.log"
    first = subprocess.Popen(follower, cwd=ROOT, env=env, stderr=subprocess.DEVNULL)
    try:
        with bus.open_session(router) as session, GcsClient(session, "usv") as gcs:
            gcs.target = 3  # this follower, not the stack's
            gcs.reposition(*GEO.to_geodetic(210.0, 120.0))
            gcs.command_ok(mavlink.mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, what="disarm")
        kept = json.loads(state.read_text())
        assert kept["station"] == pytest.approx([210.0, 120.0], abs=0.02) and kept["armed"] is False
        assert kept["run_key"] == "paper-high/seed 7"
    finally:
        first.send_signal(signal.SIGTERM)
        assert first.wait(timeout=30) == 0
    with open(log, "w") as err:
        second = subprocess.Popen(follower, cwd=ROOT, env=env, stderr=err)
        try:
            deadline = time.monotonic() + 30
            while "taking it up" not in log.read_text() and time.monotonic() < deadline:
                time.sleep(0.1)
        finally:
            second.send_signal(signal.SIGTERM)
            assert second.wait(timeout=30) == 0
    assert f"state kept by a previous process found ({state})" in log.read_text()
