"""The ground-station client through the USV's modem (GcsClient via_usv, `coopnav mission ... --via usv`): its
frames for the UUV go to the USV and the UUV's answers come from usv/mavlink/relayed, over a real router with
a peer standing in for the relay."""

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from coopnav import bus, mavlink, schemas
from coopnav.gcs import GcsClient, GcsError
from coopnav.mavlink import COMP_AUTOPILOT, LINK_ACOUSTIC, SYSID_UUV, MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2
from tests.conftest import ROOT
from tests.test_gateway import free_port

FRAME = "coopnav.v1.MavlinkFrame"


@pytest.fixture(scope="module")
def router():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "services.router", "--listen", endpoint], cwd=ROOT, env=env)
    time.sleep(0.4)
    yield endpoint
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 0


def test_a_command_via_the_usv_goes_to_the_usvs_key_and_its_answer_comes_through_the_relay(router):
    key = mavlink.load_key(mavlink.DEFAULT_KEY)
    uuv = MavlinkCodec(SYSID_UUV, COMP_AUTOPILOT, key, LINK_ACOUSTIC)
    heard, direct = [], []
    # zenoh runs the relay on its own thread; the publisher must not be undeclared under a put in flight
    # (pyo3: "Already borrowed", seen once in CI)
    publishing, closed = threading.Lock(), []
    with bus.open_session(router) as session:
        relayed = session.declare_publisher("usv/mavlink/relayed", encoding=bus.encoding_for(FRAME))

        def relay(sample):  # the USV's modem, at once: verify, answer as the UUV would
            frame = schemas.decode(FRAME, sample.payload.to_bytes())
            for m in MavlinkCodec(0, 0, key).parse(frame.data):
                heard.append((m.get_type(), m.target_system, m.command))
                ack = uuv.mav.command_ack_encode(m.command, mav2.MAV_RESULT_ACCEPTED, 0, 0, m.get_srcSystem(),
                                                 m.get_srcComponent())  # fmt: skip
                with publishing:
                    if not closed:
                        relayed.put(schemas.msgs.MavlinkFrame(data=uuv.pack(ack), source="uuv").SerializeToString())

        subs = [session.declare_subscriber("usv/mavlink/in/gcs", relay),
                session.declare_subscriber("uuv/mavlink/in/gcs", lambda s: direct.append(s))]  # fmt: skip
        time.sleep(0.3)
        with GcsClient(session, "uuv", via_usv=True) as gcs:
            assert gcs.retry_min_s >= 10.0
            gcs.return_to_launch()
        assert heard == [("COMMAND_LONG", SYSID_UUV, mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH)] and direct == []
        with pytest.raises(GcsError, match="only the UUV"):
            GcsClient(session, "usv", via_usv=True)
        for s in subs:
            s.undeclare()
        with publishing:
            closed.append(True)
            relayed.undeclare()


def test_an_unknown_path_on_the_command_line_is_one_line():
    r = subprocess.run([sys.executable, "-m", "coopnav.cli", "mission", "return", "--via", "sonar"],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)  # fmt: skip
    assert r.returncode == 2 and r.stderr.strip() == "error: --via 'sonar': expected radio or usv"


def test_the_status_of_the_submerged_uuv_through_the_usv_is_its_high_latency2(router, tmp_path):
    """`coopnav mission status --via usv` asks for a HIGH_LATENCY2; a stand-in for the relay hands the request to a
    real autopilot core 30 m down on its mission and its answers back on usv/mavlink/relayed."""
    from coopnav.schemas import msgs
    from tests.test_autopilot_return import nav_at
    from tests.test_autopilot_world import KEY, started_core

    core, _ = started_core(radio_max_depth_m=0.5)
    (tmp_path / "test.key").write_text(KEY.hex() + "\n")  # the test core's key, for the command line
    core.on_battery(msgs.BatterySample(voltage_v=15.2, current_a=2.5, consumed_wh=10.0, remaining_pct=64.2), 1.0)
    core.on_nav(nav_at(1234.5, 0.0, 0.0, 30.2))
    publishing, closed = threading.Lock(), []
    with bus.open_session(router) as session:
        relayed = session.declare_publisher("usv/mavlink/relayed", encoding=bus.encoding_for(FRAME))

        def relay(sample):
            answer = core.on_mavlink(schemas.decode(FRAME, sample.payload.to_bytes()).data)
            with publishing:
                if not closed and answer:
                    relayed.put(schemas.msgs.MavlinkFrame(data=answer, source="uuv").SerializeToString())

        sub = session.declare_subscriber("usv/mavlink/in/gcs", relay)
        time.sleep(0.3)
        r = subprocess.run([sys.executable, "-m", "coopnav.cli", "mission", "status", "--via", "usv", "--router", router,
                            "--timeout", "30", "--key", str(tmp_path / "test.key")],
                           capture_output=True, text=True, timeout=90, cwd=ROOT)  # fmt: skip
        sub.undeclare()
        with publishing:
            closed.append(True)
            relayed.undeclare()
    assert r.returncode == 0, r.stderr
    lat, lon = core.geo.to_geodetic(0.0, 0.0)
    assert r.stdout.strip() == (f"uuv (sysid 1): mission, armed, item 0, at {lat:.6f} {lon:.6f} depth 30 m, battery 64 %"
                                " (its estimate of 1234.5 s sim time, HIGH_LATENCY2 through the USV)")  # fmt: skip
