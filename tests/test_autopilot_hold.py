"""A waypoint's hold time (MAV_CMD_NAV_WAYPOINT param1): reached on arrival, held in sim time, then on; the
planned surface hold before a survey; a restarted autopilot holds on until the same time."""

import math

from coopnav import mission as M
from coopnav.mavlink import mavlink2
from coopnav.survey import MissionSpec, plan_lawnmower
from services.uuv_autopilot.config import AutopilotConfig
from services.uuv_autopilot.core import AutopilotCore
from services.uuv_autopilot.guidance import MissionExecutor
from services.uuv_autopilot.mission_server import Waypoint
from tests.autonomy_world import flat_world
from tests.test_autopilot_world import GEO, KEY, fly
from tests.test_mission_protocol import command, upload


def _executor(hold_s: float, second: bool = True) -> MissionExecutor:
    wps = [Waypoint(1, 0.0, 0.0, "depth", 0.0, 3.0, 0.0, hold_s)]
    if second:
        wps.append(Waypoint(2, 50.0, 0.0, "altitude", 20.0, 3.0, 0.0))
    return MissionExecutor(wps, (0.0, 0.0), 10.0, 5.0, 1.0)


def test_a_held_waypoint_is_reached_on_arrival_and_left_after_its_hold_time():
    ex = _executor(30.0)
    first = ex.update((0.5, 0.0), 100.0)
    assert first.reached == [1] and first.speed_mps == 0.0 and (first.vertical, first.vertical_m) == ("depth", 0.0)
    during = ex.update((0.6, 0.1), 129.9)
    assert during.reached == [] and during.speed_mps == 0.0 and ex.current.seq == 1 and not during.done
    after = ex.update((0.6, 0.1), 130.0)
    assert after.reached == [] and after.speed_mps == 1.0 and ex.current.seq == 2
    assert (after.vertical, after.vertical_m) == ("altitude", 20.0) and abs(after.course_rad) < 0.1  # north


def test_a_hold_at_the_last_waypoint_ends_the_mission_after_it():
    ex = _executor(10.0, second=False)
    assert ex.update((0.0, 0.0), 0.0).reached == [1] and not ex.done
    assert not ex.update((0.0, 0.0), 9.9).done
    assert ex.update((0.0, 0.0), 10.0).done and ex.done


def test_without_a_hold_time_the_waypoint_is_passed_at_once():
    ex = _executor(0.0)
    out = ex.update((0.5, 0.0), 0.0)
    assert out.reached == [1] and out.speed_mps == 1.0 and ex.current.seq == 2


def test_the_planned_survey_can_start_with_a_surface_hold():
    plain = plan_lawnmower(MissionSpec(), GEO).items
    held = plan_lawnmower(MissionSpec(surface_hold_s=60.0), GEO).items
    assert len(held) == len(plain) + 1 and all(it.param1 == 0.0 for it in plain if it.command == M.CMD_WAYPOINT)
    hold = held[1]
    assert (hold.command, hold.frame, hold.z, hold.param1) == (M.CMD_WAYPOINT, M.FRAME_RELATIVE_ALT, 0.0, 60.0)
    assert math.dist(GEO.to_ned(hold.x, hold.y), (0.0, 0.0)) < 1e-6
    assert [(it.x, it.y, it.z) for it in held[2:]] == [(it.x, it.y, it.z) for it in plain[1:]]


def _started(items):
    from coopnav.mavlink import MavlinkCodec

    core, gcs = AutopilotCore(AutopilotConfig(), GEO, KEY), MavlinkCodec(255, 190, KEY, 1)
    assert upload(core, gcs, M.renumber(items)) == mavlink2.MAV_MISSION_ACCEPTED
    assert command(core, gcs, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] == mavlink2.MAV_RESULT_ACCEPTED
    assert command(core, gcs, mavlink2.MAV_CMD_MISSION_START)[0] == mavlink2.MAV_RESULT_ACCEPTED
    return core, gcs


def test_the_uuv_holds_at_the_surface_then_dives_and_a_restart_holds_on_until_the_same_time():
    world = flat_world(seed=3)
    hold = M.waypoint(0, *GEO.to_geodetic(0.0, 0.0), 0.0, M.FRAME_RELATIVE_ALT, 3.0, hold_s=20.0)
    core, gcs = _started([M.change_speed(0, 1.0), hold, M.waypoint(0, *GEO.to_geodetic(40.0, 0.0), 20.0)])
    log, events = fly(world, core, gcs, 10.0)
    assert [m.seq for m in events if m.get_type() == "MISSION_ITEM_REACHED"] == [1]
    successor = AutopilotCore(AutopilotConfig(), GEO, KEY)
    successor.restore(core.storage())
    core.setpoints = []
    more, events = fly(world, successor, gcs, 9.5, shadow=core)  # to 19.5 s: still holding
    assert max(abs(a - b) for new, old in core.setpoints for a, b in zip(new, old, strict=True)) < 1e-9
    held = [(p, mode, seq) for _, p, _, seq, mode in log + more]
    assert all(math.hypot(p[0], p[1]) < 2.0 and p[2] < 1.0 and seq == 1 for p, _, seq in held), held[-1]
    after, events = fly(world, successor, gcs, 120.0, until=lambda c: c.mode == "complete")
    world.close()
    assert [m.seq for m in events if m.get_type() == "MISSION_ITEM_REACHED"] == [2]
    left = next(t for t, p, _, seq, _ in after if seq == 2)
    assert 19.5 <= left <= 20.2, left  # the hold ended at 20 s of sim time, restart or not
