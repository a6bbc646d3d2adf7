"""The physics world: PyBullet DIRECT, fixed step, heightfield seafloor, UUV + USV.

Pure Python (no Zenoh): the autopilot and the tests step it directly.

    from services.sim.config import SimConfig
    from services.sim.world import World
    world = World(SimConfig(), terrain=None, seed=7)   # None -> the default survey terrain
    for _ in range(500):                               # 10 s at the default 50 Hz
        world.step(uuv_cmd=[0.5, 0.5, 0.2],            # port surge, stbd surge, heave (+ = down)
                   usv_cmd=[0.3, 0.3])                 # port, starboard; each in [-1, 1]
    s = world.uuv_state()     # VehicleState: position (NED m), quat (w,x,y,z body->map),
                              # rpy, velocity_map, velocity_body, omega_body, accel_map
    world.usv_state(); world.time_s; world.terrain.depth_at(n, e); world.current()

`step(None, None)` keeps the previous setpoints. Setpoints are clipped to [-1, 1] here;
validation (NaN, size) is the caller's job (services.sim.commands). Thrust limits and
every hydrodynamic constant are in services.sim.config (UuvDynamics, UsvDynamics).
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb

from services.sim import dynamics as dyn
from services.sim.body import Body, VehicleState, relative_velocity_body, yaw_quat_xyzw
from services.sim.config import SimConfig
from services.sim.energy import EnergyMeter
from services.sim.rays import SeafloorRays
from services.sim.terrain import Terrain, build_terrain
from services.sim.waves import Waves
from services.sim.world_build import (
    build_heightfield,
    build_usv,
    build_uuv,
    unload_renderer,
    usv_float_points,
)

CONTACT_MARGIN_M = 6.0  # seafloor contacts are computed when a vehicle is closer than this (m)
MAX_CLOSING_MPS = 10.0  # bound on how fast a vehicle can close on the seafloor (speed and slope)


class World(SeafloorRays):
    def __init__(self, config: SimConfig | None = None, terrain: Terrain | None = None, seed: int = 0):
        self.config = config or SimConfig()
        cfg = self.config
        self.terrain = terrain if terrain is not None else build_terrain(cfg.terrain, seed)
        self.dt = 1.0 / cfg.physics_hz
        self.steps = 0
        self._time_ns = (0, 0)  # (steps, time_ns) of the last time_ns asked for
        self._last_cmd: tuple[tuple, tuple] = ((), ())  # setpoints last given to the thrusters
        rng_current, rng_wind = (
            np.random.default_rng(s) for s in np.random.SeedSequence([seed, 0xC0]).spawn(2)
        )
        self.ocean = dyn.OceanCurrent(
            np.array(cfg.current.mean_mps),
            cfg.current.variation_mps,
            cfg.current.period_s,
            rng_current.uniform(0, 2 * np.pi, 2),
        )
        self.wind = dyn.GaussMarkovForce(cfg.usv.disturbance_std_n, cfg.usv.disturbance_tau_s, rng_wind)
        waves = Waves(cfg.waves, np.random.default_rng(np.random.SeedSequence([seed, 0xC1])))  # its own stream
        self.waves = None if waves.calm else waves  # the USV floats on them; the UUV dives from a calm surface
        self.client = pb.connect(pb.DIRECT)
        unload_renderer(self.client)
        pb.setGravity(0, 0, 0, physicsClientId=self.client)  # weight is applied with buoyancy
        pb.setTimeStep(self.dt, physicsClientId=self.client)
        self.terrain_id = build_heightfield(self.client, self.terrain)
        self._max_depth = float(self.terrain.depth.max())
        self.uuv, self.uuv_thrusters, self.uuv_scale, self.uuv_damping, self.uuv_energy = build_uuv(self.client, cfg)
        self.uuv_cob = tuple(float(c) for c in cfg.uuv.cob_m)
        self.uuv_buoyancy_fraction = 1.0
        self.usv_float_points = usv_float_points(cfg.usv)
        self.usv, self.usv_thrusters, self.usv_scale, self.usv_damping, self.usv_energy = build_usv(self.client, cfg)
        self.energy: dict[str, EnergyMeter] = {"uuv": self.uuv_energy, "usv": self.usv_energy}
        self.thrusters: dict[str, dyn.Thrusters] = {"uuv": self.uuv_thrusters, "usv": self.usv_thrusters}
        current = self.ocean.at(self.time_s)
        self.uuv.read(current, self.dt)
        self.usv.read(current, self.dt)

    # ------------------------------------------------------------------ stepping
    @property
    def time_s(self) -> float:
        return self.steps * self.dt

    @property
    def time_ns(self) -> int:
        if self._time_ns[0] != self.steps:
            self._time_ns = (self.steps, int(round(self.steps * 1e9 / self.config.physics_hz)))
        return self._time_ns[1]

    def current(self) -> np.ndarray:
        return np.array(self.ocean.at(self.time_s))

    def surface_elevation(self, north: float, east: float) -> float:
        """The sea surface's height (m, up) above the mean at a map point, now (0 in a calm sea)."""
        return 0.0 if self.waves is None else self.waves.elevation(north, east, self.time_s)

    def _surface_under(self, s: Body, points_body) -> list[float]:
        """The sea surface's height above the mean under each of a body's points, now."""
        R, (pn, pe, _) = s.R, s.position
        north = [pn + R[0] * x + R[1] * y + R[2] * z for x, y, z in points_body]
        east = [pe + R[3] * x + R[4] * y + R[5] * z for x, y, z in points_body]
        return self.waves.elevations(north, east, self.time_s).tolist()  # floats: the hydrostatics are plain Python

    def step(self, uuv_cmd=None, usv_cmd=None) -> None:
        """Advance one physics step (1 / physics_hz s) with the given thruster setpoints."""
        if uuv_cmd is not None and tuple(uuv_cmd) != self._last_cmd[0]:
            self.uuv_thrusters.command(uuv_cmd)
            self._last_cmd = (tuple(uuv_cmd), self._last_cmd[1])
        if usv_cmd is not None and tuple(usv_cmd) != self._last_cmd[1]:
            self.usv_thrusters.command(usv_cmd)
            self._last_cmd = (self._last_cmd[0], tuple(usv_cmd))
        self._update_contacts()
        current = self.uuv.current_map  # the current at this step's start time
        self._apply_uuv(self.uuv, current)
        self._apply_usv(self.usv, current)
        pb.stepSimulation(physicsClientId=self.client)
        self.steps += 1
        current = self.ocean.at(self.time_s)
        self.uuv.read(current, self.dt)
        self.usv.read(current, self.dt)

    def _update_contacts(self) -> None:
        """Seafloor collision only near the bottom: Bullet's convex-vs-heightfield test costs
        more than the rest of the step whenever a body is inside the field's bounding box.
        A body well clear of the floor is looked at again only when it could have closed the
        gap at MAX_CLOSING_MPS."""
        for body in (self.uuv, self.usv):
            if self.steps < body.next_contact_check:
                continue
            north, east, down = body.position
            floor = self.terrain.depth_at_point(north, east)
            clearance = floor - down if math.isfinite(floor) else 0.0
            near = clearance < CONTACT_MARGIN_M
            body.enable_seafloor_contact(near)
            skip = 0 if near else int((clearance - CONTACT_MARGIN_M) / (MAX_CLOSING_MPS * self.dt))
            body.next_contact_check = self.steps + 1 + skip

    def _apply_uuv(self, s: Body, current: dyn.Vec3) -> None:
        g, d = self.config.uuv_geometry, self.config.uuv
        self.uuv_thrusters.step(self.dt)
        f_thr, m_thr = self.uuv_thrusters.wrench()
        v_water = relative_velocity_body(s, current)
        f_drag, m_drag = self.uuv_damping.wrench(v_water, s.omega_body)
        self.uuv_energy.step(self.uuv_thrusters.thrust_n, v_water, self.dt)
        f_hs, m_hs, self.uuv_buoyancy_fraction = dyn.hydrostatics_uuv(
            s.R, s.position[2], g.mass_kg, g.diameter_m / 2, d.buoyancy_margin, self.uuv_cob
        )
        (fs0, fs1, fs2), (ms0, ms1, ms2) = self.uuv_scale
        s.apply(
            ((f_thr[0] + f_drag[0] + f_hs[0]) * fs0, (f_thr[1] + f_drag[1] + f_hs[1]) * fs1, (f_thr[2] + f_drag[2] + f_hs[2]) * fs2),
            ((m_thr[0] + m_drag[0] + m_hs[0]) * ms0, (m_thr[1] + m_drag[1] + m_hs[1]) * ms1, (m_thr[2] + m_drag[2] + m_hs[2]) * ms2),
        )  # fmt: skip

    def _apply_usv(self, s: Body, current: dyn.Vec3) -> None:
        g, d = self.config.usv_geometry, self.config.usv
        self.usv_thrusters.step(self.dt)
        f_thr, m_thr = self.usv_thrusters.wrench()
        v_water = relative_velocity_body(s, current)
        f_drag, m_drag = self.usv_damping.wrench(v_water, s.omega_body)
        self.usv_energy.step(self.usv_thrusters.thrust_n, v_water, self.dt)
        f_hs, m_hs, _ = dyn.hydrostatics_usv(
            s.R, s.position[2], g.mass_kg, self.usv_float_points, d.waterplane_area_m2,
            surface_m=self._surface_under(s, self.usv_float_points) if self.waves is not None else None,
        )
        f_wind = dyn.rotate_t(s.R, self.wind.step(self.dt))
        (fs0, fs1, fs2), (ms0, ms1, ms2) = self.usv_scale
        s.apply(
            ((f_thr[0] + f_drag[0] + f_hs[0] + f_wind[0]) * fs0, (f_thr[1] + f_drag[1] + f_hs[1] + f_wind[1]) * fs1,
             (f_thr[2] + f_drag[2] + f_hs[2] + f_wind[2]) * fs2),
            ((m_thr[0] + m_drag[0] + m_hs[0]) * ms0, (m_thr[1] + m_drag[1] + m_hs[1]) * ms1, (m_thr[2] + m_drag[2] + m_hs[2]) * ms2),
        )  # fmt: skip

    def place(
        self, vehicle: str, north: float, east: float, down: float, yaw: float = 0.0, surge_mps: float = 0.0
    ):
        """Teleport a vehicle (tests, scripted starts): CoM at (north, east, down), level, at rest
        except for surge_mps along its heading."""
        body = self.uuv if vehicle == "uuv" else self.usv
        v = [surge_mps * float(np.cos(yaw)), surge_mps * float(np.sin(yaw)), 0.0]
        pb.resetBasePositionAndOrientation(
            body.id, [north, east, down], yaw_quat_xyzw(yaw), physicsClientId=self.client
        )
        pb.resetBaseVelocity(body.id, v, [0.0, 0.0, 0.0], physicsClientId=self.client)
        body.fresh, body.prev_velocity, body.next_contact_check = True, tuple(v), 0
        body.read(self.ocean.at(self.time_s), self.dt)

    # ------------------------------------------------------------------ queries
    def uuv_state(self) -> VehicleState:
        return self.uuv.state

    def usv_state(self) -> VehicleState:
        return self.usv.state

    def usv_draft_m(self) -> float:
        """Mean depth of the USV keel points below the surface (m)."""
        s = self.usv.state
        return float(np.mean([s.point(p)[2] for p in self.usv_float_points]))

    def close(self) -> None:
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None
