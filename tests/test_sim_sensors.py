"""Simulator sensors: geometry against truth, noise statistics against Table 1, USBL range limit."""

import math

import numpy as np
import pytest

from coopnav.geometry import euler_to_rot, quat, quat_to_euler, vec, wrap_angle
from coopnav.profiles import profile
from services.sim.body import VehicleState
from services.sim.config import SimConfig, TerrainConfig
from services.sim.core import SimCore
from services.sim.sensors.noise import mount_rotation
from services.sim.sensors.usbl import usbl_geometry

FLAT_DEPTH = 60.0


def flat_core(sensor_profile="low-cost", depth=FLAT_DEPTH, **terrain) -> SimCore:
    t = dict(
        source="flat", size_m=800, cell_m=4.0, flat_depth_m=depth, origin_north_m=-400, origin_east_m=-400
    )
    t.update(terrain)
    return SimCore(SimConfig(terrain=TerrainConfig(**t)), seed=3, sensor_profile=sensor_profile)


@pytest.fixture(scope="module")
def core():
    c = flat_core()
    yield c
    c.close()


def moving_state(velocity=(1.0, 0.2, 0.1), yaw=0.3, position=(0.0, 0.0, 20.0)) -> VehicleState:
    R = euler_to_rot(0.0, 0.0, yaw)
    from coopnav.geometry import rot_to_quat

    return VehicleState(np.array(position), rot_to_quat(R), R, np.array(velocity), np.zeros(3), np.zeros(3),
                        np.zeros(3))  # fmt: skip


def test_dvl_altitude_equals_truth_over_flat_terrain(core):
    core.world.place("uuv", 10.0, 5.0, 25.0)
    msg = core.dvl.sample(core.world.uuv_state(), core.world)
    s = core.world.uuv_state()
    true_altitude = FLAT_DEPTH - s.point(core.config.uuv_geometry.dvl.position_m)[2]
    assert msg.bottom_lock
    assert msg.altitude_m == pytest.approx(true_altitude, abs=5 * core.noise.dvl.altitude_std_m)
    slant = true_altitude / math.cos(core.config.sensors.dvl_beam_angle_rad)
    assert list(msg.beam_ranges_m) == pytest.approx([slant] * 4, abs=1e-3)


def test_dvl_loses_bottom_lock_out_of_range():
    deep = flat_core(depth=300.0)
    try:
        msg = deep.dvl.sample(deep.world.uuv_state(), deep.world)
        assert not msg.bottom_lock
        assert math.isnan(msg.altitude_m) and math.isnan(msg.velocity.x)
        assert all(math.isnan(r) for r in msg.beam_ranges_m)
    finally:
        deep.close()


def test_mbes_points_lie_on_the_terrain_within_noise():
    c = SimCore(SimConfig(terrain=TerrainConfig(size_m=300, cell_m=2.0, origin_north_m=-150, origin_east_m=-150)),
                seed=5)  # fmt: skip
    try:
        c.world.place("uuv", 0.0, 0.0, 30.0, yaw=0.4)
        s = c.world.uuv_state()
        msg = c.mbes.sample(s, c.world)
        mount = c.config.uuv_geometry.mbes
        R_sm = s.R @ mount_rotation(mount)
        origin = s.point(mount.position_m)
        a, r = np.array(msg.beam_angles_rad), np.array(msg.ranges_m)
        assert len(r) == 256 and np.isfinite(r).all()
        points = origin + (np.stack([np.zeros_like(a), np.sin(a), np.cos(a)], 1) * r[:, None]) @ R_sm.T
        residual = points[:, 2] - c.terrain.depth_at(points[:, 0], points[:, 1])
        sm = c.config.sensors
        # Vertical error of a beam ~ range noise * cos + range * angle noise * sin (plus slope).
        assert np.median(np.abs(residual)) < 3 * (sm.mbes_range_std_m + r.max() * sm.mbes_angle_std_rad)
        assert np.abs(residual).max() < 1.0
        assert abs(np.degrees(a[0]) + 60) < 0.5 and abs(np.degrees(a[-1]) - 60) < 0.5
    finally:
        c.close()


def test_rays_skip_the_water_above_the_shallowest_floor_without_changing_a_range():
    c = SimCore(SimConfig(), seed=5)  # the survey terrain: real relief
    w, rng = c.world, np.random.default_rng(3)
    skipped = 0.0
    try:
        (n0, n1), (e0, e1) = w.terrain.north_extent, w.terrain.east_extent
        for _ in range(40):
            n, e = rng.uniform(n0, n1), rng.uniform(e0, e1)
            floor = w.terrain.depth_at_point(n, e)
            origin = np.array([n, e, max(floor - rng.choice([2.0, 25.0, 80.0]), 0.5)])
            dirs = c.mbes.dirs @ euler_to_rot(rng.normal(0, 0.1), rng.normal(0, 0.1), rng.uniform(-3, 3)).T
            late = w.cast(origin, dirs, 250.0)
            start = w._first_possible_hit(origin, dirs, np.full(len(dirs), 60.0))
            w._first_possible_hit = lambda o, d, end: np.zeros(len(d))  # every ray from its origin
            full = w.cast(origin, dirs, 250.0)
            del w._first_possible_hit
            assert np.array_equal(np.isfinite(late), np.isfinite(full))
            assert np.allclose(late[np.isfinite(late)], full[np.isfinite(full)], atol=1e-9)
            assert (start[np.isfinite(full)] <= full[np.isfinite(full)]).all()
            skipped += start.sum()
    finally:
        c.close()
    assert skipped > 0


def usbl_expected(c: SimCore) -> tuple[float, float, float]:
    uuv, usv = c.world.uuv_state(), c.world.usv_state()
    g_u, g_s = c.config.uuv_geometry, c.config.usv_geometry
    R_tm = usv.R @ mount_rotation(g_s.usbl_transceiver)
    rel = R_tm.T @ (uuv.point(g_u.usbl_transponder.position_m) - usv.point(g_s.usbl_transceiver.position_m))
    return usbl_geometry(rel)


def run_until_usbl(c: SimCore, max_steps=200):
    for _ in range(max_steps):
        for out in c.step():
            if out.key == "usv/sensors/usbl":
                return out.msg, c.now_ns
    raise AssertionError("no USBL measurement")


def test_usbl_range_and_angles_match_geometry_and_arrive_after_travel_time():
    c = flat_core(sensor_profile="high-cost")
    try:
        c.world.place("usv", 0.0, 0.0, c.world.usv_state().position[2], yaw=0.5)
        c.world.place("uuv", 120.0, 80.0, 40.0)
        msg, released_ns = run_until_usbl(c)
        # the measurement refers to the ping time; recompute the geometry there
        assert msg.valid
        n = c.noise.usbl
        rng_m, h, v = msg.slant_range_m, msg.horizontal_angle_rad, msg.vertical_angle_rad
        assert msg.header.sample_ns == 1_000_000_000
        travel_ns = msg.travel_time_s * 1e9
        assert msg.travel_time_s == pytest.approx(2 * rng_m / 1500.0, rel=1e-3)
        assert (
            msg.header.sample_ns + travel_ns
            <= released_ns
            < msg.header.sample_ns + travel_ns + c.world.dt * 1e9
        )
        # vehicles barely move in 0.1 s: compare with the geometry now, within noise + drift
        er, eh, ev = usbl_expected(c)
        assert rng_m == pytest.approx(er, abs=5 * n.range_std_m + 0.05)
        assert wrap_angle(h - eh) == pytest.approx(0.0, abs=5 * n.horizontal_angle_std_rad + 1e-3)
        assert v == pytest.approx(ev, abs=5 * n.vertical_angle_std_rad + 1e-3)
        assert ev > 0  # the UUV is below the transceiver: positive (down) elevation
    finally:
        c.close()


THERMOCLINE = [(0.0, 1525.0), (20.0, 1522.0), (60.0, 1495.0), (150.0, 1488.0)]


def first_usbl_through(**sensors):
    """The first USBL measurement of a high-cost flat core (seed 3, same noise draws whatever the water) with
    the UUV 144 m from the USV and 40 m down, and the geometry's (transceiver depth, transponder depth)."""
    from services.sim.config import SensorModels

    t = dict(source="flat", size_m=800, cell_m=4.0, flat_depth_m=FLAT_DEPTH, origin_north_m=-400, origin_east_m=-400)
    c = SimCore(SimConfig(terrain=TerrainConfig(**t), sensors=SensorModels(**sensors)), seed=3,
                sensor_profile="high-cost")  # fmt: skip
    try:
        c.world.place("usv", 0.0, 0.0, c.world.usv_state().position[2], yaw=0.5)
        c.world.place("uuv", 120.0, 80.0, 40.0)
        msg, _ = run_until_usbl(c)
        g_u, g_s = c.config.uuv_geometry, c.config.usv_geometry
        depths = (float(c.world.usv_state().point(g_s.usbl_transceiver.position_m)[2]),
                  float(c.world.uuv_state().point(g_u.usbl_transponder.position_m)[2]))  # fmt: skip
        return msg, usbl_expected(c)[0], depths
    finally:
        c.close()


def test_usbl_pings_travel_through_the_sound_speed_profile_and_range_with_the_speed_the_device_assumes():
    from coopnav.acoustic.sound_speed import SoundSpeedProfile

    plain, rng_m, (z_tx, z_tp) = first_usbl_through()
    water = SoundSpeedProfile(THERMOCLINE)
    slowness = water.mean_slowness(z_tx, z_tp)
    assert 1 / slowness == pytest.approx(1521.0, abs=3.0)  # warm surface water: faster than 1500 m/s
    # a device given the cast: the same range (noise draws and all), a shorter travel time
    cast, rng_cast, _ = first_usbl_through(usbl_sound_speed_profile=THERMOCLINE)
    assert cast.slant_range_m == pytest.approx(plain.slant_range_m, abs=1e-9) and rng_cast == pytest.approx(rng_m)
    assert cast.travel_time_s == pytest.approx(2 * rng_m * slowness, rel=1e-4)  # the vehicles move within a step
    assert plain.travel_time_s == pytest.approx(2 * rng_m / 1500.0, rel=1e-4)
    # a device that assumes 1500 m/s reads the faster water's time as a range ~1.4 % short
    believed, _, _ = first_usbl_through(usbl_sound_speed_profile=THERMOCLINE, usbl_assumed_sound_speed_mps=1500.0)
    short_m = plain.slant_range_m - believed.slant_range_m
    assert short_m == pytest.approx(rng_m * (1 - 1500.0 * slowness), abs=1e-3) and 1.5 < short_m < 3.0  # moved: 0.1 mm
    assert believed.travel_time_s == cast.travel_time_s and believed.horizontal_angle_rad == plain.horizontal_angle_rad
    with pytest.raises(ValueError, match=r"usbl_sound_speed_profile\s+Value error, sound-speed profile depths must strictly"):
        first_usbl_through(usbl_sound_speed_profile=[(10.0, 1500.0), (5.0, 1490.0)])


def test_no_usbl_fix_beyond_max_range():
    c = flat_core()
    try:
        c.world.place("usv", 0.0, 0.0, c.world.usv_state().position[2])
        c.world.place("uuv", 280.0, 120.0, 30.0)  # ~306 m slant range
        assert usbl_expected(c)[0] > 300.0
        msg, released_ns = run_until_usbl(c)
        assert not msg.valid and math.isnan(msg.slant_range_m)
        assert released_ns - msg.header.sample_ns >= 2 * 300.0 / 1500.0 * 1e9
    finally:
        c.close()


# ---------------------------------------------------------------------- noise statistics
N = 3000


def rel_std(samples, expected):
    return float(np.std(samples, ddof=1)) / expected


@pytest.mark.parametrize("name", ["low-cost", "high-cost"])
def test_noise_statistics_match_the_profile(core, name):
    p = profile(name)
    c = core
    c.uuv_ahrs.noise = p.ahrs
    c.dvl.noise, c.depth.noise, c.uuv_gnss.noise, c.usbl.noise = p.dvl, p.depth, p.gnss, p.usbl
    state = moving_state()
    world = c.world
    true_rpy = np.array(quat_to_euler(state.quat))
    ahrs = [c.uuv_ahrs.sample(state, 0.0) for _ in range(N)]
    rpy = np.array([quat_to_euler(quat(m.orientation)) for m in ahrs]) - true_rpy
    for axis in range(3):
        assert rel_std(rpy[:, axis], p.ahrs.orientation_std_rad) == pytest.approx(1.0, abs=0.1)
    gyro = np.array([vec(m.angular_velocity) for m in ahrs])
    acc = np.array([vec(m.linear_acceleration) for m in ahrs])
    for axis in range(3):
        assert rel_std(gyro[:, axis], p.ahrs.angular_velocity_std_rps) == pytest.approx(1.0, abs=0.1)
        assert rel_std(acc[:, axis], p.ahrs.linear_acceleration_std_mps2) == pytest.approx(1.0, abs=0.1)
    assert np.mean(acc[:, 2]) == pytest.approx(-9.81, abs=1e-2)  # specific force at rest: up

    dvl = [c.dvl.sample(state, world) for _ in range(N // 3)]
    v = np.array([vec(m.velocity) for m in dvl])
    sigma = c.dvl.velocity_std(float(np.linalg.norm(state.velocity_map)))
    assert sigma == pytest.approx(math.hypot(p.dvl.velocity_percent / 100 * np.linalg.norm(state.velocity_map),
                                             p.dvl.velocity_std_mps))  # fmt: skip
    for axis in range(3):
        assert rel_std(v[:, axis], sigma) == pytest.approx(1.0, abs=0.1)
    assert rel_std([m.altitude_m for m in dvl], p.dvl.altitude_std_m) == pytest.approx(1.0, abs=0.1)

    depth = [c.depth.sample(state).depth_m for _ in range(N)]
    assert rel_std(depth, p.depth.depth_std_m) == pytest.approx(1.0, abs=0.1)
    surfaced = moving_state(position=(0.0, 0.0, 0.1))
    gnss = np.array([vec(c.uuv_gnss.sample(surfaced).position_map) for _ in range(N)])
    for axis in range(2):
        assert rel_std(gnss[:, axis], p.gnss.position_std_m) == pytest.approx(1.0, abs=0.1)

    c.usbl.released(2**62)
    usv, uuv = moving_state(position=(0.0, 0.0, -0.3)), moving_state(position=(80.0, -40.0, 35.0))
    for k in range(N):
        c.usbl.ping(usv, uuv, k)
    fixes = c.usbl.released(2**62)
    ranges = [m.slant_range_m for m in fixes]
    assert rel_std(ranges, p.usbl.range_std_m) == pytest.approx(1.0, abs=0.1)
    assert rel_std([m.horizontal_angle_rad for m in fixes], p.usbl.horizontal_angle_std_rad) == pytest.approx(
        1, abs=0.1
    )
    assert rel_std([m.vertical_angle_rad for m in fixes], p.usbl.vertical_angle_std_rad) == pytest.approx(
        1, abs=0.1
    )


def test_ahrs_yaw_drifts_at_the_profile_rate(core):
    p = profile("low-cost")
    state = moving_state(yaw=0.0)
    t = 1000.0
    yaws = [quat_to_euler(quat(core.uuv_ahrs.sample(state, t).orientation))[2] for _ in range(400)]
    assert abs(np.mean(yaws)) == pytest.approx(p.ahrs.yaw_drift_rps * t, rel=0.02)
    assert core.usv_ahrs.drift_rps == 0.0  # USV heading is GNSS-aided by default


def test_ahrs_rate_output_carries_the_drift_bias_only_when_configured():
    """ahrs_rate_bias_matches_drift: the angular-rate output's mean yaw rate is the heading drift."""
    state = moving_state(yaw=0.4)
    N = 30000
    means = {}
    for on in (False, True):
        cfg = SimConfig(terrain=TerrainConfig(source="flat", size_m=800, cell_m=4.0, flat_depth_m=FLAT_DEPTH,
                                              origin_north_m=-400, origin_east_m=-400))  # fmt: skip
        cfg.sensors.ahrs_rate_bias_matches_drift = on
        c = SimCore(cfg, seed=3, sensor_profile="low-cost")
        try:
            rates = np.array([vec(c.uuv_ahrs.sample(state, 10.0).angular_velocity) for _ in range(N)])
            drift = c.uuv_ahrs.drift_rps
            # the sensor's z axis is along map z for a level vehicle (AHRS mounted level)
            R_sm = state.R @ c.uuv_ahrs.R_sb
            means[on] = (R_sm @ rates.mean(axis=0))[2]
        finally:
            c.close()
    sem = profile("low-cost").ahrs.angular_velocity_std_rps / math.sqrt(N)
    assert abs(means[False]) < 4 * sem
    assert means[True] == pytest.approx(drift, abs=4 * sem) and abs(drift) > 8 * sem


def test_gnss_valid_only_with_antenna_above_water(core):
    assert not core.uuv_gnss.sample(moving_state(position=(0.0, 0.0, 5.0))).valid
    fix = core.uuv_gnss.sample(moving_state(position=(0.0, 0.0, 0.1)))
    assert fix.valid and abs(fix.latitude_deg - 37.5) < 1e-3


def test_mbes_range_and_angle_noise_match_the_config(core):
    core.world.place("uuv", 0.0, 0.0, 30.0)
    s = core.world.uuv_state()
    mbes, sm = core.mbes, core.config.sensors
    height = FLAT_DEPTH - s.point(core.config.uuv_geometry.mbes.position_m)[2]
    true_ranges = height / np.cos(mbes.angles)  # level sensor over a flat floor
    pings = [mbes.sample(s, core.world) for _ in range(20)]
    range_err = np.concatenate([np.array(p.ranges_m) - true_ranges for p in pings])
    angle_err = np.concatenate([np.array(p.beam_angles_rad) - mbes.angles for p in pings])
    assert rel_std(range_err, sm.mbes_range_std_m) == pytest.approx(1.0, abs=0.1)
    assert rel_std(angle_err, sm.mbes_angle_std_rad) == pytest.approx(1.0, abs=0.1)
    assert abs(np.mean(range_err)) < 3 * sm.mbes_range_std_m / np.sqrt(len(range_err)) + 1e-3
