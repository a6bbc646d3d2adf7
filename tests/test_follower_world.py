"""The USV follower on the simulator's physics: trails the UUV through a short survey, holds without fixes,
seeks the UUV from its uuv_status packets where there are no fixes."""

import dataclasses
import math

import numpy as np
import pytest

from coopnav import uuv_status
from coopnav.control import Pid
from services.sim.config import VehicleStart
from services.usv_follower.config import FollowerConfig
from services.usv_follower.core import FollowerCore
from services.usv_follower.tracker import Fix, Reported
from tests.autonomy_world import flat_world, uuv_altitude, uuv_nav
from tests.test_autopilot_world import started_core

USBL_MAX_RANGE_M = 300.0


class Run:
    """World + follower (+ optionally the UUV autopilot), sensors from truth with Table-1-like noise."""

    def __init__(self, seed, autopilot=True, usv_start=None, **cfg):
        overrides = {"usv_start": usv_start} if usv_start else {}
        self.world = flat_world(seed=seed, **overrides)
        self.core = FollowerCore(FollowerConfig(**cfg))
        self.uuv = started_core() if autopilot else None
        self.rng = np.random.default_rng(seed)
        self.uuv_cmd, self.usv_cmd = [0.0, 0.0, 0.0], [0.0, 0.0]
        self.log = []

    def run(self, seconds, fixes=True, uuv_position=None, uuv_velocity=(0.0, 0.0), status_every_s=None):
        """status_every_s: the UUV's uuv_status packet (its estimate: truth + 3 m north) every so often,
        delivered 0.5 s later (modem latency + propagation)."""
        w, f = self.world, self.core
        in_transit = []
        for k in range(int(seconds * w.config.physics_hz)):
            t, s = w.time_s, w.usv_state()
            if self.uuv and k % 5 == 0:
                ap, _ = self.uuv
                ap.on_nav(uuv_nav(w))
                ap.on_dvl(True, uuv_altitude(w))
                self.uuv_cmd, _ = ap.control(t)
            if k % 10 == 0:  # GNSS 5 Hz
                f.on_gnss(t, *(s.position[:2] + self.rng.normal(0, 0.036, 2)))
            if k % 5 == 0:  # AHRS 10 Hz
                roll, pitch, yaw = s.rpy
                f.on_ahrs(yaw + self.rng.normal(0, 1e-3), float(s.omega_body[2]), roll, pitch)
            u = uuv_position(t) if uuv_position else w.uuv_state().position
            if status_every_s and k % int(status_every_s * w.config.physics_hz) == 0:
                packet = uuv_status.pack(uuv_status.UuvStatus(
                    0, 0, 1, int(round(t * 1000)), u[0] + 3.0, u[1], u[2], None,
                    math.atan2(uuv_velocity[1], uuv_velocity[0]), math.hypot(*uuv_velocity)))  # fmt: skip
                in_transit.append((t + 0.5, packet))
            while in_transit and in_transit[0][0] <= t:
                delivered, packet = in_transit.pop(0)
                f.on_status(delivered, uuv_status.unpack(packet))
            slant = float(np.linalg.norm(np.asarray(u) - s.position))
            if fixes and k % 50 == 0 and slant <= USBL_MAX_RANGE_M:  # USBL 1 Hz, no fix beyond range
                noisy = np.asarray(u) + self.rng.normal(0, 0.3, 3)
                f.on_fix(Fix(t, *noisy, slant))
            if k % 5 == 0:
                self.usv_cmd = f.control(t)
                self.log.append((t, float(np.linalg.norm(np.asarray(u)[:2] - s.position[:2])), slant, f.state,
                                 f.speed_sp, s.position[:2].copy()))  # fmt: skip
            w.step(self.uuv_cmd, self.usv_cmd)
        return self

    def close(self):
        self.world.close()


@pytest.fixture(scope="module")
def survey():
    run = Run(seed=5).run(230)
    yield run
    run.close()


def test_follower_keeps_the_uuv_in_usbl_range_through_a_survey(survey):
    cfg, f = survey.core.cfg, survey.core
    assert survey.uuv[0].mode == "complete"  # the UUV finished its lawn-mower
    assert max(slant for _, _, slant, *_ in survey.log) < USBL_MAX_RANGE_M
    settled = [h for t, h, *_ in survey.log if t > 20]
    assert max(settled) < cfg.standoff_m + 10.0  # trails at the standoff through the turns
    assert f.time_in_range_s == pytest.approx(f.time_total_s, abs=0.2)
    assert f.time_total_s == pytest.approx(230, abs=0.5)


def test_distance_sailed_matches_the_true_track(survey):
    track = np.array([p for *_, p in survey.log])
    true_length = float(np.sum(np.linalg.norm(np.diff(track, axis=0), axis=1)))
    assert true_length > 150
    assert survey.core.distance_sailed_m == pytest.approx(true_length, rel=0.05)


def test_follower_closes_a_large_gap_smoothly_and_settles_at_the_standoff():
    """Fake fix stream: a UUV 100 m deep, 180 m away, cruising east at 0.8 m/s."""
    run = Run(seed=6, autopilot=False)

    def uuv(t):
        return (150.0, 100.0 + 0.8 * t, 100.0)

    run.run(300, uuv_position=uuv)
    run.close()
    cfg = run.core.cfg
    speeds = [sp for *_, sp, _ in run.log]
    assert max(abs(b - a) for a, b in zip(speeds, speeds[1:], strict=False)) <= cfg.max_accel_mps2 * 0.1 + 1e-9
    assert max(speeds) <= cfg.max_speed_mps
    final = [h for t, h, *_ in run.log if t > 240]
    assert all(abs(h - cfg.standoff_m) < 5.0 for h in final)
    assert max(slant for _, _, slant, *_ in run.log) < USBL_MAX_RANGE_M


def test_a_lateral_offset_keeps_the_usv_beside_the_uuv_track():
    """For range-only (OWTT) aiding: the USV 60 m to starboard of a UUV cruising east, i.e. south of it."""
    run = Run(seed=6, autopilot=False, lateral_offset_m=60.0)

    def uuv(t):
        return (150.0, 100.0 + 0.8 * t, 100.0)

    run.run(300, uuv_position=uuv)
    run.close()
    final = [(t, p) for t, *_, p in run.log if t > 240]
    assert all(abs(p[0] - (150.0 - 60.0)) < 5.0 for _, p in final)  # on the line 60 m south of the track
    assert all(abs((100.0 + 0.8 * t - p[1]) - run.core.cfg.standoff_m) < 6.0 for t, p in final)  # trailing by the standoff
    with pytest.raises(ValueError, match="lateral_offset_m"):
        FollowerConfig(lateral_offset_m=140.0)


def test_a_weave_takes_the_usv_across_the_uuv_track_and_back():
    """lateral_weave_period_s: between 60 m to starboard and 60 m to port of a UUV cruising east, every 300 s."""
    run = Run(seed=6, autopilot=False, lateral_offset_m=60.0, lateral_weave_period_s=300.0)

    def uuv(t):
        return (150.0, 100.0 + 0.8 * t, 100.0)

    run.run(700, uuv_position=uuv)
    run.close()
    settled = [(t, 150.0 - p[0], 100.0 + 0.8 * t - p[1]) for t, *_, p in run.log if t > 150]
    cross = np.array([c for _, c, _ in settled])  # starboard of east is south
    wanted = np.array([60.0 * math.sin(2 * math.pi * t / 300.0) for t, _, _ in settled])
    assert cross.max() > 50.0 and cross.min() < -50.0  # both sides of the track
    assert np.corrcoef(cross, wanted)[0, 1] > 0.9  # in step with the weave (the pursuit lags it a little)
    assert all(0.0 < behind < run.core.cfg.standoff_m + 5.0 for *_, behind in settled)  # keeps up along-track
    with pytest.raises(ValueError, match="lateral_weave_period_s 100 s"):  # 3.8 m/s across: cannot keep up
        FollowerConfig(lateral_offset_m=60.0, lateral_weave_period_s=100.0)
    with pytest.raises(ValueError, match="set lateral_offset_m"):
        FollowerConfig(lateral_weave_period_s=300.0)


def test_follower_holds_position_when_fixes_stop():
    run = Run(seed=7).run(60)
    in_range = run.core.time_in_range_s
    run.run(80, fixes=False)
    run.close()
    f, cfg = run.core, run.core.cfg
    assert f.state == "hold" and f.hold_ne is not None
    after = [(t, p) for t, _, _, state, _, p in run.log if t > 60 + cfg.fix_timeout_s + 15]
    assert max(math.dist(p, f.hold_ne) for _, p in after) < cfg.hold_radius_m + 3.0
    assert f.time_in_range_s == pytest.approx(in_range + cfg.in_range_fix_age_s, abs=1.1)
    assert f.status(140.0)["fix_age_s"] > 70


def out_of_range_uuv(t):
    """A UUV 100 m deep cruising east at 0.8 m/s, 370 m (slant) from the USV's start: beyond USBL range."""
    return (330.0, 100.0 + 0.8 * t, 100.0)


def test_a_usv_started_beyond_usbl_range_seeks_the_uuv_from_its_status_packets_until_fixes_come():
    run = Run(seed=8, autopilot=False).run(300, uuv_position=out_of_range_uuv, uuv_velocity=(0.0, 0.8), status_every_s=10)
    run.close()
    cfg = run.core.cfg
    states = [state for *_, state, _, _ in run.log]
    assert states[0] == "wait" and states[-1] == "follow"
    first_seek, first_follow = states.index("seek"), states.index("follow")
    assert first_seek < first_follow and "hold" not in states
    assert run.log[first_seek][0] == pytest.approx(0.5, abs=0.15)  # from the first packet's delivery
    assert run.log[first_follow][2] <= USBL_MAX_RANGE_M  # the first fix came as the USV entered range
    final = [h for t, h, *_ in run.log if t > 260]
    assert all(abs(h - cfg.standoff_m) < 5.0 for h in final)
    assert abs(run.core.status(300.0)["target_range_m"] - cfg.standoff_m) < 5.0  # following: the predicted fix


def test_without_status_seeking_a_usv_beyond_range_waits_where_it_started():
    run = Run(seed=8, autopilot=False, seek_on_status=False)
    start = run.world.usv_state().position[:2].copy()
    run.run(120, uuv_position=out_of_range_uuv, uuv_velocity=(0.0, 0.8), status_every_s=10)
    run.close()
    assert {state for *_, state, _, _ in run.log} == {"wait"}
    assert math.dist(run.log[-1][-1], start) < run.core.cfg.hold_radius_m


def test_when_fixes_stop_but_status_packets_come_the_usv_keeps_trailing_the_uuv():
    """Fixes lost (e.g. outside the transducer's cone) while the modem still works."""

    def uuv(t):
        return (150.0, 100.0 + 0.8 * t, 100.0)

    run = Run(seed=9, autopilot=False).run(200, uuv_position=uuv)
    run.run(200, fixes=False, uuv_position=uuv, uuv_velocity=(0.0, 0.8), status_every_s=10)
    run.close()
    cfg = run.core.cfg
    late = [(h, state) for t, h, _, state, *_ in run.log if t > 200 + cfg.fix_timeout_s + 1]
    assert {state for _, state in late} == {"seek"}
    assert max(h for h, _ in late) < cfg.standoff_m + 15.0  # the reported estimate is 3 m off, 10 s apart
    status = run.core.status(400.0)
    assert status["fix_age_s"] > 190 and 0.5 <= status["status_age_s"] <= 10.5  # one packet per 10 s


def test_status_packets_older_than_the_last_fix_or_the_timeout_are_not_sought():
    f = FollowerCore(FollowerConfig())
    f.on_gnss(0.0, 0.0, 0.0)
    f.on_ahrs(0.0, 0.0)
    f.on_fix(Fix(10.0, 100.0, 0.0, 30.0, 104.0))
    report = uuv_status.UuvStatus(0, 0, 1, 5_000, 50.0, 50.0, 30.0, None, 0.0, 1.0)
    f.on_status(5.5, report)  # its estimate (5 s) is older than the fix (10 s)
    f.control(30.0)
    assert f.state == "hold" and math.isnan(f.status(30.0)["target_range_m"])
    f.on_status(21.0, dataclasses.replace(report, time_ms=20_000))
    f.control(30.0)
    assert f.state == "seek"
    # steering to the report dead-reckoned 10 s on at 1 m/s north: (60, 50), the USV at (0, 0)
    assert f.status(30.0)["target_range_m"] == pytest.approx(math.hypot(60.0, 50.0))
    assert f.status(30.0)["horizontal_range_m"] == pytest.approx(100.0)  # still the last fix's
    f.control(20.0 + f.cfg.status_timeout_s + 0.1)
    assert f.state == "hold"
    f.on_status(22.0, dataclasses.replace(report, time_ms=19_000))  # reordered: older than the one held
    f.on_status(23.0, dataclasses.replace(report, north_m=math.nan))
    assert f.rejected_inputs == 2 and f.reported.t_s == 20.0


def test_a_status_estimate_time_is_the_latest_wrapped_ms_time_before_its_delivery():
    wrap_s = 2**32 / 1000  # the packet's uint32 ms clock wraps every ~49.7 days
    report = uuv_status.UuvStatus(0, 0, 1, 3_000, 10.0, 20.0, 30.0, None, math.pi / 2, 0.5)
    assert Reported.from_status(5.0, report).t_s == pytest.approx(3.0)
    assert Reported.from_status(wrap_s + 5.0, report).t_s == pytest.approx(wrap_s + 3.0)
    just_before_wrap = dataclasses.replace(report, time_ms=2**32 - 1_000)
    assert Reported.from_status(wrap_s + 1.0, just_before_wrap).t_s == pytest.approx(wrap_s - 1.0)
    r = Reported.from_status(5.0, report)
    assert r.predict(5.0, 10.0) == pytest.approx((10.0, 21.0))  # 2 s east at 0.5 m/s
    assert r.predict(100.0, 10.0) == pytest.approx((10.0, 25.0))  # capped at 10 s past the estimate


def test_bad_inputs_are_counted_not_used():
    f = FollowerCore(FollowerConfig())
    f.on_gnss(0.0, 0.0, 0.0)
    f.on_ahrs(0.0, 0.0)
    f.on_fix(Fix(1.0, math.nan, 0.0, 10.0, 10.0))
    f.on_fix(Fix(2.0, 30.0, 0.0, 10.0, 31.6))
    f.on_fix(Fix(2.0, 31.0, 0.0, 10.0, 31.6))  # duplicate time
    f.on_gnss(0.2, math.nan, 0.0)
    assert f.rejected_inputs == 3 and len(f.track.fixes) == 1
    assert all(math.isfinite(c) for c in f.control(2.5))


def test_pid_anti_windup():
    pid = Pid(kp=0.1, ki=1.0, out_min=-1, out_max=1, i_limit=5.0)
    for _ in range(100):
        pid.step(10.0, 0.1)  # saturated: the integral must not keep growing
    assert pid.integral < 20
    assert pid.step(-0.5, 0.1) < 1.0


def test_an_orbit_takes_the_usv_round_a_hovering_uuv_clockwise_once_per_period():
    """orbit_period_s: round a UUV that holds still (where a fixed offset has no course to be beside of)."""
    run = Run(seed=6, autopilot=False, lateral_offset_m=60.0, orbit_period_s=300.0)
    run.run(800, uuv_position=lambda t: (150.0, 100.0, 100.0))
    run.close()
    settled = [(t, p[0] - 150.0, p[1] - 100.0) for t, *_, p in run.log if t > 200]
    distance = np.array([math.hypot(n, e) for _, n, e in settled])
    bearing = np.unwrap([math.atan2(e, n) for _, n, e in settled])
    t = np.array([t for t, _, _ in settled])
    assert 40.0 < distance.min() and distance.max() < 75.0  # on a circle about the orbit radius
    rate = np.polyfit(t, bearing, 1)[0]  # rad/s, > 0 clockwise seen from above (north to east)
    assert rate == pytest.approx(2 * math.pi / 300.0, rel=0.05)
    assert bearing[-1] - bearing[0] > 1.5 * 2 * math.pi  # round it one and a half times and more in 600 s
    anticlockwise = FollowerCore(FollowerConfig(lateral_offset_m=60.0, orbit_period_s=-300.0))
    point, velocity = anticlockwise._beside((10.0, 20.0), (0.5, 0.0), 75.0)  # a quarter round from north: west
    assert point == pytest.approx((10.0, 20.0 - 60.0))
    assert velocity == pytest.approx((0.5 - 60.0 * 2 * math.pi / 300, 0.0), abs=1e-12)  # west of it, heading south
    calibrating = FollowerCore(FollowerConfig(lateral_offset_m=15.0, orbit_period_s=120.0, orbit_until_s=240.0))
    point, _ = calibrating._beside((10.0, 20.0), (1.0, 0.0), 30.0)  # a quarter round from north: east of it
    assert point == pytest.approx((10.0, 35.0))
    point, velocity = calibrating._beside((10.0, 20.0), (1.0, 0.0), 240.0)  # the orbit is over: 15 m to starboard
    assert point == pytest.approx((10.0, 35.0)) and velocity == pytest.approx((1.0, 0.0))
    point, _ = calibrating._beside((10.0, 20.0), (1.0, 0.0), 300.0)
    assert point == pytest.approx((10.0, 35.0))  # still beside, no longer going round (it would be south of it)
    with pytest.raises(ValueError, match="orbit_period_s 100 s"):  # 3.8 m/s round: cannot keep up
        FollowerConfig(lateral_offset_m=60.0, orbit_period_s=100.0)
    with pytest.raises(ValueError, match="set lateral_offset_m, and no lateral_weave_period_s"):
        FollowerConfig(lateral_offset_m=60.0, orbit_period_s=300.0, lateral_weave_period_s=300.0)


def test_a_station_is_kept_while_the_uuv_is_within_its_range_and_followed_from_beyond():
    """station_m: a UUV 60 m deep cruising east past the station at 0.8 m/s, out to 100 m, and back. Within
    station_range_m (60 m) the USV stays at the station, beyond it it follows; it returns at 90 % of the range."""
    station = (50.0, 30.0)
    run = Run(seed=8, autopilot=False, usv_start=VehicleStart(north_m=46.0, east_m=27.0), station_m=station,
              station_range_m=60.0)  # fmt: skip

    def uuv(t):
        return (50.0, 10.0 + 0.8 * min(t, 150.0) - 0.8 * max(0.0, t - 150.0), 60.0)

    run.run(260, uuv_position=uuv)
    run.close()
    cfg, log = run.core.cfg, run.log
    at = {round(t, 1): (state, p) for t, _, _, state, _, p in log}
    kept = [(state, p) for t, (state, p) in at.items() if t < 95]
    assert all(state == "station" for state, _ in kept)
    assert max(math.dist(p, station) for _, p in kept) < cfg.hold_radius_m + 2.0
    following = [(state, p) for t, (state, p) in at.items() if 105 <= t <= 205]  # beyond 60 m, then not yet at 54
    assert all(state == "follow" for state, _ in following)
    assert math.dist(at[200.0][1], station) > 40.0  # it went after the UUV
    assert all(state == "station" for t, (state, _) in at.items() if t >= 212)  # 54 m at 207.5 s: back
    assert run.core.target_range() == pytest.approx(math.dist(log[-1][-1], station), abs=0.5)
    with pytest.raises(ValueError, match="station_range_m"):
        FollowerConfig(station_m=(0.0, 0.0), station_range_m=300.0)
    with pytest.raises(ValueError, match="finite"):
        FollowerConfig(station_m=(math.nan, 0.0))
