"""AHRS: orientation with white noise and a constant yaw drift, angular rate, specific force (optionally
with a constant bias: `sensors.ahrs_accel_bias_std_mps2`).

The orientation's heading is true (AhrsSample v2: a gyrocompass or a magnetic heading corrected for
declination): on a projected map the sampler is given the meridian convergence at the vehicle, and the
true heading is the map heading plus it."""

from __future__ import annotations

import math

import numpy as np

from coopnav.geometry import set_quat, set_vec
from coopnav.profiles import AhrsNoise
from coopnav.schemas import msgs
from coopnav.vehicles import Mount
from services.sim.dynamics import GRAVITY, cross, matmul, rotate, rotate_t
from services.sim.sensors.noise import NormalBlocks, mount_rotation


class AhrsModel:
    def __init__(
        self,
        frame_id: str,
        mount: Mount,
        noise: AhrsNoise,
        rng: np.random.Generator,
        yaw_drift: bool = True,
        rate_bias: bool = False,
        accel_bias: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ):
        self.frame_id = frame_id
        self.lever = np.asarray(mount.position_m, dtype=float)
        self.R_sb = mount_rotation(mount)
        self.noise = noise
        self.rng = rng
        # Heading drifts at the profile rate, in a seeded direction (a gyro bias on yaw).
        sign = 1.0 if rng.uniform() < 0.5 else -1.0
        self.drift_rps = sign * noise.yaw_drift_rps if yaw_drift else 0.0
        self.rate_bias = rate_bias  # the same bias in the angular-rate output (map-vertical axis)
        self.accel_bias = tuple(float(b) for b in accel_bias)  # m/s^2, sensor frame, constant (SensorModels)
        self.has_accel_bias = any(self.accel_bias)
        self.has_lever = bool(np.any(self.lever != 0.0))
        self._lever = tuple(self.lever.tolist())
        self._R_sb = tuple(self.R_sb.ravel().tolist())
        self._normals = NormalBlocks(rng, 9).next  # orientation 3, rate 3, acceleration 3

    @property
    def noise(self) -> AhrsNoise:
        return self._noise

    @noise.setter
    def noise(self, value: AhrsNoise) -> None:
        self._noise = value
        self._sigmas = [value.orientation_std_rad] * 3 + [value.angular_velocity_std_rps] * 3
        self._sigmas += [value.linear_acceleration_std_mps2] * 3

    def sample(self, state, t_s: float, convergence_rad: float = 0.0):
        """convergence_rad: the true azimuth of map north at the vehicle (0 on the tangent plane)."""
        # Plain floats: this runs at 30 Hz over both vehicles (numpy on 3-vectors cost 3x).
        n = self.noise
        e = [x * s for x, s in zip(self._normals(), self._sigmas, strict=True)]
        R = state.R.ravel().tolist()  # body -> map, row-major
        R_sm = matmul(R, self._R_sb)  # sensor -> map
        roll, pitch, yaw = euler_of(R_sm)
        q_meas = quat_of_euler(roll + e[0], pitch + e[1], yaw + e[2] + self.drift_rps * t_s + convergence_rad)
        wx, wy, wz = state.omega_body.tolist()
        omega_s = [c + d for c, d in zip(rotate_t(self._R_sb, (wx, wy, wz)), e[3:6], strict=True)]
        if self.rate_bias and self.drift_rps:  # yaw rate about map z, in the sensor frame
            omega_s = [c + R_sm[6 + i] * self.drift_rps for i, c in enumerate(omega_s)]
        ax, ay, az = state.accel_map.tolist()
        if self.has_lever:  # centripetal acceleration of the mount point
            cx, cy, cz = rotate(R, cross((wx, wy, wz), cross((wx, wy, wz), self._lever)))
            ax, ay, az = ax + cx, ay + cy, az + cz
        f = rotate_t(R_sm, (ax, ay, az - GRAVITY))
        msg = msgs.AhrsSample(
            orientation_std_rad=n.orientation_std_rad,
            angular_velocity_std=n.angular_velocity_std_rps,
            linear_acceleration_std=n.linear_acceleration_std_mps2,
        )
        msg.header.frame_id = self.frame_id
        set_quat(msg.orientation, q_meas)
        set_vec(msg.angular_velocity, omega_s)
        f = (f[0] + e[6], f[1] + e[7], f[2] + e[8])
        if self.has_accel_bias:
            f = tuple(c + b for c, b in zip(f, self.accel_bias, strict=True))
        set_vec(msg.linear_acceleration, f)
        return msg


def euler_of(R) -> tuple[float, float, float]:
    """ZYX roll, pitch, yaw of a row-major rotation (coopnav.geometry.rot_to_euler)."""
    return math.atan2(R[7], R[8]), -math.asin(max(-1.0, min(1.0, R[6]))), math.atan2(R[3], R[0])


def quat_of_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of Rz(yaw) Ry(pitch) Rx(roll), w >= 0 (= rot_to_quat(euler_to_rot(...)))."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    w = cr * cp * cy + sr * sp * sy
    q = (w, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)
    return q if w >= 0 else (-q[0], -q[1], -q[2], -q[3])
