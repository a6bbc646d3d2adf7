"""AUTOPILOT_VERSION from both vehicles (coopnav/telemetry.autopilot_version): what QGroundControl asks for first
when it connects, and reads the protocols it may use from (MISSION_INT, COMMAND_INT, rally lists, MAVLink 2)."""

from coopnav import __version__
from coopnav.geoframe import TangentPlane
from coopnav.mavlink import MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2
from services.usv_follower.config import FollowerConfig
from services.usv_follower.core import FollowerCore
from services.usv_follower.mavlink_side import UsvMavlink
from services.uuv_autopilot.config import AutopilotConfig
from services.uuv_autopilot.core import AutopilotCore
from tests.test_autopilot_world import GEO, KEY

C = mav2
BOTH = (C.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | C.MAV_PROTOCOL_CAPABILITY_MISSION_INT | C.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | C.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)  # fmt: skip


def _asked(handle, gcs: MavlinkCodec, sysid: int) -> tuple[list, list]:
    by_message = gcs.parse(handle(gcs.pack(gcs.mav.command_long_encode(
        sysid, 1, C.MAV_CMD_REQUEST_MESSAGE, 0, C.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))))  # fmt: skip
    by_command = gcs.parse(handle(gcs.pack(gcs.mav.command_long_encode(
        sysid, 1, C.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 0, 1, 0, 0, 0, 0, 0, 0))))  # fmt: skip
    return by_message, by_command


def test_the_uuv_says_it_speaks_mission_int_command_int_rally_lists_and_flight_termination():
    core = AutopilotCore(AutopilotConfig(), GEO, KEY)
    gcs = MavlinkCodec(255, 190, KEY, 1)
    for ack, version in _asked(core.on_mavlink, gcs, 1):
        assert ack.get_type() == "COMMAND_ACK" and ack.result == C.MAV_RESULT_ACCEPTED
        assert version.get_type() == "AUTOPILOT_VERSION" and version.uid == 1
        assert version.capabilities == BOTH | C.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY | \
            C.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION  # fmt: skip
        major, minor, patch = (int(x) for x in __version__.split("."))
        assert version.flight_sw_version >> 8 == (major << 16) | (minor << 8) | patch


def test_the_usv_says_it_speaks_mission_int_and_command_int():
    follower = FollowerCore(FollowerConfig())
    mav = UsvMavlink(follower, TangentPlane((37.5, 129.5)), None, 2)
    gcs = MavlinkCodec(255, 190, None, require_signed=False)
    for ack, version in _asked(mav.on_mavlink, gcs, 2):
        assert ack.result == C.MAV_RESULT_ACCEPTED and (version.capabilities, version.uid) == (BOTH, 2)


def test_both_say_mavlink_2_in_protocol_version():
    from coopnav.mavlink_extra import MAVLINK_MSG_ID_PROTOCOL_VERSION

    core = AutopilotCore(AutopilotConfig(), GEO, KEY)
    mav = UsvMavlink(FollowerCore(FollowerConfig()), TangentPlane((37.5, 129.5)), None, 2)
    for handle, sysid, key in ((core.on_mavlink, 1, KEY), (mav.on_mavlink, 2, None)):
        gcs = MavlinkCodec(255, 190, key, 1, require_signed=key is not None)
        ack, version = gcs.parse(handle(gcs.pack(gcs.mav.command_long_encode(
            sysid, 1, C.MAV_CMD_REQUEST_MESSAGE, 0, MAVLINK_MSG_ID_PROTOCOL_VERSION, 0, 0, 0, 0, 0, 0))))  # fmt: skip
        assert ack.result == C.MAV_RESULT_ACCEPTED and version.get_type() == "PROTOCOL_VERSION"
        assert (version.version, version.min_version, version.max_version) == (200, 200, 200)


def test_the_uuvs_modes_are_named_for_a_ground_station_and_selecting_one_is_the_command_that_enters_it():
    from coopnav.mavlink_modes import MAVLINK_MSG_ID_AVAILABLE_MODES, NOT_USER_SELECTABLE
    from tests.test_autopilot_return import nav_at
    from tests.test_autopilot_world import started_core

    core, gcs = started_core()

    def modes(index: int) -> list:
        return gcs.parse(core.on_mavlink(gcs.pack(gcs.mav.command_long_encode(
            1, 1, C.MAV_CMD_REQUEST_MESSAGE, 0, MAVLINK_MSG_ID_AVAILABLE_MODES, index, 0, 0, 0, 0, 0))))  # fmt: skip

    named = {}
    for i in range(1, 7):  # as QGroundControl asks: one by one from 1 until mode_index reaches number_modes
        ack, mode = modes(i)
        assert ack.result == C.MAV_RESULT_ACCEPTED and (mode.mode_index, mode.number_modes) == (i, 6)
        named[mode.custom_mode] = (mode.mode_name, mode.standard_mode, mode.properties)
    hidden = NOT_USER_SELECTABLE
    assert named == {0: ("Idle", 0, hidden), 1: ("Mission", C.MAV_STANDARD_MODE_MISSION, 0),
                     2: ("Hold", C.MAV_STANDARD_MODE_POSITION_HOLD, 0), 3: ("Abort (surface)", 0, 0),
                     4: ("Complete", 0, hidden), 5: ("Return", C.MAV_STANDARD_MODE_SAFE_RECOVERY, 0)}  # fmt: skip
    assert len(modes(0)) == 7 and modes(7)[0].result == C.MAV_RESULT_DENIED  # all at once; none beyond

    def select(command: int, p1: float, p2: float = 0.0) -> int:
        (ack,) = gcs.parse(core.on_mavlink(gcs.pack(gcs.mav.command_long_encode(1, 1, command, 0, p1, p2, 0, 0, 0,
                                                                                 0, 0))))  # fmt: skip
        assert ack.command == command
        return ack.result

    custom = C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    core.on_nav(nav_at(0.0, 0.0, 0.0, 5.0))
    core.control(0.0)
    assert core.mode == "mission"
    assert select(C.MAV_CMD_DO_SET_MODE, custom, 2) == C.MAV_RESULT_ACCEPTED and core.mode == "hold"  # a pause
    index = core.executor.index if core.executor else None
    assert select(C.MAV_CMD_DO_SET_STANDARD_MODE, C.MAV_STANDARD_MODE_MISSION) == C.MAV_RESULT_ACCEPTED
    assert core.mode == "mission" and (core.executor.index if core.executor else None) == index  # on where it was
    assert select(C.MAV_CMD_DO_SET_MODE, custom, 4) == C.MAV_RESULT_DENIED  # complete: the vehicle's own
    assert select(C.MAV_CMD_DO_SET_MODE, 0, 2) == C.MAV_RESULT_DENIED and core.mode == "mission"  # no custom flag
    for k in range(1, 400):  # on along the survey to a later item
        core.on_nav(nav_at(k / 10, 0.5 * k, 0.0, 5.0))
        core.control(k / 10)
    heading_for = core.executor.current.seq
    assert heading_for > 1
    assert select(C.MAV_CMD_DO_SET_MODE, custom, 5) == C.MAV_RESULT_ACCEPTED and core.mode == "return"
    assert select(C.MAV_CMD_DO_SET_MODE, custom, 5) == C.MAV_RESULT_ACCEPTED  # already: accepted again
    assert core.ret.resume_seq == heading_for
    assert select(C.MAV_CMD_DO_SET_MODE, custom, 1) == C.MAV_RESULT_ACCEPTED  # back to the mission: where it left it
    core.on_nav(nav_at(40.0, 200.0, 0.0, 5.0))
    core.control(40.0)
    assert core.mode == "mission" and core.executor.current.seq == heading_for
    assert select(C.MAV_CMD_DO_SET_MODE, custom, 5) == C.MAV_RESULT_ACCEPTED
    assert select(C.MAV_CMD_DO_SET_MODE, custom, 3) == C.MAV_RESULT_ACCEPTED and core.mode == "abort"
    assert core.abort_resume_seq == heading_for  # aborted on the way home: the item the return had left
    again, _ = started_core()  # a restart keeps it
    again.restore(core.storage())
    again.on_nav(nav_at(40.1, 200.0, 0.0, 5.0))
    again.control(40.1)
    assert again.mode == "abort" and again.abort_resume_seq == heading_for
    assert select(C.MAV_CMD_DO_SET_MODE, custom, 1) == C.MAV_RESULT_ACCEPTED  # the mission again: where it was
    core.on_nav(nav_at(40.2, 200.0, 0.0, 5.0))
    core.control(40.2)
    assert core.mode == "mission" and core.executor.current.seq == heading_for
    for k in range(403, 420):  # at the item it was heading for: on to the next, then an abort from the mission
        core.on_nav(nav_at(k / 10, 80.0, 35.0, 5.0))
        core.control(k / 10)
    later = core.executor.current.seq
    assert later > heading_for
    assert select(C.MAV_CMD_DO_FLIGHTTERMINATION, 1) == C.MAV_RESULT_ACCEPTED and core.abort_resume_seq == later
    assert select(C.MAV_CMD_DO_SET_MODE, custom, 1) == C.MAV_RESULT_ACCEPTED
    core.on_nav(nav_at(42.5, 80.0, 35.0, 5.0))
    core.control(42.5)
    assert core.mode == "mission" and core.executor.current.seq == later


def test_the_usvs_states_are_named_and_only_follow_is_a_users_to_ask_for():
    from coopnav.mavlink_modes import MAVLINK_MSG_ID_AVAILABLE_MODES, NOT_USER_SELECTABLE

    follower = FollowerCore(FollowerConfig())
    mav = UsvMavlink(follower, TangentPlane((37.5, 129.5)), None, 2)
    gcs = MavlinkCodec(255, 190, None, require_signed=False)

    def ask(command: int, p1: float, p2: float = 0.0) -> list:
        return gcs.parse(mav.on_mavlink(gcs.pack(gcs.mav.command_long_encode(2, 1, command, 0, p1, p2, 0, 0, 0, 0,
                                                                              0))))  # fmt: skip

    _, *modes = ask(C.MAV_CMD_REQUEST_MESSAGE, MAVLINK_MSG_ID_AVAILABLE_MODES, 0)
    assert [(m.mode_name, m.properties == NOT_USER_SELECTABLE) for m in modes] == [
        ("Wait", True), ("Follow", False), ("Hold", True), ("Seek", True), ("Station", True)]  # fmt: skip
    follower.set_station((100.0, 50.0))
    custom = C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    (refused,) = ask(C.MAV_CMD_DO_SET_MODE, custom, 4)  # Station: it comes with a point (DO_REPOSITION)
    assert refused.result == C.MAV_RESULT_DENIED and follower.station == (100.0, 50.0)
    (taken,) = ask(C.MAV_CMD_DO_SET_MODE, custom, 1)
    assert taken.result == C.MAV_RESULT_ACCEPTED and follower.station is None  # following, as DO_FOLLOW
