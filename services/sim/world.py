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
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from coopnav.geometry import rot_to_euler
from services.sim import dynamics as dyn
from services.sim import truth
from services.sim.config import SimConfig
from services.sim.energy import EnergyMeter
from services.sim.rays import SeafloorRays
from services.sim.terrain import Terrain, build_terrain
from services.sim.waves import Waves

# Bullet puts static bodies (the terrain) in group 2 and rays in group 1; vehicles get their
# own group that collides with the terrain only, so rays and the other vehicle pass through.
STATIC_GROUP, VEHICLE_GROUP = 2, 4
CONTACT_MARGIN_M = 6.0  # seafloor contacts are computed when a vehicle is closer than this (m)
MAX_CLOSING_MPS = 10.0  # bound on how fast a vehicle can close on the seafloor (speed and slope)


@dataclass
class VehicleState:
    position: np.ndarray  # map NED, m (centre of mass)
    quat: np.ndarray  # (w, x, y, z) body -> map
    R: np.ndarray  # body -> map rotation
    velocity_map: np.ndarray  # m/s over ground
    omega_body: np.ndarray  # rad/s
    accel_map: np.ndarray  # m/s^2, over the last step
    current_map: np.ndarray  # m/s at the vehicle

    @property
    def velocity_body(self) -> np.ndarray:
        return self.R.T @ self.velocity_map

    @property
    def rpy(self) -> tuple[float, float, float]:
        return rot_to_euler(self.R)

    def point(self, body_offset) -> np.ndarray:
        """Map position of a point fixed in the body frame (a sensor mount)."""
        return self.position + self.R @ np.asarray(body_offset, dtype=float)

    def point_velocity(self, body_offset) -> np.ndarray:
        return self.velocity_map + self.R @ dyn.cross3(self.omega_body, body_offset)


def _relative_velocity_body(body, current) -> dyn.Vec3:
    """Velocity through the water, body frame."""
    v, c = body.velocity_map, current
    return dyn.rotate_t(body.R, (v[0] - c[0], v[1] - c[1], v[2] - c[2]))


def _yaw_quat_xyzw(yaw: float) -> list[float]:
    return [0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2))]


class _Body:
    """One pybullet body; its state read once per step as plain floats (the dynamics' input),
    turned into a VehicleState of arrays only when asked for (sensors, tests)."""

    def __init__(self, client: int, body: int, mass: float):
        self.client, self.id, self.mass = client, body, mass
        self.touching_enabled = True  # collides with the seafloor (see World._update_contacts)
        self.next_contact_check = 0  # step at which the seafloor clearance is looked at again
        self.fresh = True  # no velocity before this read: acceleration 0
        self.prev_velocity: dyn.Vec3 = (0.0, 0.0, 0.0)

    def enable_seafloor_contact(self, on: bool) -> None:
        if on != self.touching_enabled:
            mask = STATIC_GROUP if on else 0
            pb.setCollisionFilterGroupMask(self.id, -1, VEHICLE_GROUP, mask, physicsClientId=self.client)
            self.touching_enabled = on

    def read(self, current: dyn.Vec3, dt: float) -> None:
        self.position, q = pb.getBasePositionAndOrientation(self.id, physicsClientId=self.client)
        v, omega_map = pb.getBaseVelocity(self.id, physicsClientId=self.client)
        self.q_xyzw, self.velocity_map, self.current_map = q, v, current
        self.R = pb.getMatrixFromQuaternion(q)  # row-major body -> map (= quat_to_rot, in C)
        self.omega_body = dyn.rotate_t(self.R, omega_map)
        p = self.prev_velocity
        self.accel_map = (
            (0.0, 0.0, 0.0) if self.fresh else ((v[0] - p[0]) / dt, (v[1] - p[1]) / dt, (v[2] - p[2]) / dt)
        )
        self.prev_velocity, self.fresh = v, False
        self._state: VehicleState | None = None

    @property
    def state(self) -> VehicleState:
        if self._state is None:
            self._state = VehicleState(
                np.array(self.position),
                np.array(self.quat),
                np.array(self.R).reshape(3, 3),
                np.array(self.velocity_map),
                np.array(self.omega_body),
                np.array(self.accel_map),
                np.array(self.current_map),
            )
        return self._state

    @property
    def quat(self) -> tuple[float, float, float, float]:
        """(w, x, y, z) body -> map, as floats."""
        q = self.q_xyzw
        return (q[3], q[0], q[1], q[2])

    def truth_row(self) -> tuple[float, ...]:
        v = self.velocity_map
        return truth.row(
            self.position, self.quat, v, dyn.rotate_t(self.R, v), self.omega_body, self.current_map
        )

    def apply(self, force_body, moment_body) -> None:
        pb.applyExternalForce(
            self.id,
            -1,
            dyn.rotate(self.R, force_body),
            self.position,
            pb.WORLD_FRAME,
            physicsClientId=self.client,
        )
        pb.applyExternalTorque(
            self.id, -1, dyn.rotate(self.R, moment_body), pb.WORLD_FRAME, physicsClientId=self.client
        )


def _unload_renderer(client: int) -> None:
    """pybullet's built-in TinyRenderer makes a render mesh of every body as it is created: 0.65 s of each
    start for the seafloor's half a million triangles. Nothing renders through pybullet here (the viz sends
    its own terrain mesh), so it goes; collisions and ray casts do not use it."""
    uid = pb.loadPlugin("tinyRendererPlugin", physicsClientId=client)  # the statically linked one: its id
    if uid >= 0:
        pb.unloadPlugin(uid, physicsClientId=client)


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
        _unload_renderer(self.client)
        pb.setGravity(0, 0, 0, physicsClientId=self.client)  # weight is applied with buoyancy
        pb.setTimeStep(self.dt, physicsClientId=self.client)
        self.terrain_id = self._build_heightfield()
        self._max_depth = float(self.terrain.depth.max())
        self._build_uuv()
        self._build_usv()
        self.energy: dict[str, EnergyMeter] = {"uuv": self.uuv_energy, "usv": self.usv_energy}
        self.thrusters: dict[str, dyn.Thrusters] = {"uuv": self.uuv_thrusters, "usv": self.usv_thrusters}
        current = self.ocean.at(self.time_s)
        self.uuv.read(current, self.dt)
        self.usv.read(current, self.dt)

    # ------------------------------------------------------------------ construction
    def _build_heightfield(self) -> int:
        t, c = self.terrain, self.client
        # Bullet: rows -> local y, columns -> local x, centred at the origin, heights re-centred
        # on (min+max)/2. The field is built as elevation (-depth) and turned 180 deg about x
        # (local y -> -east, local z -> down), so rays from the water arrive from its upper
        # side: Bullet's heightfield ray cast misses many upward rays on large fields.
        elevation = -t.depth.T[::-1, :]  # rows: east, reversed; columns: north
        shape = pb.createCollisionShape(
            pb.GEOM_HEIGHTFIELD,
            meshScale=[t.cell_m, t.cell_m, 1.0],
            heightfieldData=elevation.ravel().tolist(),
            numHeightfieldRows=t.cols,
            numHeightfieldColumns=t.rows,
            physicsClientId=c,
        )
        centre = [
            t.origin_north_m + (t.rows - 1) * t.cell_m / 2,
            t.origin_east_m + (t.cols - 1) * t.cell_m / 2,
            (float(t.depth.min()) + float(t.depth.max())) / 2,
        ]
        return pb.createMultiBody(
            0,
            shape,
            basePosition=centre,
            baseOrientation=[1, 0, 0, 0],
            useMaximalCoordinates=True,
            physicsClientId=c,
        )

    def _vehicle(self, shape_args: dict, mass: float, inertia, position, yaw) -> int:
        c = self.client
        shape = pb.createCollisionShape(physicsClientId=c, **shape_args)
        body = pb.createMultiBody(
            mass, shape, basePosition=list(position), baseOrientation=_yaw_quat_xyzw(yaw), physicsClientId=c
        )
        pb.changeDynamics(
            body,
            -1,
            linearDamping=0.0,
            angularDamping=0.0,
            localInertiaDiagonal=list(inertia),
            physicsClientId=c,
        )
        pb.setCollisionFilterGroupMask(body, -1, VEHICLE_GROUP, STATIC_GROUP, physicsClientId=c)
        return body

    def _build_uuv(self) -> None:
        g, d, s = self.config.uuv_geometry, self.config.uuv, self.config.uuv_start
        r = g.diameter_m / 2
        # Start floating at its equilibrium draft (CoB depth where buoyancy = weight).
        frac = 1.0 / (1.0 + d.buoyancy_margin)
        z0 = s.depth_m if s.depth_m > 0 else (2 * frac - 1) * r - d.cob_m[2]
        body = self._vehicle(
            {"shapeType": pb.GEOM_BOX, "halfExtents": [g.length_m / 2, r, r]},
            g.mass_kg,
            d.inertia_kgm2,
            (s.north_m, s.east_m, z0),
            s.yaw_rad,
        )
        self.uuv = _Body(self.client, body, g.mass_kg)
        self.uuv_thrusters = dyn.Thrusters(
            d.max_thrust_n,
            d.thruster_positions_m,
            dyn.UUV_THRUSTER_AXES,
            d.thruster_tau_s,
            d.reverse_efficiency,
        )
        self.uuv_scale = dyn.added_mass_scale(
            g.mass_kg, d.inertia_kgm2, d.added_mass_kg, d.added_inertia_kgm2
        )
        self.uuv_damping = dyn.Damping(
            d.drag_linear, d.drag_quadratic, d.angular_drag_linear, d.angular_drag_quadratic
        )
        self.uuv_cob = tuple(float(c) for c in d.cob_m)
        self.uuv_energy = EnergyMeter("uuv", self.uuv_thrusters.axes, d.power)
        self.uuv_buoyancy_fraction = 1.0

    def _build_usv(self) -> None:
        g, d, s = self.config.usv_geometry, self.config.usv, self.config.usv_start
        a, b = d.float_points_m
        self.usv_keel_z = 0.4  # float points (keel) 0.4 m below the CoM
        self.usv_float_points = [
            (a, b, self.usv_keel_z),
            (a, -b, self.usv_keel_z),
            (-a, b, self.usv_keel_z),
            (-a, -b, self.usv_keel_z),
        ]
        draft = g.mass_kg / (dyn.RHO_WATER * d.waterplane_area_m2)
        body = self._vehicle(
            {"shapeType": pb.GEOM_BOX, "halfExtents": [g.length_m / 2, g.beam_m / 2, 0.4]},
            g.mass_kg,
            d.inertia_kgm2,
            (s.north_m, s.east_m, draft - self.usv_keel_z),
            s.yaw_rad,
        )
        self.usv = _Body(self.client, body, g.mass_kg)
        self.usv_thrusters = dyn.Thrusters(
            d.max_thrust_n,
            d.thruster_positions_m,
            dyn.USV_THRUSTER_AXES,
            d.thruster_tau_s,
            d.reverse_efficiency,
        )
        self.usv_scale = dyn.added_mass_scale(
            g.mass_kg, d.inertia_kgm2, d.added_mass_kg, d.added_inertia_kgm2
        )
        self.usv_damping = dyn.Damping(
            d.drag_linear, d.drag_quadratic, d.angular_drag_linear, d.angular_drag_quadratic
        )
        self.usv_energy = EnergyMeter("usv", self.usv_thrusters.axes, d.power)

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

    def _surface_under(self, s: _Body, points_body) -> list[float]:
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

    def _apply_uuv(self, s: _Body, current: dyn.Vec3) -> None:
        g, d = self.config.uuv_geometry, self.config.uuv
        self.uuv_thrusters.step(self.dt)
        f_thr, m_thr = self.uuv_thrusters.wrench()
        v_water = _relative_velocity_body(s, current)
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

    def _apply_usv(self, s: _Body, current: dyn.Vec3) -> None:
        g, d = self.config.usv_geometry, self.config.usv
        self.usv_thrusters.step(self.dt)
        f_thr, m_thr = self.usv_thrusters.wrench()
        v_water = _relative_velocity_body(s, current)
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
            body.id, [north, east, down], _yaw_quat_xyzw(yaw), physicsClientId=self.client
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
