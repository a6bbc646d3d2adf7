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
    from coopnav.mavlink_protocol_version import MAVLINK_MSG_ID_PROTOCOL_VERSION

    core = AutopilotCore(AutopilotConfig(), GEO, KEY)
    mav = UsvMavlink(FollowerCore(FollowerConfig()), TangentPlane((37.5, 129.5)), None, 2)
    for handle, sysid, key in ((core.on_mavlink, 1, KEY), (mav.on_mavlink, 2, None)):
        gcs = MavlinkCodec(255, 190, key, 1, require_signed=key is not None)
        ack, version = gcs.parse(handle(gcs.pack(gcs.mav.command_long_encode(
            sysid, 1, C.MAV_CMD_REQUEST_MESSAGE, 0, MAVLINK_MSG_ID_PROTOCOL_VERSION, 0, 0, 0, 0, 0, 0))))  # fmt: skip
        assert ack.result == C.MAV_RESULT_ACCEPTED and version.get_type() == "PROTOCOL_VERSION"
        assert (version.version, version.min_version, version.max_version) == (200, 200, 200)
