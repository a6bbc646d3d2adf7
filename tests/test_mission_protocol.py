"""Mission protocol between the GCS state machine and the UUV autopilot core (no bus)."""

import math
from dataclasses import replace

import pytest

from coopnav import mission as M
from coopnav.geoframe import TangentPlane
from coopnav.mavlink import MavlinkCodec, mavlink2
from coopnav.mission_upload import MissionUpload
from coopnav.survey import MissionSpec, plan_lawnmower
from services.uuv_autopilot.config import AutopilotConfig
from services.uuv_autopilot.core import AutopilotCore

KEY = bytes(range(32))
ORIGIN = (37.5, 129.5)
GEO = TangentPlane(ORIGIN)


@pytest.fixture
def core():
    return AutopilotCore(AutopilotConfig(), GEO, KEY)


@pytest.fixture
def gcs():
    return MavlinkCodec(255, 190, KEY, 1)


def plan_items():
    spec = MissionSpec(area_north_m=(20, 120), area_east_m=(0, 60), altitude_m=20)
    return plan_lawnmower(spec, GEO).items


def on_wire(gcs, items):
    """Items as the vehicle stores them: lat/lon quantised to 1e-7 deg by MISSION_ITEM_INT."""
    return [M.from_item_int(M.to_item_int(gcs.mav, it, 1, 1)) for it in items]


def upload(core, gcs, items, max_rounds=10_000):
    up = MissionUpload(gcs.mav, 1, items)
    out = gcs.pack(up.last)
    for _ in range(max_rounds):
        replies = gcs.parse(core.on_mavlink(out))
        out = b"".join(gcs.pack(n) for n in (up.on_message(m) for m in replies) if n is not None)
        if up.result is not None:
            return up.result
        assert out, "handshake stalled"
    raise AssertionError("upload did not finish")


def command(core, gcs, cmd, *params):
    p = (list(params) + [0.0] * 7)[:7]
    replies = gcs.parse(core.on_mavlink(gcs.pack(gcs.mav.command_long_encode(1, 1, cmd, 0, *p))))
    acks = [m for m in replies if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1 and acks[0].command == cmd
    return acks[0].result, replies


def test_round_trip_upload_and_download(core, gcs):
    items = plan_items()
    assert upload(core, gcs, items) == mavlink2.MAV_MISSION_ACCEPTED
    assert core.server.items == on_wire(gcs, items)
    assert len(core.server.waypoints) == len(items) - 1  # the DO_CHANGE_SPEED item is not a waypoint
    assert core.server.waypoints[0].vertical == "altitude" and core.server.waypoints[0].value_m == 20
    # download it back with MISSION_REQUEST_LIST / MISSION_REQUEST_INT
    (count,) = gcs.parse(core.on_mavlink(gcs.pack(gcs.mav.mission_request_list_encode(1, 1, 0))))
    assert count.get_type() == "MISSION_COUNT" and count.count == len(items)
    got = []
    for i in range(count.count):
        (it,) = gcs.parse(core.on_mavlink(gcs.pack(gcs.mav.mission_request_int_encode(1, 1, i, 0))))
        got.append(M.from_item_int(it))
    for a, b in zip(got, items, strict=True):
        assert (a.command, a.frame, a.z) == (b.command, b.frame, b.z)
        assert a.x == pytest.approx(b.x, abs=2e-7) and a.y == pytest.approx(b.y, abs=2e-7)


def _bad(items, **change):
    items = list(items)
    items[2] = replace(items[2], **change)
    return items


@pytest.mark.parametrize(
    "make_bad, code",
    [
        (lambda it: _bad(it, command=mavlink2.MAV_CMD_NAV_LAND), mavlink2.MAV_MISSION_UNSUPPORTED),
        (lambda it: _bad(it, frame=mavlink2.MAV_FRAME_BODY_FRD), mavlink2.MAV_MISSION_UNSUPPORTED_FRAME),
        (lambda it: _bad(it, z=math.nan), mavlink2.MAV_MISSION_INVALID_PARAM7),
        (lambda it: _bad(it, x=math.nan), mavlink2.MAV_MISSION_INVALID_PARAM5_X),
        (lambda it: _bad(it, y=math.nan), mavlink2.MAV_MISSION_INVALID_PARAM6_Y),
        (lambda it: _bad(it, frame=M.FRAME_RELATIVE_ALT, z=-450.0), mavlink2.MAV_MISSION_INVALID_PARAM7),
        (lambda it: _bad(it, frame=M.FRAME_LOCAL_NED, x=10.0, y=10.0, z=250.0), mavlink2.MAV_MISSION_INVALID_PARAM7),
        (lambda it: _bad(it, z=1.0), mavlink2.MAV_MISSION_INVALID_PARAM7),  # altitude below the floor
        (lambda it: _bad(it, x=ORIGIN[0] + 0.2), mavlink2.MAV_MISSION_INVALID_PARAM5_X),  # 22 km away
        (lambda it: _bad(it, param2=math.nan), mavlink2.MAV_MISSION_INVALID_PARAM2),
        (lambda it: it * 101, mavlink2.MAV_MISSION_NO_SPACE),  # > 500 items
    ],
)
def test_invalid_mission_is_refused_and_previous_mission_kept(core, gcs, make_bad, code):
    good = plan_items()
    assert upload(core, gcs, good) == mavlink2.MAV_MISSION_ACCEPTED
    version = core.server.version
    assert upload(core, gcs, make_bad(good)) == code
    assert core.server.items == on_wire(gcs, good) and core.server.version == version


def test_clear_all_and_out_of_order_items(core, gcs):
    items = plan_items()
    assert upload(core, gcs, items) == mavlink2.MAV_MISSION_ACCEPTED
    # an item out of sequence is answered by a request for the expected one
    (req,) = gcs.parse(core.on_mavlink(gcs.pack(gcs.mav.mission_count_encode(1, 1, 3, 0))))
    assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == 0
    (again,) = gcs.parse(core.on_mavlink(gcs.pack(M.to_item_int(gcs.mav, items[2], 1, 1))))
    assert again.get_type() == "MISSION_REQUEST_INT" and again.seq == 0
    (ack,) = gcs.parse(core.on_mavlink(gcs.pack(gcs.mav.mission_clear_all_encode(1, 1, 0))))
    assert ack.get_type() == "MISSION_ACK" and ack.type == mavlink2.MAV_MISSION_ACCEPTED
    assert core.server.items == []
    # a geofence is not supported: none to download, uploads refused (rally points are: test_autopilot_return)
    (count,) = gcs.parse(core.on_mavlink(gcs.pack(gcs.mav.mission_request_list_encode(1, 1, 1))))
    assert count.get_type() == "MISSION_COUNT" and count.count == 0 and count.mission_type == 1
    (ack,) = gcs.parse(core.on_mavlink(gcs.pack(gcs.mav.mission_count_encode(1, 1, 4, 1))))
    assert ack.get_type() == "MISSION_ACK" and ack.type == mavlink2.MAV_MISSION_UNSUPPORTED


def test_commands_are_acknowledged(core, gcs):
    C = mavlink2
    assert command(core, gcs, C.MAV_CMD_MISSION_START)[0] == C.MAV_RESULT_DENIED  # no mission, disarmed
    assert upload(core, gcs, plan_items()) == C.MAV_MISSION_ACCEPTED
    assert command(core, gcs, C.MAV_CMD_MISSION_START)[0] == C.MAV_RESULT_DENIED  # disarmed
    assert command(core, gcs, C.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] == C.MAV_RESULT_ACCEPTED and core.armed
    assert command(core, gcs, C.MAV_CMD_MISSION_START)[0] == C.MAV_RESULT_ACCEPTED and core.mode == "mission"
    assert command(core, gcs, C.MAV_CMD_DO_PAUSE_CONTINUE, 0)[0] == C.MAV_RESULT_ACCEPTED and core.mode == "hold"
    assert command(core, gcs, C.MAV_CMD_DO_PAUSE_CONTINUE, 1)[0] == C.MAV_RESULT_ACCEPTED and core.mode == "mission"
    assert command(core, gcs, C.MAV_CMD_DO_FLIGHTTERMINATION, 1)[0] == C.MAV_RESULT_ACCEPTED and core.mode == "abort"
    assert command(core, gcs, C.MAV_CMD_NAV_TAKEOFF)[0] == C.MAV_RESULT_UNSUPPORTED
    result, replies = command(core, gcs, C.MAV_CMD_REQUEST_MESSAGE, C.MAVLINK_MSG_ID_HEARTBEAT)
    hb = [m for m in replies if m.get_type() == "HEARTBEAT"]
    assert result == C.MAV_RESULT_ACCEPTED and hb[0].type == C.MAV_TYPE_SUBMARINE
    assert hb[0].base_mode & C.MAV_MODE_FLAG_SAFETY_ARMED
    assert command(core, gcs, C.MAV_CMD_COMPONENT_ARM_DISARM, 0)[0] == C.MAV_RESULT_ACCEPTED and not core.armed


def test_unsigned_and_foreign_commands_are_ignored(core, gcs):
    plain = MavlinkCodec(255, 190, None, require_signed=False)
    arm = plain.mav.command_long_encode(1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert core.on_mavlink(plain.pack(arm)) == b"" and not core.armed
    assert core.codec.counters["unsigned"] == 1
    other = gcs.mav.command_long_encode(7, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert core.on_mavlink(gcs.pack(other)) == b"" and not core.armed  # addressed to system 7


def test_an_item_that_comes_before_the_one_asked_for_waits_for_the_gap_to_fill(core, gcs):
    """A sender with a window of items in flight (the USV's relay), one of them lost: the later ones are kept."""
    items = on_wire(gcs, plan_items())
    frames = [M.to_item_int(gcs.mav, it, 1, 1) for it in items]
    (req,) = gcs.parse(core.on_mavlink(gcs.pack(gcs.mav.mission_count_encode(1, 1, len(items), M.MISSION_TYPE))))
    assert req.seq == 0
    asked = [m.seq for f in (frames[0], frames[2], frames[3]) for m in gcs.parse(core.on_mavlink(gcs.pack(f)))]
    assert asked == [1, 1, 1]  # item 1 lost: the UUV asks for it again for each one after it
    rest = [m for f in frames[1:2] + frames[4:] for m in gcs.parse(core.on_mavlink(gcs.pack(f)))]
    assert [m.seq for m in rest[:1]] == [4]  # item 1 filled the gap: 2 and 3 were kept
    assert rest[-1].get_type() == "MISSION_ACK" and rest[-1].type == mavlink2.MAV_MISSION_ACCEPTED
    assert core.server.items == items
