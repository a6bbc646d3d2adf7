"""The 26-byte uuv_status acoustic packet and the autopilot's telemetry from its estimate."""

import math

import pytest

from coopnav import uuv_status
from coopnav.geoframe import TangentPlane
from coopnav.mavlink import MavlinkCodec, mavlink2
from services.uuv_autopilot.config import AutopilotConfig
from services.uuv_autopilot.control import NavState
from services.uuv_autopilot.core import AutopilotCore

KEY = bytes(range(32))


def test_status_packet_round_trip_and_size():
    s = uuv_status.UuvStatus(uuv_status.FLAG_ARMED | uuv_status.FLAG_MISSION, 7, 13, 123_456, -321.37, 845.02,
                             37.25, 24.5, 4.5, 1.02)  # fmt: skip
    data = uuv_status.pack(s)
    assert len(data) == uuv_status.SIZE == 26 <= 32
    back = uuv_status.unpack(data)
    assert (back.flags, back.mission_current, back.mission_count, back.time_ms) == (s.flags, 7, 13, 123_456)
    assert back.north_m == pytest.approx(s.north_m, abs=0.01) and back.east_m == pytest.approx(s.east_m, abs=0.01)
    assert back.depth_m == pytest.approx(37.25) and back.altitude_m == pytest.approx(24.5)
    assert back.heading_rad == pytest.approx(4.5, abs=1e-4) and back.speed_mps == pytest.approx(1.02)
    none = uuv_status.unpack(uuv_status.pack(uuv_status.UuvStatus(0, -1, 0, 0, 0, 0, 0, None, 0, 0)))
    assert none.mission_current == -1 and none.altitude_m is None
    with pytest.raises(ValueError):
        uuv_status.unpack(data[:-1])


def test_autopilot_telemetry_uses_its_navigation_estimate():
    origin = (37.5, 129.5)
    core = AutopilotCore(AutopilotConfig(), TangentPlane(origin), KEY)
    core.on_nav(NavState(12.5, 100.0, -50.0, 30.0, 0.01, -0.02, math.pi / 2, 1.0, 0.0, 0.0, 0.0))
    core.on_dvl(True, 20.0)
    gcs = MavlinkCodec(255, 190, KEY, 1)
    msgs = {m.get_type(): m for m in gcs.parse(core.telemetry_frames() + core.heartbeat_frames(12.5))}
    assert msgs["HEARTBEAT"].type == mavlink2.MAV_TYPE_SUBMARINE
    lp, gp = msgs["LOCAL_POSITION_NED"], msgs["GLOBAL_POSITION_INT"]
    assert (lp.x, lp.y, lp.z) == pytest.approx((100.0, -50.0, 30.0))
    assert lp.vy == pytest.approx(1.0, abs=1e-6)  # heading east at 1 m/s
    assert gp.lat == pytest.approx((origin[0] + math.degrees(100 / 6378137)) * 1e7, abs=1)
    assert gp.relative_alt == -30_000 and gp.hdg == 9000
    assert msgs["ATTITUDE"].yaw == pytest.approx(math.pi / 2)
    pkt = uuv_status.unpack(core.acoustic_status(12.5))
    assert pkt.north_m == pytest.approx(100.0) and pkt.flags & uuv_status.FLAG_BOTTOM_LOCK
