"""DVL: four Janus beams ray-cast to the seafloor; bottom lock needs every beam to return."""

from __future__ import annotations

import math

import numpy as np

from coopnav.geometry import set_vec
from coopnav.profiles import DvlNoise
from coopnav.schemas import msgs
from coopnav.vehicles import Mount
from services.sim.dynamics import cross, matmul, rotate, rotate_t
from services.sim.sensors.noise import mount_rotation

NAN = float("nan")
NOISE_PINGS = 64  # pings' noise drawn per rng call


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
        self._beams = [tuple(b) for b in self.beams.tolist()]
        self._lever = tuple(self.lever.tolist())
        self._R_sb = tuple(self.R_sb.ravel().tolist())
        self._cos_beam = c
        self._block: list[float] = []

    def velocity_std(self, speed: float) -> float:
        """1-sigma per component: percent-of-speed and absolute terms in quadrature (m/s)."""
        return math.hypot(self.noise.velocity_percent / 100.0 * speed, self.noise.velocity_std_mps)

    def _normals(self) -> list[float]:
        """The next ping's 4 standard normals (velocity 3, altitude 1), drawn in blocks."""
        if not self._block:
            self._block = self.rng.standard_normal(4 * NOISE_PINGS).tolist()[::-1]
        b = self._block
        return [b.pop() for _ in range(4)]

    def sample(self, state, world):
        # Plain floats: numpy's per-call cost dominated four beams' arithmetic.
        R = state.R.ravel().tolist()
        R_sm = matmul(R, self._R_sb)
        lever = self._lever
        px, py, pz = state.position.tolist()
        lx, ly, lz = rotate(R, lever)
        ranges = world.cast_few(
            (px + lx, py + ly, pz + lz), [rotate(R_sm, b) for b in self._beams], self.max_range
        )
        hit = [math.isfinite(r) for r in ranges]
        lock = all(hit) and min(ranges) >= self.min_range
        msg = msgs.DvlSample(bottom_lock=lock)
        msg.header.frame_id = "uuv/dvl"
        vx, vy, vz = state.velocity_map.tolist()
        cx, cy, cz = rotate(R, cross(state.omega_body.tolist(), lever))  # lever-arm velocity
        v_true = rotate_t(R_sm, (vx + cx, vy + cy, vz + cz))
        std = self.velocity_std(math.sqrt(v_true[0] ** 2 + v_true[1] ** 2 + v_true[2] ** 2))
        # Draw every stream value each ping, so the noise sequence does not depend on lock.
        e = self._normals()
        msg.velocity_std_mps = std
        if lock:
            set_vec(msg.velocity, [v + n * std for v, n in zip(v_true, e[:3], strict=True)])
            msg.altitude_m = sum(ranges) / len(ranges) * self._cos_beam + e[3] * self.noise.altitude_std_m
        else:
            set_vec(msg.velocity, (NAN, NAN, NAN))
            msg.altitude_m = NAN
        msg.beam_ranges_m.extend([r if h else NAN for r, h in zip(ranges, hit, strict=True)])
        return msg
