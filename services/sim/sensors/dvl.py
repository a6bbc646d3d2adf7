"""DVL: four Janus beams ray-cast to the seafloor; bottom lock needs every beam to return."""

from __future__ import annotations

import math

import numpy as np

from coopnav.geometry import set_vec
from coopnav.profiles import DvlNoise
from coopnav.schemas import msgs
from coopnav.vehicles import Mount
from services.sim.sensors.noise import mount_rotation

NAN = float("nan")


class DvlModel:
    def __init__(
        self,
        mount: Mount,
        noise: DvlNoise,
        rng,
        beam_angle_rad: float,
        max_range_m: float,
        min_range_m: float,
    ):
        self.lever = np.asarray(mount.position_m, dtype=float)
        self.R_sb = mount_rotation(mount)
        self.noise = noise
        self.rng = rng
        self.beam_angle = beam_angle_rad
        self.max_range = max_range_m
        self.min_range = min_range_m
        az = np.deg2rad([45.0, 135.0, 225.0, 315.0])
        s, c = math.sin(beam_angle_rad), math.cos(beam_angle_rad)
        self.beams = np.stack([s * np.cos(az), s * np.sin(az), np.full(4, c)], axis=1)  # sensor frame

    def velocity_std(self, speed: float) -> float:
        """1-sigma per component: percent-of-speed and absolute terms in quadrature (m/s)."""
        return math.hypot(self.noise.velocity_percent / 100.0 * speed, self.noise.velocity_std_mps)

    def sample(self, state, world):
        origin = state.point(self.lever)
        R_sm = state.R @ self.R_sb
        ranges = world.cast(origin, self.beams @ R_sm.T, self.max_range)
        hit = np.isfinite(ranges)
        lock = bool(hit.all() and np.all(ranges >= self.min_range))
        msg = msgs.DvlSample(bottom_lock=lock)
        msg.header.frame_id = "uuv/dvl"
        v_true = R_sm.T @ state.point_velocity(self.lever)
        std = self.velocity_std(float(np.linalg.norm(v_true)))
        # Draw every stream value each ping, so the noise sequence does not depend on lock.
        v_noise = self.rng.standard_normal(3) * std
        alt_noise = self.rng.standard_normal() * self.noise.altitude_std_m
        msg.velocity_std_mps = std
        if lock:
            set_vec(msg.velocity, v_true + v_noise)
            msg.altitude_m = float(np.mean(ranges) * math.cos(self.beam_angle) + alt_noise)
        else:
            set_vec(msg.velocity, (NAN, NAN, NAN))
            msg.altitude_m = NAN
        msg.beam_ranges_m.extend([float(r) if h else NAN for r, h in zip(ranges, hit, strict=True)])
        return msg
