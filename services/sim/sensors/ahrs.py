"""AHRS: orientation with white noise and a constant yaw drift, angular rate, specific force."""

from __future__ import annotations

import numpy as np

from coopnav.geometry import euler_to_rot, rot_to_euler, rot_to_quat, set_quat, set_vec
from coopnav.profiles import AhrsNoise
from coopnav.schemas import msgs
from coopnav.vehicles import Mount
from services.sim.dynamics import GRAVITY, cross3
from services.sim.sensors.noise import mount_rotation

GRAVITY_MAP = np.array([0.0, 0.0, GRAVITY])  # NED: gravity points down


class AhrsModel:
    def __init__(
        self,
        frame_id: str,
        mount: Mount,
        noise: AhrsNoise,
        rng: np.random.Generator,
        yaw_drift: bool = True,
        rate_bias: bool = False,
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
        self.has_lever = bool(np.any(self.lever != 0.0))

    @property
    def noise(self) -> AhrsNoise:
        return self._noise

    @noise.setter
    def noise(self, value: AhrsNoise) -> None:
        self._noise = value
        self._sigmas = np.repeat(
            [value.orientation_std_rad, value.angular_velocity_std_rps, value.linear_acceleration_std_mps2], 3
        )

    def sample(self, state, t_s: float):
        n = self.noise
        # One draw per sample: orientation (3), angular velocity (3), acceleration (3).
        e = self.rng.standard_normal(9) * self._sigmas
        R_sm = state.R @ self.R_sb
        roll, pitch, yaw = rot_to_euler(R_sm)
        R_meas = euler_to_rot(roll + e[0], pitch + e[1], yaw + e[2] + self.drift_rps * t_s)
        omega_s = self.R_sb.T @ state.omega_body + e[3:6]
        if self.rate_bias and self.drift_rps:
            omega_s = omega_s + R_sm.T @ np.array([0.0, 0.0, self.drift_rps])  # yaw rate about map z
        accel_point = state.accel_map
        if self.has_lever:  # centripetal acceleration of the mount point
            w = state.omega_body
            accel_point = accel_point + state.R @ cross3(w, cross3(w, self.lever))
        f = R_sm.T @ (accel_point - GRAVITY_MAP) + e[6:9]
        msg = msgs.AhrsSample(
            orientation_std_rad=n.orientation_std_rad,
            angular_velocity_std=n.angular_velocity_std_rps,
            linear_acceleration_std=n.linear_acceleration_std_mps2,
        )
        msg.header.frame_id = self.frame_id
        set_quat(msg.orientation, rot_to_quat(R_meas))
        set_vec(msg.angular_velocity, omega_s)
        set_vec(msg.linear_acceleration, f)
        return msg
