"""Simulator physics: buoyancy, draft, drag terminal velocity, depth holding."""

import numpy as np
import pytest

from services.sim import dynamics as dyn
from services.sim.config import SimConfig, TerrainConfig
from services.sim.world import World


def still_water_config() -> SimConfig:
    cfg = SimConfig(
        terrain=TerrainConfig(
            source="flat", size_m=300, flat_depth_m=120.0, origin_north_m=-150, origin_east_m=-150
        )
    )
    cfg.current.mean_mps = (0.0, 0.0, 0.0)
    cfg.current.variation_mps = 0.0
    cfg.usv.disturbance_std_n = 0.0
    return cfg


@pytest.fixture(scope="module")
def world():
    w = World(still_water_config(), seed=1)
    yield w
    w.close()


def run(world, seconds, uuv=(0, 0, 0), usv=(0, 0)):
    for _ in range(int(seconds * world.config.physics_hz)):
        world.step(uuv, usv)


def test_uuv_with_zero_thrust_floats_up_to_the_surface(world):
    world.place("uuv", 0.0, 0.0, 15.0)
    run(world, 5)
    assert world.uuv_state().velocity_map[2] < -0.05  # rising
    run(world, 295)
    cfg = world.config
    s = world.uuv_state()
    # Floating: buoyancy fraction = W/B, i.e. the hull just breaks the surface.
    assert world.uuv_buoyancy_fraction == pytest.approx(1.0 / (1.0 + cfg.uuv.buoyancy_margin), abs=2e-3)
    assert 0.0 < s.position[2] < cfg.uuv_geometry.diameter_m
    assert s.point(cfg.uuv_geometry.gnss.position_m)[2] < 0.0  # GNSS antenna above water
    assert abs(s.velocity_map[2]) < 0.01
    assert abs(s.rpy[0]) < 0.01 and abs(s.rpy[1]) < 0.01


def test_usv_floats_at_its_draft(world):
    run(world, 20)
    cfg = world.config
    expected = cfg.usv_geometry.mass_kg / (dyn.RHO_WATER * cfg.usv.waterplane_area_m2)
    assert world.usv_draft_m() == pytest.approx(expected, rel=0.01)
    assert abs(world.usv_state().velocity_map[2]) < 0.01


def test_uuv_terminal_surge_speed_matches_drag_model(world):
    world.place("uuv", 0.0, 0.0, 20.0)
    d = world.config.uuv
    u = 0.6
    heave_hold = world.config.uuv_geometry.mass_kg * dyn.GRAVITY * d.buoyancy_margin / d.max_thrust_n[2]
    run(world, 90, uuv=(u, u, heave_hold))
    expected = dyn.terminal_speed(2 * u * d.max_thrust_n[0], d.drag_linear[0], d.drag_quadratic[0])
    assert world.uuv_state().velocity_body[0] == pytest.approx(expected, rel=0.01)
    assert expected > 0.5


def test_usv_terminal_speed_matches_drag_model(world):
    world.place("usv", 0.0, 30.0, world.usv_state().position[2])
    d = world.config.usv
    run(world, 90, usv=(0.5, 0.5))
    expected = dyn.terminal_speed(2 * 0.5 * d.max_thrust_n[0], d.drag_linear[0], d.drag_quadratic[0])
    assert world.usv_state().velocity_body[0] == pytest.approx(expected, rel=0.01)


def test_uuv_holds_depth_when_vertical_thrust_balances_buoyancy(world):
    world.place("uuv", 50.0, 0.0, 30.0)
    cfg = world.config
    net_buoyancy = cfg.uuv_geometry.mass_kg * dyn.GRAVITY * cfg.uuv.buoyancy_margin
    run(world, 60, uuv=(0, 0, net_buoyancy / cfg.uuv.max_thrust_n[2]))
    assert world.uuv_state().position[2] == pytest.approx(30.0, abs=0.05)


def test_uuv_descends_at_heave_terminal_speed_under_more_thrust(world):
    world.place("uuv", 50.0, 0.0, 30.0)
    cfg = world.config
    d = cfg.uuv
    net_down = 0.8 * d.max_thrust_n[2] - cfg.uuv_geometry.mass_kg * dyn.GRAVITY * d.buoyancy_margin
    run(world, 30, uuv=(0, 0, 0.8))
    expected = dyn.terminal_speed(net_down, d.drag_linear[2], d.drag_quadratic[2])
    assert world.uuv_state().velocity_map[2] == pytest.approx(expected, rel=0.02)


def test_differential_thrust_turns_towards_the_weaker_side(world):
    world.place("uuv", 0.0, 0.0, 20.0)
    run(world, 10, uuv=(0.8, 0.2, 0.2))
    assert world.uuv_state().omega_body[2] > 0.05  # port stronger -> yaw to starboard (positive)


def test_thruster_first_order_lag():
    t = dyn.Thrusters([10.0], [(0, 0, 0)], [(1, 0, 0)], tau_s=0.5, reverse_efficiency=0.5)
    t.command([1.0])
    for _ in range(25):  # 0.5 s = one time constant
        t.step(0.02)
    assert t.thrust_n[0] == pytest.approx(10.0 * (1 - np.exp(-1)), rel=1e-6)
    t.command([-3.0])  # saturated, reverse efficiency
    for _ in range(1000):
        t.step(0.02)
    assert t.thrust_n[0] == pytest.approx(-5.0)


def test_uuv_driven_down_rests_on_the_seafloor(world):
    floor = world.terrain.depth_at(0.0, 0.0)
    world.place("uuv", 0.0, 0.0, floor - 8.0)
    run(world, 60, uuv=(0, 0, 1.0))
    s = world.uuv_state()
    assert floor - 0.3 < s.position[2] < floor  # on the bottom, hull half-height ~0.115 m
    assert abs(s.velocity_map[2]) < 0.01


def test_the_world_has_no_render_meshes_and_its_seafloor_still_collides_and_is_hit_by_rays(world):
    """pybullet's TinyRenderer is unloaded (World: a render mesh of every body cost 0.65 s of each start): asking
    for it again finds no such plugin (pybullet warns so), while collisions (above) and ray casts against the
    seafloor work as before. (pybullet's getVisualShapeData would spin forever on a world without it.)"""
    import pybullet as pb

    assert pb.loadPlugin("tinyRendererPlugin", physicsClientId=world.client) == -1
    floor = world.terrain.depth_at(10.0, -20.0)  # the flat seafloor at 120 m
    ranges = world.cast(np.array([10.0, -20.0, 5.0]), np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]]), 500.0)
    assert ranges == pytest.approx([floor - 5.0, (floor - 5.0) / 0.8], abs=1e-3)
