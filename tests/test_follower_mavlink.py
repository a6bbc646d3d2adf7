"""The USV's MAVLink side (no bus): a GCS moves its station (DO_REPOSITION, long and int) or sends it following."""

from __future__ import annotations

import math

import pytest

from coopnav.geoframe import TangentPlane
from coopnav.mavlink import CUSTOM_MODES, MavlinkCodec, mavlink2
from services.usv_follower.config import FollowerConfig
from services.usv_follower.core import FollowerCore
from services.usv_follower.mavlink_side import UsvMavlink
from services.usv_follower.tracker import Fix

KEY = bytes(range(32))
GEO = TangentPlane((37.5, 129.5))


@pytest.fixture
def usv():
    core = FollowerCore(FollowerConfig(station_range_m=200.0))
    return core, UsvMavlink(core, GEO, KEY, 2), MavlinkCodec(255, 190, KEY, 1)


def ack(side, gcs, msg):
    acks = [m for m in gcs.parse(side.on_mavlink(gcs.pack(msg))) if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1
    return acks[0].result


def repositioned(gcs, lat, lon):
    return gcs.mav.command_long_encode(2, 1, mavlink2.MAV_CMD_DO_REPOSITION, 0, -1, 0, 0, math.nan, lat, lon, 0)


def test_a_gcs_moves_the_station_and_sends_the_usv_following_again(usv):
    core, side, gcs = usv
    lat, lon = GEO.to_geodetic(120.0, -40.0)
    assert ack(side, gcs, repositioned(gcs, lat, lon)) == mavlink2.MAV_RESULT_ACCEPTED
    assert core.station == pytest.approx((120.0, -40.0), abs=1.0)  # COMMAND_LONG's float32 degrees: ~0.5 m
    # QGroundControl's form: COMMAND_INT, latitude and longitude in 1e-7 deg (1 cm here).
    lat, lon = GEO.to_geodetic(60.0, 10.0)
    as_int = gcs.mav.command_int_encode(2, 1, mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0,
                                        0, math.nan, round(lat * 1e7), round(lon * 1e7), 0)  # fmt: skip
    assert ack(side, gcs, as_int) == mavlink2.MAV_RESULT_ACCEPTED
    assert core.station == pytest.approx((60.0, 10.0), abs=0.02)
    # The follower keeps that station: a fix 50 m from it, the USV there.
    core.on_gnss(0.0, 61.0, 10.0)
    core.on_ahrs(0.0, 0.0)
    core.on_fix(Fix(0.0, 110.0, 10.0, 60.0, 80.0))
    core.control(0.1)
    assert core.state == "station" and core.target_range() == pytest.approx(1.0, abs=0.02)
    heartbeat = next(m for m in gcs.parse(side.heartbeat_frames()) if m.get_type() == "HEARTBEAT")
    assert CUSTOM_MODES["usv"][heartbeat.custom_mode] == "station"
    follow = gcs.mav.command_long_encode(2, 1, mavlink2.MAV_CMD_DO_FOLLOW, 0, 0, 0, 0, 0, 0, 0, 0)
    assert ack(side, gcs, follow) == mavlink2.MAV_RESULT_ACCEPTED and core.station is None
    core.control(0.2)
    assert core.state == "follow"


def test_a_station_without_a_position_is_refused(usv):
    core, side, gcs = usv
    for lat, lon in ((math.nan, 129.5), (37.5, math.inf), (91.0, 0.0)):
        assert ack(side, gcs, repositioned(gcs, lat, lon)) == mavlink2.MAV_RESULT_DENIED
    assert core.station is None
    other = gcs.mav.command_int_encode(2, 1, mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 1,
                                       2.0, 0, 0, 0, 0, 0)  # fmt: skip
    assert ack(side, gcs, other) == mavlink2.MAV_RESULT_UNSUPPORTED
