"""Multibeam echosounder: a planar across-track fan ray-cast with one rayTestBatch per ping."""

from __future__ import annotations

import numpy as np

from coopnav.schemas import msgs
from coopnav.vehicles import Mount
from services.sim.sensors.noise import mount_rotation


class MbesModel:
    def __init__(
        self,
        mount: Mount,
        rng,
        beams: int,
        half_fov_rad: float,
        max_range_m: float,
        range_std_m: float,
        angle_std_rad: float,
    ):
        self.lever = np.asarray(mount.position_m, dtype=float)
        self.R_sb = mount_rotation(mount)
        self.rng = rng
        self.angles = np.linspace(-half_fov_rad, half_fov_rad, beams)
        # Beam i: from nadir (sensor +z) towards starboard (+y) by angles[i]; fan in the y-z plane.
        self.dirs = np.stack([np.zeros(beams), np.sin(self.angles), np.cos(self.angles)], axis=1)
        self.max_range = max_range_m
        self.range_std = range_std_m
        self.angle_std = angle_std_rad

    def sample(self, state, world):
        origin = state.point(self.lever)
        R_sm = state.R @ self.R_sb
        n = len(self.angles)
        true_ranges = world.cast(origin, self.dirs @ R_sm.T, self.max_range)
        hit = np.isfinite(true_ranges)
        ranges = np.where(hit, true_ranges, 0.0) + self.rng.standard_normal(n) * self.range_std
        angles = self.angles + self.rng.standard_normal(n) * self.angle_std
        msg = msgs.MbesPing(
            max_range_m=self.max_range, range_std_m=self.range_std, angle_std_rad=self.angle_std
        )
        msg.header.frame_id = "uuv/mbes"
        msg.beam_angles_rad.extend(angles.tolist())
        msg.ranges_m.extend(np.where(hit, ranges, np.nan).tolist())
        return msg
