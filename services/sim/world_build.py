"""The physics world's bodies as World builds them: the seafloor heightfield, and each vehicle's body,
thrusters, added-mass scale, damping and energy meter from the SimConfig, at its configured start.
"""

from __future__ import annotations

from typing import NamedTuple

import pybullet as pb

from services.sim import dynamics as dyn
from services.sim.body import STATIC_GROUP, VEHICLE_GROUP, Body, yaw_quat_xyzw
from services.sim.config import SimConfig, UsvDynamics
from services.sim.energy import EnergyMeter
from services.sim.terrain import Terrain

USV_KEEL_Z_M = 0.4  # the USV's float points (keel) below its CoM, m


class VehicleParts(NamedTuple):
    """What World keeps of a vehicle (as its uuv_* / usv_* attributes)."""

    body: Body
    thrusters: dyn.Thrusters
    scale: tuple[dyn.Vec3, dyn.Vec3]  # added mass: the applied force and moment scaled per axis
    damping: dyn.Damping
    energy: EnergyMeter


def unload_renderer(client: int) -> None:
    """pybullet's built-in TinyRenderer makes a render mesh of every body as it is created: 0.65 s of each
    start for the seafloor's half a million triangles. Nothing renders through pybullet here (the viz sends
    its own terrain mesh), so it goes; collisions and ray casts do not use it."""
    uid = pb.loadPlugin("tinyRendererPlugin", physicsClientId=client)  # the statically linked one: its id
    if uid >= 0:
        pb.unloadPlugin(uid, physicsClientId=client)


def build_heightfield(client: int, t: Terrain) -> int:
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
        physicsClientId=client,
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
        physicsClientId=client,
    )


def _vehicle(client: int, shape_args: dict, mass: float, inertia, position, yaw) -> int:
    shape = pb.createCollisionShape(physicsClientId=client, **shape_args)
    body = pb.createMultiBody(
        mass, shape, basePosition=list(position), baseOrientation=yaw_quat_xyzw(yaw), physicsClientId=client
    )
    pb.changeDynamics(
        body,
        -1,
        linearDamping=0.0,
        angularDamping=0.0,
        localInertiaDiagonal=list(inertia),
        physicsClientId=client,
    )
    pb.setCollisionFilterGroupMask(body, -1, VEHICLE_GROUP, STATIC_GROUP, physicsClientId=client)
    return body


def build_uuv(client: int, config: SimConfig) -> VehicleParts:
    g, d, s = config.uuv_geometry, config.uuv, config.uuv_start
    r = g.diameter_m / 2
    # Start floating at its equilibrium draft (CoB depth where buoyancy = weight).
    frac = 1.0 / (1.0 + d.buoyancy_margin)
    z0 = s.depth_m if s.depth_m > 0 else (2 * frac - 1) * r - d.cob_m[2]
    body = _vehicle(
        client,
        {"shapeType": pb.GEOM_BOX, "halfExtents": [g.length_m / 2, r, r]},
        g.mass_kg,
        d.inertia_kgm2,
        (s.north_m, s.east_m, z0),
        s.yaw_rad,
    )
    return _parts("uuv", client, body, g.mass_kg, d, dyn.UUV_THRUSTER_AXES)


def usv_float_points(d: UsvDynamics) -> list[tuple[float, float, float]]:
    """The USV's hydrostatic points (body frame): the keel under each corner of its waterplane."""
    a, b = d.float_points_m
    return [(a, b, USV_KEEL_Z_M), (a, -b, USV_KEEL_Z_M), (-a, b, USV_KEEL_Z_M), (-a, -b, USV_KEEL_Z_M)]


def build_usv(client: int, config: SimConfig) -> VehicleParts:
    g, d, s = config.usv_geometry, config.usv, config.usv_start
    draft = g.mass_kg / (dyn.RHO_WATER * d.waterplane_area_m2)
    body = _vehicle(
        client,
        {"shapeType": pb.GEOM_BOX, "halfExtents": [g.length_m / 2, g.beam_m / 2, 0.4]},
        g.mass_kg,
        d.inertia_kgm2,
        (s.north_m, s.east_m, draft - USV_KEEL_Z_M),
        s.yaw_rad,
    )
    return _parts("usv", client, body, g.mass_kg, d, dyn.USV_THRUSTER_AXES)


def _parts(vehicle: str, client: int, body: int, mass_kg: float, d, thruster_axes) -> VehicleParts:
    """A vehicle's body with its thrusters, added mass, damping and energy meter (d: its UuvDynamics/UsvDynamics)."""
    thrusters = dyn.Thrusters(d.max_thrust_n, d.thruster_positions_m, thruster_axes, d.thruster_tau_s,
                              d.reverse_efficiency)  # fmt: skip
    return VehicleParts(
        Body(client, body, mass_kg),
        thrusters,
        dyn.added_mass_scale(mass_kg, d.inertia_kgm2, d.added_mass_kg, d.added_inertia_kgm2),
        dyn.Damping(d.drag_linear, d.drag_quadratic, d.angular_drag_linear, d.angular_drag_quadratic),
        EnergyMeter(vehicle, thrusters.axes, d.power),
    )
