"""A vehicle's rigid body in the physics world: the pybullet body, its state read once per step, and
the forces applied to it; VehicleState is that state as arrays (the sensors' and the tests' view).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb

from coopnav.geometry import rot_to_euler
from services.sim import dynamics as dyn
from services.sim import truth

# Bullet puts static bodies (the terrain) in group 2 and rays in group 1; vehicles get their
# own group that collides with the terrain only, so rays and the other vehicle pass through.
STATIC_GROUP, VEHICLE_GROUP = 2, 4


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


def relative_velocity_body(body, current) -> dyn.Vec3:
    """Velocity through the water, body frame."""
    v, c = body.velocity_map, current
    return dyn.rotate_t(body.R, (v[0] - c[0], v[1] - c[1], v[2] - c[2]))


def yaw_quat_xyzw(yaw: float) -> list[float]:
    return [0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2))]


class Body:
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
