"""The UUV autopilot's MAVLink parameters (coopnav/mavlink_params.py, services/uuv_autopilot/params.py): the list a
ground station's parameter editor reads, a value set only as the config's own validation allows, live, and kept."""

import math

from coopnav.mavlink import MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2
from services.uuv_autopilot.config import AutopilotConfig
from services.uuv_autopilot.core import AutopilotCore
from services.uuv_autopilot.params import PARAMS
from tests.test_autopilot_return import nav_at
from tests.test_autopilot_world import GEO, KEY, started_core


def ask(core: AutopilotCore, gcs: MavlinkCodec, msg) -> list:
    return gcs.parse(core.on_mavlink(gcs.pack(msg)))


def set_param(core, gcs, name: str, value: float) -> list:
    return ask(core, gcs, gcs.mav.param_set_encode(1, 1, name.encode(), value, mav2.MAV_PARAM_TYPE_REAL32))


def test_the_list_is_every_parameter_with_its_index_count_and_the_configs_value():
    core, gcs = started_core()
    got = ask(core, gcs, gcs.mav.param_request_list_encode(1, 0))
    assert [m.get_type() for m in got] == ["PARAM_VALUE"] * len(PARAMS) and len(PARAMS) == 33
    assert [m.param_index for m in got] == list(range(len(PARAMS))) and {m.param_count for m in got} == {len(PARAMS)}
    values = {m.param_id: m.param_value for m in got}
    assert values["CRUISE_SPEED"] == 1.0 and math.isclose(values["HDG_P"], 2.5) and values["MIS_MAX_ITEMS"] == 500
    (by_name,) = ask(core, gcs, gcs.mav.param_request_read_encode(1, 1, b"WP_RADIUS", -1))
    (by_index,) = ask(core, gcs, gcs.mav.param_request_read_encode(1, 1, b"", 1))
    assert [(m.param_id, m.param_value, m.param_index) for m in (by_name, by_index)] == [("WP_RADIUS", 5.0, 1)] * 2
    (missing,) = ask(core, gcs, gcs.mav.param_request_read_encode(1, 1, b"WPNAV_SPEED", -1))
    assert missing.get_type() == "PARAM_ERROR" and missing.error == mav2.MAV_PARAM_ERROR_DOES_NOT_EXIST


def test_a_value_set_is_live_and_a_running_mission_and_the_controller_take_it_up():
    core, gcs = started_core()
    core.on_nav(nav_at(0.0, 0.0, 0.0, 5.0))
    core.control(0.0)  # the mission's executor is built at the first step
    (answer,) = set_param(core, gcs, "HDG_P", 3.0)
    assert (answer.get_type(), answer.param_id, answer.param_value) == ("PARAM_VALUE", "HDG_P", 3.0)
    assert core.cfg.heading.kp == 3.0 and core.ctrl.heading_pid.kp == 3.0
    set_param(core, gcs, "LOS_LOOKAHEAD", 25.0)
    assert core.executor.lookahead_m == 25.0 and core.cfg.lookahead_m == 25.0
    (items,) = set_param(core, gcs, "MIS_MAX_ITEMS", 40.0)
    assert core.cfg.limits.max_items == 40 and isinstance(core.cfg.limits.max_items, int)
    assert core.params.changes == [("HDG_P", 2.5, 3.0), ("LOS_LOOKAHEAD", 10.0, 25.0), ("MIS_MAX_ITEMS", 500.0, 40.0)]
    assert core.params.counters["param_sets"] == 3
    (same,) = set_param(core, gcs, "HDG_P", 3.0)  # the value it has: answered, nothing changes
    assert same.param_value == 3.0 and len(core.params.changes) == 3


def test_a_value_the_config_refuses_is_an_error_with_its_reason_and_changes_nothing():
    core, gcs = started_core(battery_return_pct=30.0)
    for name, value, why in (("WP_RADIUS", -1.0, "greater than 0"), ("MIS_MAX_ITEMS", 2.5, "a whole number"),
                             ("BATT_ABORT_PCT", 40.0, "must be above"), ("NAV_TIMEOUT", float("nan"), "finite")):  # fmt: skip
        error, *texts = set_param(core, gcs, name, value)
        assert error.get_type() == "PARAM_ERROR" and error.error == mav2.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
        assert error.param_id == name and {t.get_type() for t in texts} == {"STATUSTEXT"}
        text = "".join(t.text for t in texts)  # a long one in chunks of 50, as QGroundControl puts them together
        assert text.startswith(f"{name} ") and why in text, text
        assert len(texts) == 1 or ([t.chunk_seq for t in texts] == list(range(len(texts))) and len(texts[-1].text) < 50
                                   and len({t.id for t in texts}) == 1 and texts[0].id != 0)  # fmt: skip
        if name == "BATT_ABORT_PCT":  # the config's check across fields, in three chunks
            assert text == ("BATT_ABORT_PCT 40: battery_return_pct (30) must be above battery_abort_pct (40): the "
                            "return comes before the abort") and len(texts) == 3
    assert core.cfg.acceptance_radius_m == 5.0 and core.cfg.battery_abort_pct == 0.0 and core.params.changes == []
    (unknown,) = set_param(core, gcs, "SYSID_THISMAV", 7.0)  # not a parameter: the system id stays
    assert unknown.error == mav2.MAV_PARAM_ERROR_DOES_NOT_EXIST and core.cfg.sysid == 1
    assert core.params.counters == {"param_sets": 0, "param_refused": 4, "param_unknown": 1}


def test_the_values_set_are_kept_across_a_restart_and_set_again_first():
    core, gcs = started_core()
    core.on_nav(nav_at(0.0, 0.0, 0.0, 5.0))
    core.control(0.0)
    set_param(core, gcs, "DEP_D", 1.5)
    set_param(core, gcs, "CRUISE_SPEED", 1.2)
    stored = core.storage()
    assert stored["params"] == {"DEP_D": 1.5, "CRUISE_SPEED": 1.2}
    again = AutopilotCore(AutopilotConfig(), GEO, KEY)
    again.restore(stored)
    again.on_nav(nav_at(0.5, 0.0, 0.0, 5.0))
    again.control(0.5)
    assert again.cfg.depth.kd == 1.5 and again.ctrl.depth_pid.kd == 1.5
    assert again.executor.default_speed_mps == 1.2  # and the shell publishes the config it now runs with:
    assert again.params.changes == [("DEP_D", 1.0, 1.5), ("CRUISE_SPEED", 1.0, 1.2)]
    assert again.restored.startswith("resumed")


def test_malformed_requests_are_refused_and_change_nothing():
    from coopnav.mavlink_modes import MAVLINK_MSG_ID_AVAILABLE_MODES

    core, gcs = started_core()
    before = core.cfg.model_dump()
    (far,) = ask(core, gcs, gcs.mav.param_request_read_encode(1, 1, b"", 32000))  # no such index
    assert far.get_type() == "PARAM_ERROR" and far.error == mav2.MAV_PARAM_ERROR_DOES_NOT_EXIST
    (odd,) = set_param(core, gcs, "\xff\xfe", 1.0)  # not a name
    assert odd.error == mav2.MAV_PARAM_ERROR_DOES_NOT_EXIST
    error, _ = set_param(core, gcs, "CRUISE_SPEED", float("inf"))
    assert error.error == mav2.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
    nan = float("nan")
    for command, p1, p2 in ((mav2.MAV_CMD_DO_SET_MODE, nan, 2.0), (mav2.MAV_CMD_DO_SET_MODE, 1.0, nan),
                            (mav2.MAV_CMD_DO_SET_STANDARD_MODE, nan, 0.0),
                            (mav2.MAV_CMD_REQUEST_MESSAGE, MAVLINK_MSG_ID_AVAILABLE_MODES, nan)):  # fmt: skip
        (ack,) = ask(core, gcs, gcs.mav.command_long_encode(1, 1, command, 0, p1, p2, 0, 0, 0, 0, 0))
        assert ack.result == mav2.MAV_RESULT_DENIED, (command, p1, p2)
    assert core.cfg.model_dump() == before and core.mode == "mission" and core.params.changes == []
