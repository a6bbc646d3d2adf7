"""The scripted operator (services/gcs_operator): commands on sim time, resent until answered, one after another."""

import pytest

from coopnav.config import ConfigError, build_config, load_scenario
from coopnav.geoframe import TangentPlane
from coopnav.mavlink import COMP_AUTOPILOT, SYSID_GCS, SYSID_USV, SYSID_UUV, MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2
from services.gcs_operator.config import OperatorConfig
from services.gcs_operator.core import OperatorCore

KEY = bytes(range(32))
GEO = TangentPlane((37.5, 129.5))
S = 1_000_000_000
R = mav2


def operator(**cfg) -> tuple[OperatorCore, MavlinkCodec]:
    return OperatorCore(OperatorConfig(**cfg), KEY, GEO), MavlinkCodec(SYSID_UUV, COMP_AUTOPILOT, KEY, 0)


def sent(uuv: MavlinkCodec, data: bytes):
    (m,) = uuv.parse(data)
    return m


def ack(uuv: MavlinkCodec, command: int, result: int = 0) -> bytes:
    return uuv.pack(uuv.mav.command_ack_encode(command, result, 0, 0, SYSID_GCS, 190))


def test_a_command_is_sent_at_its_time_resent_until_answered_and_the_next_waits_for_the_answer():
    core, uuv = operator(commands=[{"at_s": 40, "command": "return"}, {"at_s": 41, "command": "abort"}],
                         retry_s=10, gap_s=2)  # fmt: skip
    assert core.step(39 * S) == (b"", [], 0)
    data, events, stamp = core.step(40 * S + S // 10)  # the first tick after 40 s: stamped with 40 s
    m = sent(uuv, data)
    assert (m.command, m.confirmation, m.target_system, stamp) == (R.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 1, 40 * S)
    assert [(e.event, e.tries, e.stamp_ns, e.due_ns) for e in events] == [("sent", 1, 40 * S, 40 * S)]
    assert core.step(49 * S)[0] == b""  # the abort waits for the return's answer
    data, events, stamp = core.step(50 * S)
    assert sent(uuv, data).confirmation == 1 and stamp == 50 * S and events[0].tries == 2
    assert core.on_frames(ack(uuv, R.MAV_CMD_DO_FLIGHTTERMINATION), 52 * S) == ([], b"")  # another command's answer
    (answered,), _ = core.on_frames(ack(uuv, R.MAV_CMD_NAV_RETURN_TO_LAUNCH), 53 * S)
    assert (answered.event, answered.tries, answered.acked_ns, answered.result_name) == \
        ("acked", 2, 53 * S, "MAV_RESULT_ACCEPTED")  # fmt: skip
    assert core.step(54 * S)[0] == b""  # the gap after the answer
    data, events, stamp = core.step(55 * S)
    m = sent(uuv, data)
    assert (m.command, m.param1, stamp, events[0].due_ns) == (R.MAV_CMD_DO_FLIGHTTERMINATION, 1.0, 55 * S, 55 * S)
    assert core.on_frames(ack(uuv, R.MAV_CMD_DO_FLIGHTTERMINATION, R.MAV_RESULT_DENIED), 58 * S)[0][0].result == 2
    assert core.done


def test_a_command_unanswered_after_its_tries_is_given_up_and_the_next_goes():
    core, uuv = operator(commands=[{"at_s": 5, "command": "continue"}, {"at_s": 0, "command": "pause"}],
                         retry_s=4, max_tries=2)  # fmt: skip
    first = sent(uuv, core.step(0)[0])  # the script runs in at_s order
    assert (first.command, first.param1) == (R.MAV_CMD_DO_PAUSE_CONTINUE, 0.0)
    assert core.step(4 * S)[1][0].tries == 2
    data, events, _ = core.step(8 * S)
    assert [(e.event, e.command, e.stamp_ns) for e in events] == [("gave_up", "pause", 8 * S)] and data == b""
    data, events, _ = core.step(10 * S)  # 2 s after giving up
    assert sent(uuv, data).param1 == 1.0 and events[0].due_ns == 10 * S
    forged = MavlinkCodec(SYSID_UUV, COMP_AUTOPILOT, bytes(32), 0)
    assert core.on_frames(ack(forged, R.MAV_CMD_DO_PAUSE_CONTINUE), 11 * S) == ([], b"")  # not the deployment's key


def test_the_usvs_station_and_follow_go_to_the_usv_and_its_answer_ends_them():
    core, uuv = operator(commands=[{"at_s": 10, "command": "station", "north_m": 260.0, "east_m": 154.3},
                                   {"at_s": 20, "command": "follow"}])  # fmt: skip
    usv = MavlinkCodec(SYSID_USV, COMP_AUTOPILOT, KEY, 0)
    data, events, _ = core.step(10 * S)
    m = sent(usv, data)
    lat, lon = GEO.to_geodetic(260.0, 154.3)
    assert (m.get_type(), m.target_system, m.command) == ("COMMAND_INT", SYSID_USV, R.MAV_CMD_DO_REPOSITION)
    assert (m.x, m.y) == (round(lat * 1e7), round(lon * 1e7)) and events[0].vehicle == "usv"
    assert core.on_frames(ack(uuv, R.MAV_CMD_DO_REPOSITION), 11 * S) == ([], b"")  # not from the USV
    (done,), _ = core.on_frames(ack(usv, R.MAV_CMD_DO_REPOSITION), 11 * S)
    assert done.event == "acked" and done.vehicle == "usv"
    m = sent(usv, core.step(20 * S)[0])
    assert (m.get_type(), m.target_system, m.command) == ("COMMAND_LONG", SYSID_USV, R.MAV_CMD_DO_FOLLOW)
    for bad in ({"at_s": 1, "command": "station"}, {"at_s": 1, "command": "return", "north_m": 1.0, "east_m": 2.0}):
        with pytest.raises(ValueError, match="north_m and east_m go with command station"):
            OperatorConfig(commands=[bad])


def test_the_uuvs_status_showing_the_mode_asked_for_confirms_a_command_whose_answer_was_lost():
    from coopnav import uuv_status

    def status(time_s, flags):
        return uuv_status.UuvStatus(flags, 2, 9, round(time_s * 1000), 10.0, 5.0, 30.0, 10.0, 0.0, 1.0)

    core, uuv = operator(commands=[{"at_s": 600, "command": "return"}, {"at_s": 601, "command": "pause"}])
    core.on_uuv_status(status(605.0, uuv_status.FLAG_RETURN), 606 * S)  # nothing sent yet: nothing to confirm
    core.step(600 * S)
    core.on_uuv_status(status(600.0, uuv_status.FLAG_RETURN), 603 * S)  # made at the send, not after
    core.on_uuv_status(status(610.0, uuv_status.FLAG_MISSION), 612 * S)  # not the mode asked for
    assert core.step(615 * S) == (b"", [], 0)
    core.on_uuv_status(status(620.0, uuv_status.FLAG_ARMED | uuv_status.FLAG_RETURN), 622 * S)
    assert core.step(623 * S) == (b"", [], 0)  # the confirmation waits 2 s for an ACK (and holds the resend)
    (confirmed,) = core.step(624 * S)[1]
    assert (confirmed.event, confirmed.stamp_ns, confirmed.acked_ns, confirmed.tries) == ("confirmed", 622 * S,
                                                                                          622 * S, 1)  # fmt: skip
    assert core.step(624 * S)[1][0].command == "pause"  # the gap after the confirmation (622 + 2 s)
    acked, _ = operator(commands=[{"at_s": 600, "command": "return"}])  # an ACK within the wait wins
    acked.step(600 * S)
    acked.on_uuv_status(status(620.0, uuv_status.FLAG_RETURN), 622 * S)
    assert acked.on_frames(ack(uuv, R.MAV_CMD_NAV_RETURN_TO_LAUNCH), 621 * S)[0][0].event == "acked"
    assert acked.done and acked.step(625 * S) == (b"", [], 0)
    unconfirming, _ = operator(commands=[{"at_s": 600, "command": "return"}], confirm_by_status=False)
    unconfirming.step(600 * S)
    unconfirming.on_uuv_status(status(620.0, uuv_status.FLAG_RETURN), 622 * S)
    assert unconfirming.step(625 * S) == (b"", [], 0) and not unconfirming.done


def test_a_restarted_operator_skips_what_was_due_before_it_started():
    core, uuv = operator(commands=[{"at_s": 0, "command": "pause"}, {"at_s": 100, "command": "continue"},
                                   {"at_s": 300, "command": "return"}])  # fmt: skip
    assert core.start_at(250 * S) == [0, 1]
    assert core.step(260 * S)[0] == b""
    assert sent(uuv, core.step(300 * S)[0]).command == R.MAV_CMD_NAV_RETURN_TO_LAUNCH
    first, _ = operator(commands=[{"at_s": 0, "command": "pause"}])
    assert first.start_at(-900_000_000) == [] and first.step(100_000_000)[0]  # a first start: at_s 0 still goes


def test_a_bad_script_is_one_line_naming_the_key():
    sc = load_scenario("paper-high")
    sc.nodes["gcs_operator"].config["commands"] = [{"at_s": 10, "command": "dive"}]
    with pytest.raises(ConfigError) as e:
        build_config(OperatorConfig, sc, "gcs_operator")
    assert "nodes.gcs_operator.config.commands.0.command" in str(e.value) and "\n" not in str(e.value).strip()
    with pytest.raises(ConfigError, match="at_s"):
        build_config(OperatorConfig, sc, "gcs_operator", ["commands=[{at_s=-1, command=\"abort\"}]"])


def test_an_upload_through_the_usv_is_stored_by_its_relay_and_ends_with_the_uuvs_verdict():
    """The operator's upload against the USV's relay (it stores it) and the UUV's autopilot behind a modem
    stand-in (tests/test_relay_upload.py); then the start through the modem."""
    from services.uuv_autopilot.config import AutopilotConfig
    from services.uuv_autopilot.core import AutopilotCore
    from tests.test_relay_upload import STEP_NS, Modem, make_relay

    relay, uuv = make_relay(window=4), AutopilotCore(AutopilotConfig(), GEO, KEY)
    uuv.armed = True  # on its way under water
    core, _ = operator(commands=[{"at_s": 10, "command": "upload", "waypoints_m": [[30, 30], [60, 10]]},
                                 {"at_s": 11, "command": "start"}])  # fmt: skip
    events, clock = [], [0]

    class Operator:  # the relay's answers, by radio, to the operator (stamped as the shells do); its next frames back
        def hear(self, data: bytes, stamp_ns: int | None = None) -> None:
            stamp_ns = clock[0] if stamp_ns is None else stamp_ns  # (the modem stand-in's: its clock)
            got, out = core.on_frames(data, stamp_ns)
            events.extend(got)
            if out:
                self.hear(relay.down(out, stamp_ns, clock[0]), relay.answers_ns)

    modem = Modem(relay, uuv, Operator())
    for t in range(0, 120 * S, STEP_NS):
        clock[0] = t
        data, got, stamp = core.step(t)
        events.extend(got)
        if data:
            Operator().hear(relay.down(data, stamp, t), relay.answers_ns)
        modem.run(t, t + STEP_NS)
    steps = [(e.command, e.event, e.result_name) for e in events]
    assert steps[:3] == [("upload", "sent", ""), ("upload", "acked", "MAV_MISSION_ACCEPTED"),
                         ("upload", "delivered", "UUV took the mission: 2 items, 9 s")]  # fmt: skip
    assert steps[3:] == [("start", "sent", ""), ("start", "acked", "MAV_RESULT_ACCEPTED")]
    # stored by 13 s (three radio exchanges, each answered at its stamp plus the 1 s relay latency); delivered: the
    # count down at 13 s, a 1 s modem each way, the relay acting on the UUV's answers 2 s after they came (its
    # last ACK at 21.5 s, taken 0.5 s ahead at its 21.1 s tick); the start 2 s after (gap_s), down at 24.1 s, its
    # COMMAND_ACK up at 26.1 s
    assert [round(e.stamp_ns / S, 1) for e in events] == [10.0, 13.0, 21.1, 23.1, 26.1]
    assert [c for w in uuv.server.waypoints for c in (w.north_m, w.east_m)] == pytest.approx([30, 30, 60, 10], abs=0.01)
    assert uuv.mode == "mission"


def test_an_upload_is_only_with_its_waypoints():
    with pytest.raises(ValueError, match="waypoints_m goes with command upload"):
        OperatorConfig(commands=[{"at_s": 1, "command": "upload"}])
    with pytest.raises(ValueError, match="waypoints_m goes with command upload"):
        OperatorConfig(commands=[{"at_s": 1, "command": "return", "waypoints_m": [[1, 2]]}])


def test_arm_and_disarm_are_the_uuvs_arm_command_and_a_status_showing_it_armed_confirms_arm_only():
    from coopnav import uuv_status

    core, uuv = operator(commands=[{"at_s": 10, "command": "arm"}, {"at_s": 11, "command": "disarm"}])
    m = sent(uuv, core.step(10 * S)[0])
    assert (m.command, m.param1, m.target_system) == (R.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 1)
    core.on_uuv_status(uuv_status.UuvStatus(uuv_status.FLAG_ARMED, 0, 3, 12_000, 0.0, 0.0, 5.0, None, 0.0, 0.0), 13 * S)
    (confirmed,) = core.step(15 * S)[1]
    assert (confirmed.command, confirmed.event) == ("arm", "confirmed")
    m = sent(uuv, core.step(17 * S)[0])
    assert (m.command, m.param1) == (R.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)
    core.on_uuv_status(uuv_status.UuvStatus(0, 0, 3, 18_000, 0.0, 0.0, 5.0, None, 0.0, 0.0), 19 * S)
    assert core.step(22 * S)[1] == []  # not armed in a status is no confirmation: a disarm ends with its ACK
    (acked,), _ = core.on_frames(ack(uuv, R.MAV_CMD_COMPONENT_ARM_DISARM), 23 * S)
    assert (acked.command, acked.event) == ("disarm", "acked") and core.done


def test_reports_off_and_on_are_the_uuvs_control_high_latency_ended_by_its_ack():
    from coopnav import uuv_status

    core, uuv = operator(commands=[{"at_s": 10, "command": "reports_off"}, {"at_s": 11, "command": "reports_on"}])
    m = sent(uuv, core.step(10 * S)[0])
    assert (m.command, m.param1, m.target_system) == (R.MAV_CMD_CONTROL_HIGH_LATENCY, 0.0, 1)
    core.on_uuv_status(uuv_status.UuvStatus(uuv_status.FLAG_MISSION, 0, 3, 12_000, 0.0, 0.0, 5.0, None, 0.0, 0.0),
                       13 * S)  # fmt: skip
    assert core.step(15 * S)[1] == []  # no status flag says it: only the ACK
    (acked,), _ = core.on_frames(ack(uuv, R.MAV_CMD_CONTROL_HIGH_LATENCY), 16 * S)
    assert (acked.command, acked.event) == ("reports_off", "acked")
    m = sent(uuv, core.step(18 * S)[0])
    assert (m.command, m.param1) == (R.MAV_CMD_CONTROL_HIGH_LATENCY, 1.0)


def test_a_param_command_is_a_param_set_ended_by_its_value_or_its_error():
    core, uuv = operator(commands=[{"at_s": 10, "command": "param", "name": "HDG_P", "value": 3.0},
                                   {"at_s": 11, "command": "param", "name": "WP_RADIUS", "value": -1.0}])  # fmt: skip
    m = sent(uuv, core.step(10 * S)[0])
    assert (m.get_type(), m.param_id, m.param_value, m.target_system) == ("PARAM_SET", "HDG_P", 3.0, 1)
    other = uuv.pack(uuv.mav.param_value_encode(b"HDG_D", 1.2, R.MAV_PARAM_TYPE_REAL32, 33, 21))
    assert core.on_frames(other, 12 * S)[0] == []  # another parameter's value: not the answer
    value = uuv.pack(uuv.mav.param_value_encode(b"HDG_P", 3.0, R.MAV_PARAM_TYPE_REAL32, 33, 19))
    (acked,), _ = core.on_frames(value, 13 * S)
    assert (acked.command, acked.event, acked.result_name) == ("param HDG_P=3", "acked", "MAV_RESULT_ACCEPTED")
    m = sent(uuv, core.step(16 * S)[0])
    assert (m.param_id, m.param_value) == ("WP_RADIUS", -1.0)
    error = uuv.pack(uuv.mav.param_error_encode(SYSID_GCS, 190, b"WP_RADIUS", -1, R.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE))
    (refused,), _ = core.on_frames(error, 18 * S)
    assert (refused.command, refused.result_name) == ("param WP_RADIUS=-1", "MAV_RESULT_DENIED") and core.done


def test_a_param_command_needs_its_name_and_value_and_only_it_has_them():
    for bad in ({"at_s": 1, "command": "param", "name": "HDG_P"}, {"at_s": 1, "command": "return", "value": 2.0},
                {"at_s": 1, "command": "param", "name": "A_NAME_TOO_LONG_17", "value": 1.0}):  # fmt: skip
        with pytest.raises(ValueError):
            OperatorConfig(commands=[bad])
