"""The UUV's home and its way back (services/uuv_autopilot/home.py, battery.py): MAVLink, the mission's
return item and the battery failsafes, on the core and on the simulated UUV."""

import dataclasses
import math

import pytest
from pydantic import ValidationError

from coopnav import mission as M
from coopnav import uuv_status
from coopnav.mavlink import CUSTOM_MODES, MavlinkCodec, mavlink2
from coopnav.mission_upload import MissionUpload
from coopnav.schemas import msgs
from coopnav.survey import MissionSpec, plan_lawnmower
from services.sim.config import UuvDynamics, UuvPower
from services.uuv_autopilot.battery import MIN_POWER_WINDOW_S, BatteryWatch
from services.uuv_autopilot.config import AutopilotConfig
from services.uuv_autopilot.control import NavState
from services.uuv_autopilot.core import AutopilotCore
from tests.autonomy_world import flat_world
from tests.test_autopilot_world import GEO, KEY, LEGS, fly, fly_on_battery, started_core
from tests.test_mission_protocol import command, upload

R = mavlink2


def nav_at(t, north, east, depth=0.0):
    return NavState(t, north, east, depth, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def command_int(core, gcs, cmd, param1, lat, lon):
    msg = gcs.mav.command_int_encode(1, 1, R.MAV_FRAME_GLOBAL, cmd, 0, 0, param1, 0, 0, 0, round(lat * 1e7),
                                     round(lon * 1e7), 0.0)  # fmt: skip
    replies = gcs.parse(core.on_mavlink(gcs.pack(msg)))
    return next(m.result for m in replies if m.get_type() == "COMMAND_ACK"), replies


def of_type(replies, kind):
    return [m for m in replies if m.get_type() == kind]


def sample(consumed_wh, capacity_wh=100.0):
    return msgs.BatterySample(voltage_v=25.0, current_a=4.0, consumed_wh=consumed_wh,
                              remaining_pct=100.0 * (1 - consumed_wh / capacity_wh), capacity_wh=capacity_wh)  # fmt: skip


# ---------------------------------------------------------------------- home over MAVLink
def test_home_is_where_the_vehicle_is_at_its_first_step_armed_and_a_ground_station_can_move_it():
    core, gcs = AutopilotCore(AutopilotConfig(), GEO, KEY), MavlinkCodec(255, 190, KEY, 1)
    core.on_nav(nav_at(0.0, 3.0, -4.0))
    assert command(core, gcs, R.MAV_CMD_GET_HOME_POSITION)[0] == R.MAV_RESULT_DENIED  # none yet
    command(core, gcs, R.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    _, frames = core.control(0.1)
    (home,) = of_type(gcs.parse(frames), "HOME_POSITION")
    assert (home.x, home.y, home.z) == (3.0, -4.0, 0.0) and core.status()["home_set"]
    lat, lon = GEO.to_geodetic(3.0, -4.0)
    assert (home.latitude, home.longitude) == (round(lat * 1e7), round(lon * 1e7))

    lat, lon = GEO.to_geodetic(120.25, -35.5)
    result, replies = command_int(core, gcs, R.MAV_CMD_DO_SET_HOME, 0, lat, lon)  # QGroundControl's form
    assert result == R.MAV_RESULT_ACCEPTED
    (home,) = of_type(replies, "HOME_POSITION")
    assert home.x == pytest.approx(120.25, abs=0.02) and home.y == pytest.approx(-35.5, abs=0.02)
    result, replies = command(core, gcs, R.MAV_CMD_REQUEST_MESSAGE, R.MAVLINK_MSG_ID_HOME_POSITION)
    assert result == R.MAV_RESULT_ACCEPTED and of_type(replies, "HOME_POSITION")[0].x == home.x
    core.on_nav(nav_at(1.0, 7.0, 8.0))
    assert command(core, gcs, R.MAV_CMD_DO_SET_HOME, 1)[0] == R.MAV_RESULT_ACCEPTED  # here
    assert core.home_ne == (7.0, 8.0)
    for bad in ((R.MAV_CMD_DO_SET_HOME, 2), (R.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, math.nan, 0)):
        assert command(core, gcs, *bad)[0] == R.MAV_RESULT_DENIED
    far = GEO.to_geodetic(9000.0, 0.0)  # beyond limits.max_range_m
    assert command_int(core, gcs, R.MAV_CMD_DO_SET_HOME, 0, *far)[0] == R.MAV_RESULT_DENIED
    assert core.home_ne == (7.0, 8.0)


def test_return_to_launch_needs_an_armed_vehicle_with_a_home_and_is_reported_everywhere():
    core, gcs = AutopilotCore(AutopilotConfig(), GEO, KEY), MavlinkCodec(255, 190, KEY, 1)
    core.on_nav(nav_at(0.0, 0.0, 0.0))
    assert command(core, gcs, R.MAV_CMD_NAV_RETURN_TO_LAUNCH)[0] == R.MAV_RESULT_DENIED  # disarmed
    command(core, gcs, R.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    core.control(0.1)
    core.on_nav(nav_at(0.2, 50.0, 20.0, 10.0))
    assert command(core, gcs, R.MAV_CMD_NAV_RETURN_TO_LAUNCH)[0] == R.MAV_RESULT_ACCEPTED
    assert core.mode == "return" and core.ret.start_ne == (50.0, 20.0) and core.ret.reason == "command"
    assert core.status()["mode"] == "return" and core.status()["return_reason"] == "command"
    hb = of_type(gcs.parse(core.heartbeat_frames(0.2)), "HEARTBEAT")[0]
    assert CUSTOM_MODES["uuv"][hb.custom_mode] == "return" and hb.system_status == R.MAV_STATE_ACTIVE
    assert uuv_status.unpack(core.acoustic_status(0.2)).flags & uuv_status.FLAG_RETURN
    setpoints, _ = core.control(0.3)
    assert setpoints[2] == core.cfg.surface_heave and setpoints[0] != setpoints[1]  # up, and turning for home
    assert command(core, gcs, R.MAV_CMD_DO_FLIGHTTERMINATION, 1)[0] == R.MAV_RESULT_ACCEPTED
    assert core.mode == "abort" and core.ret is None
    assert command(core, gcs, R.MAV_CMD_NAV_RETURN_TO_LAUNCH)[0] == R.MAV_RESULT_ACCEPTED  # the operator's call
    assert core.mode == "return" and core.ret.start_ne == (50.0, 20.0)


def test_the_return_item_must_be_the_last_and_round_trips_through_a_mission_file(tmp_path):
    core, gcs = AutopilotCore(AutopilotConfig(), GEO, KEY), MavlinkCodec(255, 190, KEY, 1)
    wps = [M.waypoint(0, *GEO.to_geodetic(n, e), 20.0) for n, e in LEGS]
    assert upload(core, gcs, M.renumber([wps[0], M.return_to_launch(0), wps[1]])) == R.MAV_MISSION_INVALID_SEQUENCE
    assert "must be the last item" in core.server.last_result
    items = M.renumber([*wps, M.return_to_launch(0)])
    assert M.read_wpl(M.write_wpl(tmp_path / "m.waypoints", items)) == items
    assert upload(core, gcs, items) == R.MAV_MISSION_ACCEPTED and core.server.return_seq == 3


def test_the_stored_way_home_is_taken_up_by_a_restarted_autopilot():
    core, gcs = AutopilotCore(AutopilotConfig(), GEO, KEY), MavlinkCodec(255, 190, KEY, 1)
    core.on_nav(nav_at(0.0, 1.0, 2.0))
    command(core, gcs, R.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    core.control(0.1)
    core.on_nav(nav_at(0.2, 60.0, 30.0, 15.0))
    command(core, gcs, R.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    core.control(0.3)
    again = AutopilotCore(AutopilotConfig(), GEO, KEY)
    again.restore(core.storage())
    again.on_nav(nav_at(0.4, 60.0, 30.0, 15.0))
    again.control(0.4)
    assert again.mode == "return" and again.home_ne == (1.0, 2.0) and again.ret == core.ret


# ---------------------------------------------------------------------- the battery failsafes
def test_battery_samples_act_after_battery_age_s_and_the_way_home_costs_the_mean_power_times_its_time():
    cfg = AutopilotConfig(battery_return_reserve_pct=20.0, return_energy_margin=1.5, cruise_speed_mps=1.2)
    watch = BatteryWatch(cfg)
    for k in range(100):  # 1 Hz, 360 W: 0.1 Wh per second
        watch.add(sample(0.1 * k), float(k))
    assert watch.check(1.9, True, 100.0) is None and watch.aged is None  # stamped 0 s, acted on at 2 s
    watch.check(2.0, True, 100.0)
    assert watch.aged_t == 0.0 and watch.base == (0.0, 0.0) and watch.mean_power_w() is None
    watch.advance(2.0 + MIN_POWER_WINDOW_S + 10.0)
    assert watch.aged_t == 40.0 and watch.mean_power_w() == pytest.approx(360.0)
    # 1200 m home at 1.2 m/s: 1000 s at 360 W = 100 Wh, x 1.5
    assert watch.return_wh(1200.0) == pytest.approx(150.0)
    assert watch.check(42.0, True, 60.0) is None  # 96 % left, 7.5 Wh home: 88.5 % after
    fs = watch.check(42.0, True, 600.0)  # 75 Wh home: 96 - 75 = 21 % ... not yet
    assert fs is None
    fs = watch.check(42.0, True, 640.0)  # 80 Wh home: 16 % after
    assert fs.action == "return" and fs.text == "battery 96.0 % - 80.0 Wh back < 20 %: returning"
    # The way up: from 120 m at 0.12 m/s it takes 1000 s, longer than 60 m of transit; at depth it comes on top.
    assert watch.return_wh(60.0, depth_m=120.0) == pytest.approx(150.0)
    assert watch.return_wh(1200.0, depth_m=60.0) == pytest.approx(150.0)  # 500 s up, within the 1000 s transit
    deep = BatteryWatch(cfg.model_copy(update={"return_depth_m": 30.0}))
    assert deep.return_s(1200.0, 120.0) == pytest.approx(1000.0 + 250.0)  # the transit, then up from 30 m
    assert watch.check(42.0, True, 60.0, depth_m=100.0).text == "battery 96.0 % - 125.0 Wh back < 20 %: returning"


def test_the_abort_comes_before_the_return_and_their_thresholds_are_checked():
    watch = BatteryWatch(AutopilotConfig(battery_abort_pct=10.0, battery_return_pct=30.0))
    watch.add(sample(75.0), 0.0)
    assert watch.check(2.0, True, 10.0).action == "return"
    assert watch.check(2.0, True, None) is None  # no home: nothing to return to
    watch.add(sample(95.0), 1.0)
    fs = watch.check(3.0, True, None)
    assert fs.action == "abort" and fs.text == "battery 5.0 % < 10 %: surfacing"
    with pytest.raises(ValidationError, match="battery_return_pct .* must be above battery_abort_pct"):
        AutopilotConfig(battery_abort_pct=30.0, battery_return_pct=20.0)


def test_battery_status_carries_the_time_left_at_the_missions_mean_power_and_the_charge_state():
    core, gcs = started_core(battery_return_pct=30.0, battery_abort_pct=10.0)
    for k in range(61):  # 360 W from a 100 Wh pack: 0.1 Wh a second
        core.on_battery(sample(0.1 * k), float(k))
        core.on_nav(nav_at(float(k), 1.0, 1.0, 5.0))
        core.control(float(k))
    status = of_type(gcs.parse(core.heartbeat_frames(60.0)), "BATTERY_STATUS")[0]
    assert status.battery_remaining == 94 and status.charge_state == R.MAV_BATTERY_CHARGE_STATE_OK
    assert status.time_remaining == round(94.0 * 3600 / 360.0)  # 94 Wh left at 360 W
    watch = core.watch
    assert watch.charge_state(sample(75.0), False) == R.MAV_BATTERY_CHARGE_STATE_LOW  # under battery_return_pct
    assert watch.charge_state(sample(50.0), True) == R.MAV_BATTERY_CHARGE_STATE_LOW  # on a battery return
    assert watch.charge_state(sample(95.0), False) == R.MAV_BATTERY_CHARGE_STATE_CRITICAL  # under battery_abort_pct
    assert BatteryWatch(core.cfg).time_remaining_s(sample(1.0)) == 0  # no mean power yet: no estimate


# ---------------------------------------------------------------------- on the simulated UUV
def test_a_mission_ending_with_return_to_launch_completes_at_home_on_the_surface():
    world = flat_world(seed=5)
    core, gcs = started_core(tail=[M.return_to_launch(0)])
    try:
        log, events = fly(world, core, gcs, 600, until=lambda c: c.mode == "complete")
        tail, _ = fly(world, core, gcs, 30)
    finally:
        world.close()
    reached = [m.seq for m in events if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [1, 2, 3, 4] and core.mode == "complete" and core.status()["mission_complete"]
    returning = [(p, seq) for _, p, _, seq, mode in log if mode == "return"]
    assert returning and all(seq == 4 for _, seq in returning)  # MISSION_CURRENT: the return item
    assert core.home_ne == pytest.approx((0.0, 0.0), abs=1.0)  # where it was armed
    home_at = next(p for p, _ in returning if math.dist(p[:2], core.home_ne) <= core.cfg.acceptance_radius_m)
    assert home_at[2] > 5.0  # home while still rising (it rises at ~0.13 m/s, from 25 m) ...
    assert log[-1][1][2] < 0.5  # ... and the item done on the surface: the mission complete there
    assert math.dist(tail[-1][1][:2], core.home_ne) < core.cfg.hold_radius_m + 2 and tail[-1][1][2] < 0.5


def test_a_planned_survey_can_end_with_return_to_launch():
    spec = MissionSpec(area_north_m=(50, 150), area_east_m=(50, 100), return_home=True)
    plan, plain = plan_lawnmower(spec, GEO), plan_lawnmower(spec.model_copy(update={"return_home": False}), GEO)
    assert plan.items[:-1] == plain.items and plan.items[-1].command == R.MAV_CMD_NAV_RETURN_TO_LAUNCH
    assert plan.total_length_m - plain.total_length_m == pytest.approx(math.dist(plan.waypoints_ned[-1], (0.0, 0.0)))


def test_a_commanded_return_at_depth_keeps_its_depth_then_surfaces_at_home():
    world = flat_world(seed=6)
    core, gcs = started_core(return_depth_m=12.0)
    try:
        fly(world, core, gcs, 110)
        far = world.uuv_state().position.copy()
        assert math.dist(far[:2], (0.0, 0.0)) > 60.0
        assert command(core, gcs, R.MAV_CMD_NAV_RETURN_TO_LAUNCH)[0] == R.MAV_RESULT_ACCEPTED
        log, events = fly(world, core, gcs, 200, until=lambda c: c.ret.arrived)
        at_arrival = core.status()["home_reached_ns"]
        tail, _ = fly(world, core, gcs, 120)  # 12 m at ~0.13 m/s
    finally:
        world.close()
    texts = [m.text for m in events if m.get_type() == "STATUSTEXT"]
    assert texts == ["home reached: holding on the surface"] and core.mode == "return"
    assert at_arrival == 0  # home, but still at 12 m
    surfaced = next(t for t, p, *_ in tail if p[2] < 0.5)
    assert core.status()["home_reached_ns"] == pytest.approx(surfaced * 1e9, abs=0.25e9)  # within a step or two
    near = [p for _, p, *_ in log if 10.0 < math.dist(p[:2], core.home_ne) < 30.0]  # risen from 25 m by then
    assert near and all(abs(p[2] - 12.0) < 1.5 for p in near)  # on its way home at 12 m
    assert min(p[2] for _, p, *_ in log) > 10.0
    assert math.dist(log[-1][1][:2], core.home_ne) <= core.cfg.acceptance_radius_m
    assert tail[-1][1][2] < 0.5  # surfaced at home


def test_the_battery_reserve_sends_the_uuv_home_at_a_data_time():
    """battery_return_reserve_pct on a 30 Wh pack: the first aged sample whose way home (its distance at that
    control step, the mean power since the mission's first sample) would leave less than the reserve."""
    world = flat_world(seed=7, uuv=UuvDynamics(power=UuvPower(battery_wh=30.0)))
    core, gcs = started_core(battery_return_reserve_pct=75.0)
    samples, steps, texts = fly_on_battery(world, core, gcs, 300)
    turned = next(((t, p) for t, mode, p in steps if mode == "return"), None)
    assert turned is not None and core.ret.reason == "battery" and texts[0].endswith("%: returning")
    assert texts[1:] == ["home reached: holding on the surface"]
    t, at = turned
    aged = [(ts, s) for ts, s in samples if ts + core.cfg.battery_age_s <= t + 1e-9]
    (t0, first), (t1, last) = aged[0], aged[-1]
    power = (last.consumed_wh - first.consumed_wh) * 3600 / (t1 - t0)
    way_s = max(math.dist(at[:2], core.home_ne) / core.cfg.cruise_speed_mps, at[2] / core.cfg.surfacing_rate_mps)
    need = power * way_s / 3600 * core.cfg.return_energy_margin
    assert last.remaining_pct - 100 * need / last.capacity_wh < 75.0  # hand-computed: under the reserve
    assert f"- {need:.1f} Wh back < 75 %" in texts[0]
    assert t1 - t0 >= MIN_POWER_WINDOW_S and 40.0 < t < 280.0


def test_a_run_ends_after_the_uuv_is_home_as_after_its_mission():
    """The simulator's end (services/sim/shell.py uuv_done): the mission's completion step, or the step a return
    found the UUV home on the surface."""
    from services.sim.shell import uuv_done

    assert uuv_done(msgs.AutopilotStatus(mode="return", return_reason="battery")) is None
    assert uuv_done(msgs.AutopilotStatus(mode="return", home_reached_ns=1_894_000_000_000)) == (1_894_000_000_000,
                                                                                                "UUV home")  # fmt: skip
    assert uuv_done(msgs.AutopilotStatus(mode="complete", mission_complete=True, mission_complete_ns=5)) == (
        5, "mission complete")  # fmt: skip


def test_a_battery_under_the_abort_threshold_overrides_a_return_on_command():
    core, gcs = AutopilotCore(AutopilotConfig(battery_abort_pct=10.0), GEO, KEY), MavlinkCodec(255, 190, KEY, 1)
    core.on_nav(nav_at(0.0, 0.0, 0.0))
    command(core, gcs, R.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    core.control(0.0)
    core.on_nav(nav_at(1.0, 40.0, 0.0, 8.0))
    assert command(core, gcs, R.MAV_CMD_NAV_RETURN_TO_LAUNCH)[0] == R.MAV_RESULT_ACCEPTED
    core.on_battery(sample(95.0), 1.0)
    core.control(1.0 + core.cfg.battery_age_s - 0.1)
    assert core.mode == "return"  # the sample is not acted on yet
    _, frames = core.control(1.0 + core.cfg.battery_age_s)
    assert core.mode == "abort" and core.hold_ne == (40.0, 0.0)
    assert [m.text for m in of_type(gcs.parse(frames), "STATUSTEXT")] == ["battery 5.0 % < 10 %: surfacing"]


def test_a_battery_sample_later_than_its_due_step_is_taken_and_counted():
    core = AutopilotCore(AutopilotConfig(battery_abort_pct=10.0), GEO, KEY)
    core.on_nav(nav_at(9.0, 0.0, 0.0))
    core.control(9.0)
    assert core.on_battery(sample(5.0), 7.5) and core.battery_late == 0  # due at 9.5: in time
    assert core.on_battery(sample(6.0), 6.0) and core.battery_late == 1  # due at 8.0, after the step at 9.0
    assert core.battery.consumed_wh == 6.0  # taken all the same (telemetry), acted on at the next step
    assert not core.on_battery(msgs.BatterySample(voltage_v=math.nan), 9.0) and core.battery_late == 1


def test_the_battery_watch_decides_by_the_newest_aged_sample_whatever_their_arrival_order():
    watch = BatteryWatch(AutopilotConfig(battery_abort_pct=10.0))
    watch.add(sample(50.0), 5.0)
    watch.add(sample(95.0), 4.0)  # came late
    assert watch.check(6.5, True, None).action == "abort" and watch.aged_t == 4.0  # only the 4.0 s one is due
    assert watch.check(7.0, True, None) is None and watch.aged_t == 5.0  # then the newer, 50 % left
    watch.add(sample(99.0), 3.0)  # older than the one acted on: ignored
    assert watch.check(20.0, True, None) is None and watch.aged.consumed_wh == 50.0


# ---------------------------------------------------------------------- rally points
def rally_items(*points_ne):
    return M.renumber([M.rally_point(0, *GEO.to_geodetic(n, e)) for n, e in points_ne])


def upload_rally(core, gcs, items):
    up = MissionUpload(gcs.mav, 1, items, M.RALLY_TYPE)
    out = gcs.pack(up.last)
    for _ in range(100):
        replies = gcs.parse(core.on_mavlink(out))
        out = b"".join(gcs.pack(n) for n in (up.on_message(m) for m in replies) if n is not None)
        if up.result is not None:
            return up.result
    raise AssertionError("rally upload did not finish")


def test_rally_points_upload_download_and_clear_beside_the_running_mission():
    core, gcs = started_core()
    version = core.server.version
    assert upload_rally(core, gcs, rally_items((100.0, 0.0), (-50.0, 30.0))) == R.MAV_MISSION_ACCEPTED
    assert core.server.rally_ne == [pytest.approx((100.0, 0.0), abs=0.02), pytest.approx((-50.0, 30.0), abs=0.02)]
    assert core.mode == "mission" and core.server.version == version  # the mission goes on
    listing = gcs.parse(core.on_mavlink(gcs.pack(gcs.mav.mission_request_list_encode(1, 1, M.RALLY_TYPE))))
    assert [(m.get_type(), m.count, m.mission_type) for m in listing] == [("MISSION_COUNT", 2, M.RALLY_TYPE)]
    item = gcs.parse(core.on_mavlink(gcs.pack(gcs.mav.mission_request_int_encode(1, 1, 1, M.RALLY_TYPE))))[0]
    assert item.command == R.MAV_CMD_NAV_RALLY_POINT and item.mission_type == M.RALLY_TYPE
    mission = gcs.parse(core.on_mavlink(gcs.pack(gcs.mav.mission_request_list_encode(1, 1, M.MISSION_TYPE))))[0]
    assert mission.count == len(core.server.items)  # the mission's own list, untouched
    wrong = [M.rally_point(0, *GEO.to_geodetic(9000.0, 0.0))]  # beyond limits.max_range_m
    assert upload_rally(core, gcs, wrong) == R.MAV_MISSION_INVALID_PARAM5_X and len(core.server.rally_ne) == 2
    assert upload_rally(core, gcs, [M.waypoint(0, 37.5, 129.5, 10.0)]) == R.MAV_MISSION_UNSUPPORTED
    too_many = rally_items(*[(float(k), 0.0) for k in range(core.cfg.limits.max_rally_points + 1)])
    assert upload_rally(core, gcs, too_many) == R.MAV_MISSION_NO_SPACE
    clear = gcs.parse(core.on_mavlink(gcs.pack(gcs.mav.mission_clear_all_encode(1, 1, M.RALLY_TYPE))))[0]
    assert clear.type == R.MAV_MISSION_ACCEPTED and core.server.rally_ne == [] and core.server.items


def test_a_return_goes_to_the_nearest_of_home_and_the_rally_points_and_keeps_them_across_a_restart():
    core, gcs = AutopilotCore(AutopilotConfig(), GEO, KEY), MavlinkCodec(255, 190, KEY, 1)
    upload_rally(core, gcs, rally_items((100.0, 0.0), (0.0, 100.0)))
    core.on_nav(nav_at(0.0, 0.0, 0.0))
    command(core, gcs, R.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    core.control(0.0)
    core.on_nav(nav_at(0.1, 20.0, 70.0, 10.0))  # 73 m from home, 36 m from rally point 1
    command(core, gcs, R.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    assert core.ret.target == "rally point 1" and core.ret.target_ne == pytest.approx((0.0, 100.0), abs=0.02)
    assert core.status()["return_to"] == "rally point 1"
    command_int(core, gcs, R.MAV_CMD_DO_SET_HOME, 0, *GEO.to_geodetic(20.0, 60.0))  # home moved nearer
    assert core.ret.target == "home" and core.ret.target_ne == pytest.approx((20.0, 60.0), abs=0.02)
    core.control(0.1)
    again = AutopilotCore(AutopilotConfig(), GEO, KEY)
    again.restore(core.storage())
    again.on_nav(nav_at(0.2, 20.0, 70.0, 10.0))
    again.control(0.2)
    assert again.server.rally_ne == core.server.rally_ne and again.ret == core.ret


def test_the_way_homes_time_is_at_the_speed_over_ground_in_the_estimated_current():
    watch = BatteryWatch(AutopilotConfig(cruise_speed_mps=1.2))
    north = (100.0, 0.0)  # the way home points north
    assert watch.ground_speed(north, None) == 1.2 and watch.ground_speed((0.0, 0.0), (0.5, 0.0)) == 1.2
    assert watch.ground_speed(north, (0.3, 0.0)) == pytest.approx(1.5)  # with it
    assert watch.ground_speed(north, (-0.3, 0.0)) == pytest.approx(0.9)  # against it
    assert watch.ground_speed(north, (0.0, 0.6)) == pytest.approx(math.sqrt(1.44 - 0.36))  # crabbing across it
    assert watch.ground_speed(north, (0.0, 1.5)) == pytest.approx(0.12)  # cannot hold the way: a tenth
    assert watch.return_s(1200.0, 0.0, 0.9) == pytest.approx(1333.33, abs=0.01)


@pytest.mark.parametrize(("current", "returns"), [((-0.3, 0.0), False), ((0.3, 0.0), True), (None, False)])
def test_a_head_current_on_the_way_home_brings_the_reserves_return_forward(current, returns):
    """600 m north of home at 360 W, 97-96 % of 100 Wh left once the mean power is known (after 30 s), reserve 20 %:
    home at 1.2 m/s costs 75 Wh (22-21 % after); with 0.3 m/s setting south (home-going) 60 Wh; against it (north)
    100 Wh: return at the first estimate."""
    core, gcs = started_core(battery_return_reserve_pct=20.0, cruise_speed_mps=1.2)
    core.on_nav(nav_at(0.0, 0.0, 0.0))
    core.control(0.0)  # home here
    for k in range(1, 43):
        core.on_battery(sample(0.1 * (k - 1)), float(k - 1))
        core.on_nav(dataclasses.replace(nav_at(float(k), 600.0, 0.0), current=current))
        _, frames = core.control(float(k))
        if core.mode != "mission":
            break
    assert (core.mode == "return") == returns
    if returns:
        assert core.ret.reason == "battery" and k == 2 + MIN_POWER_WINDOW_S  # the sample at 30 s, aged 2 s
        assert [m.text for m in of_type(gcs.parse(frames), "STATUSTEXT")] == ["battery 97.0 % - 100.0 Wh back < 20 %: returning"]


def test_the_autopilot_takes_the_current_from_a_pose_that_carries_one():
    from services.uuv_autopilot.__main__ import nav_state

    pose = msgs.NavPose()
    pose.pose.orientation.w = 1.0
    assert nav_state(pose).current is None  # a filter without current states (v1, or water track off)
    pose.current.x, pose.current.y = 0.2, -0.1
    pose.current_covariance.extend([0.01, 0.0, 0.0, 0.01])
    assert nav_state(pose).current == (0.2, -0.1)
