"""AHRS headings are true (AhrsSample v2): on a projected map the simulator adds the meridian convergence to
the map heading, and every consumer (the navigation, the USV's USBL and follower) turns it back into the map's
axes; on the tangent plane nothing is turned, and a v1 sample (an older recording) is taken as map-referenced."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopnav.geoframe import ProjectedPlane, TangentPlane, TrueNorth
from coopnav.geometry import euler_to_quat, quat_to_euler, set_quat, turn_yaw
from coopnav.schemas import msgs
from services.sim.config import SimConfig
from services.sim.core import SimCore
from tests.test_sim_grid_crs import E_CM, N_37_5

WEST = ProjectedPlane("EPSG:32652", (E_CM - 220_000.0, N_37_5))  # 2.5 degrees west of the meridian: -1.53 deg


def test_turn_yaw_moves_the_heading_only():
    rng = np.random.default_rng(1)
    for _ in range(50):
        roll, pitch, yaw = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-3, 3)
        a = rng.uniform(-0.1, 0.1)
        r2, p2, y2 = quat_to_euler(np.array(turn_yaw(euler_to_quat(roll, pitch, yaw), a)))
        assert (r2, p2) == pytest.approx((roll, pitch), abs=1e-12)
        assert math.remainder(y2 - yaw - a, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


def test_true_north_turns_by_the_convergence_where_the_vehicle_is():
    tn = TrueNorth(WEST)
    gamma = WEST.convergence_rad(300.0, -200.0)
    assert math.degrees(gamma) == pytest.approx(-1.53, abs=0.02)
    assert tn.convergence(300.0, -200.0) == gamma
    assert tn.convergence(305.0, -203.0) == gamma  # within REUSE_M: kept
    assert tn.convergence(2000.0, 5000.0) == WEST.convergence_rad(2000.0, 5000.0)  # moved on: recomputed
    q_map = euler_to_quat(0.02, -0.01, 1.0)
    q_true = turn_yaw(q_map, gamma)
    assert np.allclose(TrueNorth(WEST).map_from_true(q_true, 300.0, -200.0), q_map, atol=1e-12)
    flat = TrueNorth(TangentPlane((37.5, 129.5)))
    assert flat.flat and flat.map_from_true(q_true, 300.0, -200.0) is q_true and flat.convergence(1e4, 1e4) == 0.0


def test_the_simulators_ahrs_heading_is_true_on_a_grid_map():
    """Same seed, same noise draws: the AHRS yaw on the grid map is the tangent plane's plus the convergence at
    each vehicle; roll and pitch are the same."""

    def ahrs(geo):
        core = SimCore(SimConfig(), seed=3, geo=geo)
        out = {}
        for _ in range(100):
            for o in core.step():
                if o.key.endswith("/sensors/ahrs"):
                    out.setdefault(o.key, []).append(quat_to_euler(np.array([o.msg.orientation.w, o.msg.orientation.x,
                                                                              o.msg.orientation.y, o.msg.orientation.z])))
        return out, core

    flat, _ = ahrs(TangentPlane((37.5, 129.5)))
    grid, core = ahrs(WEST)
    for key in ("uuv/sensors/ahrs", "usv/sensors/ahrs"):
        vehicle = key.split("/")[0]
        p = getattr(core.world, vehicle).state.position
        gamma = WEST.convergence_rad(float(p[0]), float(p[1]))
        assert len(grid[key]) > 10
        for (r0, p0, y0), (r1, p1, y1) in zip(flat[key], grid[key], strict=True):
            assert (r1, p1) == pytest.approx((r0, p0), abs=1e-12)
            assert math.remainder(y1 - y0 - gamma, 2 * math.pi) == pytest.approx(0.0, abs=1e-6)


def ahrs_msg(q, version: int) -> msgs.AhrsSample:
    m = msgs.AhrsSample(orientation_std_rad=0.002, angular_velocity_std=0.001)
    set_quat(m.orientation, q)
    m.header.stamp_ns = m.header.sample_ns = 1_000_000_000
    m.header.version = version
    return m


def test_the_navigation_takes_a_true_heading_into_the_map_and_a_v1_one_as_it_is():
    from services.uuv_nav.config import NavConfig
    from services.uuv_nav.ins import InsFrontEnd

    cfg = NavConfig()
    q_map = euler_to_quat(0.01, 0.02, 0.7)
    gamma = WEST.convergence_rad(0.0, 0.0)  # the filter is at the map origin before its first fix
    ins = InsFrontEnd(cfg, true_north=TrueNorth(WEST))
    ins.on_ahrs(ahrs_msg(turn_yaw(q_map, gamma), version=2))
    R_expected = euler_to_rot_of(q_map)
    assert np.allclose(ins._last_ahrs[0], R_expected, atol=1e-9)
    ins.on_ahrs(ahrs_msg(q_map, version=1))  # an older recording's sample: already in map axes
    assert np.allclose(ins._last_ahrs[0], R_expected, atol=1e-9)
    plane = InsFrontEnd(cfg, true_north=TrueNorth(TangentPlane((37.5, 129.5))))
    plane.on_ahrs(ahrs_msg(q_map, version=2))
    assert np.allclose(plane._last_ahrs[0], R_expected, atol=1e-12)


def euler_to_rot_of(q) -> np.ndarray:
    from coopnav.geometry import quat_to_rot

    return quat_to_rot(np.asarray(q, dtype=float))


def test_the_usvs_usbl_takes_the_true_heading_into_the_map_at_its_gnss_position():
    from collections import defaultdict
    from types import SimpleNamespace

    from coopnav.config import Scenario, ScenarioMeta, build_config
    from services.usv_usbl.__main__ import UsblService
    from services.usv_usbl.config import UsblServiceConfig

    sc = Scenario(scenario=ScenarioMeta(map_crs="EPSG:32652", map_crs_origin_m=WEST.origin_m))
    node = SimpleNamespace(config=build_config(UsblServiceConfig, sc, "usv_usbl"), scenario=sc, now_ns=0,
                           counters=defaultdict(int), count=lambda *a: None, warn_once=lambda *a: None,
                           publish=lambda *a, **k: None)  # fmt: skip
    svc = UsblService(node)
    g = msgs.GnssFix(valid=True)
    g.header.stamp_ns = 1_000_000_000
    g.position_map.x, g.position_map.y = 400.0, -300.0
    svc.on_gnss(g)
    q_map = euler_to_quat(0.03, -0.02, -2.0)
    svc.on_ahrs(ahrs_msg(turn_yaw(q_map, WEST.convergence_rad(400.0, -300.0)), version=2))
    stored = svc.core.attitude.at(1_000_000_000)
    assert np.allclose(quat_to_euler(stored), quat_to_euler(q_map), atol=1e-9)


def test_the_usvs_follower_steers_by_the_map_heading_of_a_true_ahrs():
    from services.usv_follower.__main__ import attitude_in_map

    q_map = euler_to_quat(0.03, -0.02, 2.5)
    gamma = WEST.convergence_rad(-150.0, 80.0)
    roll, pitch, yaw = attitude_in_map(ahrs_msg(turn_yaw(q_map, gamma), 2), TrueNorth(WEST), (-150.0, 80.0))
    assert (roll, pitch, yaw) == pytest.approx(quat_to_euler(q_map), abs=1e-9)
    assert attitude_in_map(ahrs_msg(q_map, 1), TrueNorth(WEST), (-150.0, 80.0)) == pytest.approx(quat_to_euler(q_map))
    plane = TrueNorth(TangentPlane((37.5, 129.5)))
    assert attitude_in_map(ahrs_msg(q_map, 2), plane, (0.0, 0.0)) == pytest.approx(quat_to_euler(q_map), abs=1e-12)
