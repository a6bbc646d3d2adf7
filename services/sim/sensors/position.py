"""Depth sensor and GNSS receivers (GNSS valid only with the antenna above water)."""

from __future__ import annotations

import numpy as np

from coopnav.geoframe import GeoFrame
from coopnav.geometry import set_vec
from coopnav.profiles import DepthNoise, GnssNoise
from coopnav.schemas import msgs
from coopnav.vehicles import Mount

NAN = float("nan")


class DepthModel:
    def __init__(self, mount: Mount, noise: DepthNoise, rng):
        self.lever = np.asarray(mount.position_m, dtype=float)
        self.noise = noise
        self.rng = rng

    def sample(self, state):
        depth = state.point(self.lever)[2] + self.rng.standard_normal() * self.noise.depth_std_m
        msg = msgs.DepthSample(depth_m=float(depth), std_m=self.noise.depth_std_m)
        msg.header.frame_id = "uuv/depth"
        return msg


class GnssModel:
    def __init__(self, frame_id: str, mount: Mount, noise: GnssNoise, rng, geo: GeoFrame, surface=None):
        self.frame_id = frame_id
        self.surface = surface  # (north, east) -> the sea surface's height above the mean now, m; None: calm
        self.lever = np.asarray(mount.position_m, dtype=float)
        self.noise = noise
        self.rng = rng
        self.geo = geo  # the map frame's place on the Earth: latitude/longitude of the fix

    def sample(self, state):
        antenna = state.point(self.lever)
        e = self.rng.standard_normal(3) * self.noise.position_std_m
        msg = msgs.GnssFix(horizontal_std_m=self.noise.position_std_m)
        msg.header.frame_id = self.frame_id
        above = -antenna[2] - (0.0 if self.surface is None else self.surface(antenna[0], antenna[1]))  # m
        msg.valid = bool(above > 0.0)  # the antenna must be above the sea surface
        if msg.valid:
            north, east = antenna[0] + e[0], antenna[1] + e[1]
            msg.latitude_deg, msg.longitude_deg = self.geo.to_geodetic(north, east)
            msg.altitude_m = float(-antenna[2] + e[2])
            set_vec(msg.position_map, (north, east, antenna[2] - e[2]))
        else:
            msg.latitude_deg = msg.longitude_deg = msg.altitude_m = NAN
            set_vec(msg.position_map, (NAN, NAN, NAN))
        return msg
