"""The autopilot flies the simulated UUV (services.sim World physics) through a short mission."""

import math

import pytest

from coopnav import mission as M
from coopnav.geoframe import TangentPlane
from coopnav.mavlink import MavlinkCodec, mavlink2
from services.uuv_autopilot.config import AutopilotConfig
from services.uuv_autopilot.core import AutopilotCore
from tests.autonomy_world import cross_track, flat_world, uuv_altitude, uuv_nav
from tests.test_mission_protocol import command, upload

KEY = bytes(range(32))
GEO = TangentPlane((37.5, 129.5))
LEGS = [(80.0, 0.0), (80.0, 35.0), (0.0, 35.0)]  # north, east (m): up, across, back
ALTITUDE = 20.0
CROSS_TRACK_TOLERANCE_M = 1.5


def started_core(tail=(), **cfg):
    """An autopilot (AutopilotConfig(**cfg)) armed and started on LEGS at ALTITUDE, then the items `tail`."""
    core, gcs = AutopilotCore(AutopilotConfig(**cfg), GEO, KEY), MavlinkCodec(255, 190, KEY, 1)
    wps = [M.waypoint(0, *GEO.to_geodetic(n, e), ALTITUDE) for n, e in LEGS]
    assert upload(core, gcs, M.renumber([M.change_speed(0, 1.0), *wps, *tail])) == mavlink2.MAV_MISSION_ACCEPTED
    assert command(core, gcs, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] == mavlink2.MAV_RESULT_ACCEPTED
    assert command(core, gcs, mavlink2.MAV_CMD_MISSION_START)[0] == mavlink2.MAV_RESULT_ACCEPTED
    return core, gcs


def fly(world, core, gcs, seconds, until=lambda core: False, shadow=None):
    """Step physics at 50 Hz and the autopilot at 10 Hz; returns the log and MAVLink events. shadow: another
    core fed the same inputs, whose setpoints are appended to shadow.setpoints beside core's (not flown)."""
    log, events, setpoints = [], [], [0.0, 0.0, 0.0]
    for k in range(int(seconds * world.config.physics_hz)):
        if k % 5 == 0:
            for c in (core, shadow) if shadow is not None else (core,):
                c.on_nav(uuv_nav(world))
                c.on_dvl(True, uuv_altitude(world))
            setpoints, frames = core.control(world.time_s)
            if shadow is not None:
                shadow.setpoints.append((setpoints, shadow.control(world.time_s)[0]))
            events += gcs.parse(frames)
            s = world.uuv_state()
            log.append((world.time_s, s.position.copy(), uuv_altitude(world), core.current_seq(), core.mode))
            if until(core):
                break
        world.step(setpoints)
    return log, events


def fly_on_battery(world, core, gcs, seconds):
    """Physics at 50 Hz, the battery monitor at 1 Hz, the autopilot at 10 Hz. Returns the samples [(t, sample)],
    the control steps [(t, mode, position (3,))] and the STATUSTEXTs."""
    samples, steps, texts, setpoints = [], [], [], [0.0, 0.0, 0.0]
    try:
        for k in range(int(seconds * world.config.physics_hz)):
            t = world.time_s
            if k % 50 == 0 and k:
                samples.append((t, world.uuv_energy.battery()))
                core.on_battery(samples[-1][1], t)
            if k % 5 == 0:
                core.on_nav(uuv_nav(world))
                core.on_dvl(True, uuv_altitude(world))
                setpoints, frames = core.control(t)
                texts += [m.text for m in gcs.parse(frames) if m.get_type() == "STATUSTEXT"]
                steps.append((t, core.mode, world.uuv_state().position.copy()))
            world.step(setpoints)
    finally:
        world.close()
    return samples, steps, texts


@pytest.fixture(scope="module")
def mission_run():
    world = flat_world(seed=3)
    core, gcs = started_core()
    log, events = fly(world, core, gcs, 400, until=lambda c: c.mode == "complete")
    world.close()
    return core, log, events


def test_mission_completes_with_items_reached_in_order(mission_run):
    core, log, events = mission_run
    assert core.mode == "complete" and core.status()["mission_complete"]
    # the completion's sample time (the simulator ends the run a fixed time after it): the last step's
    completed_at = next(t for t, *_, mode in log if mode == "complete")
    assert log[-1][0] == completed_at and core.status()["mission_complete_ns"] == round(completed_at * 1e9)
    reached = [m.seq for m in events if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [1, 2, 3]
    assert log[-1][0] < 260  # ~215 m at ~1 m/s


def test_cross_track_error_within_tolerance(mission_run):
    _, log, _ = mission_run
    legs = [(0.0, 0.0), *LEGS]
    for i, (a, b) in enumerate(zip(legs, legs[1:], strict=False)):
        length = math.dist(a, b)
        on_leg = [cross_track(p[:2], a, b) for _, p, _, seq, _ in log if seq == i + 1]
        settled = [abs(e) for s, e in on_leg if 15.0 <= s <= length]  # after the turn onto the leg
        assert len(settled) > 20
        assert max(settled) < CROSS_TRACK_TOLERANCE_M, f"leg {i}: {max(settled):.2f} m"


def test_altitude_is_held(mission_run):
    _, log, _ = mission_run
    last_leg = [alt for _, _, alt, seq, _ in log if seq == 3]
    assert all(abs(a - ALTITUDE) < 1.0 for a in last_leg[len(last_leg) // 2 :])


def test_abort_surfaces_and_holds():
    world = flat_world(seed=4)
    core, gcs = started_core()
    fly(world, core, gcs, 40)
    assert world.uuv_state().position[2] > 4.0  # diving towards 20 m altitude
    result, _ = command(core, gcs, mavlink2.MAV_CMD_DO_FLIGHTTERMINATION, 1)
    assert result == mavlink2.MAV_RESULT_ACCEPTED
    abort_at = world.uuv_state().position[:2].copy()
    log, _ = fly(world, core, gcs, 120)
    world.close()
    assert core.mode == "abort"
    assert log[-1][1][2] < 0.5  # at the surface
    assert max(math.dist(p[:2], abort_at) for _, p, _, _, _ in log) < 25.0  # stopped and held near


def test_altitude_mode_descends_until_the_dvl_finds_the_seafloor():
    from services.uuv_autopilot.control import NavState, UuvController

    ctrl = UuvController(AutopilotConfig())
    nav = NavState(0, 0, 0, 2.0, 0, 0, 0, 1.0, 0, 0, 0)
    assert ctrl.vertical_target(nav, "altitude", 20.0, None) > nav.depth  # no lock yet: go down
    assert ctrl.vertical_target(nav, "altitude", 20.0, 50.0) == pytest.approx(32.0)  # 2 m + (50 - 20)
    ctrl.depth_sp = 32.0
    assert ctrl.vertical_target(nav, "altitude", 20.0, None) == pytest.approx(32.0)  # lock lost: keep target
    assert ctrl.vertical_target(nav, "altitude", 2.0, 5.0) == pytest.approx(3.0)  # never below min_altitude 4 m


def test_a_restarted_autopilot_takes_up_its_stored_mission_and_completes_it(tmp_path):
    """The process dies on the second leg; its successor reads what it stored and flies on along the
    same leg (as a vehicle keeping its mission in storage). Started afresh, it would leave the UUV idle."""
    from coopnav import runstate
    from services.uuv_autopilot import storage

    world = flat_world(seed=3)
    core, gcs = started_core()
    _, events = fly(world, core, gcs, 400, until=lambda c: c.current_seq() == 2 and c.nav.east > 10.0)
    assert [m.seq for m in events if m.get_type() == "MISSION_ITEM_REACHED"] == [1]
    fly(world, core, gcs, 0.1)  # on to the next control step: the successor's first step comes after the last
    path = tmp_path / "state" / "uuv_autopilot.json"
    runstate.write_atomic(path, storage.encode(core.storage(), "test/seed 3"))

    stored, why = runstate.read(path, "test/seed 3", storage.decode)
    assert why == "" and runstate.read(path, "test/seed 4", storage.decode) == (None, f"state {path} is another run's")
    afresh = AutopilotCore(AutopilotConfig(), GEO, KEY)
    afresh.on_nav(uuv_nav(world))
    assert afresh.control(world.time_s)[0] == [0.0, 0.0, 0.0] and afresh.mode == "idle"
    successor = AutopilotCore(AutopilotConfig(), GEO, KEY)
    successor.restore(stored)
    # The old core, still running beside it on the same inputs: the successor commands what it would have,
    # its controller included. From zero (a stored file without it) the depth setpoint restarted at the
    # depth there and the integrators at zero: the descent stalled for ~8 s and lagged 1 m behind.
    from_zero = AutopilotCore(AutopilotConfig(), GEO, KEY)
    from_zero.restore({k: v for k, v in stored.items() if k != "controller"})  # as an older autopilot stored it
    from_zero.on_nav(uuv_nav(world))
    from_zero.on_dvl(True, uuv_altitude(world))
    zero_first = from_zero.control(world.time_s)[0]
    core.setpoints = []
    log, events = fly(world, successor, gcs, 30, shadow=core)
    assert max(abs(a - b) for new, old in core.setpoints for a, b in zip(new, old, strict=True)) < 1e-9
    assert max(abs(a - b) for a, b in zip(zero_first, core.setpoints[0][0], strict=True)) > 0.05
    assert from_zero.restored.endswith("controller from zero") and successor.restored.endswith("controller state")
    more_log, more_events = fly(world, successor, gcs, 400, until=lambda c: c.mode == "complete")
    log, events = log + more_log, events + more_events
    world.close()
    assert successor.restored.startswith("resumed from its state of") and successor.mode == "complete"
    assert [m.seq for m in events if m.get_type() == "MISSION_ITEM_REACHED"] == [2, 3]  # item 1 not again
    on_second_leg = [abs(cross_track(p[:2], LEGS[0], LEGS[1])[1]) for _, p, _, seq, _ in log if seq == 2]
    assert len(on_second_leg) > 20 and max(on_second_leg) < CROSS_TRACK_TOLERANCE_M  # on along that leg


def test_stored_state_older_than_storage_max_gap_s_is_not_taken_up():
    core, _ = started_core()
    successor = AutopilotCore(AutopilotConfig(), GEO, KEY)
    successor.restore({**core.storage(), "t_s": 100.0})
    world = flat_world(seed=3)
    successor.on_nav(uuv_nav(world))
    successor.control(200.0)
    world.close()
    assert successor.mode == "idle" and not successor.server.waypoints
    assert successor.restored == "stored state of 100.00 s not used at 200.00 s of sim time"


def test_a_stored_mission_the_limits_now_refuse_leaves_the_restarted_autopilot_idle():
    core, _ = started_core()
    stored = core.storage()
    strict = AutopilotConfig.model_validate({"limits": {"max_range_m": 50.0}})  # its legs reach 87 m out
    successor = AutopilotCore(strict, GEO, KEY)
    successor.restore(stored)
    world = flat_world(seed=3)
    successor.on_nav(uuv_nav(world))
    assert successor.control(0.0)[0] == [0.0, 0.0, 0.0]
    world.close()
    assert successor.mode == "idle" and successor.restored.startswith("stored mission refused")


def test_an_unreadable_stored_controller_state_is_not_taken_up():
    core, _ = started_core()
    stored = core.storage()
    world = flat_world(seed=3)
    for bad in ({"integrals": [math.nan, 0.0, 0.0], "depth_sp": 3.0, "drift": 0.0, "had_lock": True},
                {"integrals": [0.1, 0.2], "depth_sp": 3.0, "drift": 0.0, "had_lock": True}, "junk"):
        successor = AutopilotCore(AutopilotConfig(), GEO, KEY)
        successor.restore({**stored, "controller": bad})
        successor.on_nav(uuv_nav(world))
        successor.control(0.0)
        assert successor.mode == "mission" and successor.restored.endswith("(its stored state is unreadable)")
        assert all(math.isfinite(i) for i in successor.ctrl.state()["integrals"])
    world.close()
