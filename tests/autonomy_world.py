"""Drive the autonomy cores against the real simulator physics (services.sim.world.World), in-process.

Navigation is taken from ground truth here so the tests measure guidance and control
alone (in a run the autopilot steers by the INS estimate instead).
"""

from __future__ import annotations

import math

from services.sim.config import SimConfig, TerrainConfig
from services.sim.world import World
from services.uuv_autopilot.control import NavState

WATER_DEPTH_M = 45.0


def flat_world(seed: int = 1, **overrides) -> World:
    """A small flat-bottomed world (fast to build) with the default current and disturbances."""
    terrain = TerrainConfig(source="flat", size_m=700, cell_m=5, flat_depth_m=WATER_DEPTH_M,
                            origin_north_m=-200, origin_east_m=-200)  # fmt: skip
    return World(SimConfig(terrain=terrain, **overrides), seed=seed)


def uuv_nav(world: World) -> NavState:
    s = world.uuv_state()
    roll, pitch, yaw = s.rpy
    u, v, w = s.velocity_body
    return NavState(world.time_s, *s.position, roll, pitch, yaw, u, v, w, float(s.omega_body[2]))


def uuv_altitude(world: World) -> float:
    s = world.uuv_state()
    return float(world.terrain.depth_at(s.position[0], s.position[1]) - s.position[2])


def cross_track(p, a, b) -> tuple[float, float]:
    """(along-track, signed cross-track) of point p relative to the leg a -> b (m)."""
    alpha = math.atan2(b[1] - a[1], b[0] - a[0])
    dn, de = p[0] - a[0], p[1] - a[1]
    return dn * math.cos(alpha) + de * math.sin(alpha), -dn * math.sin(alpha) + de * math.cos(alpha)
