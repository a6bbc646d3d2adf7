"""DVL: four Janus beams ray-cast to the seafloor; bottom lock needs every beam to return.

Water track: the velocity relative to a water layer out to `water_layer_far_m` along the beams,
valid when every beam's layer lies in the water (the seafloor beyond it, the transducer below the
surface). The layer moves with the current at the vehicle plus an offset (shear, internal waves: a
first-order Gauss-Markov process, the scenario's `current.layer_offset_std_mps` / `_tau_s`), so
water track gives R^T (v - c - offset). Its noise is drawn from a stream of its own: bottom-track samples
are the same with or without it.
"""

from __future__ import annotations

import math

import numpy as np

from coopnav.geometry import set_vec
from coopnav.profiles import DvlNoise
from coopnav.schemas import msgs
from coopnav.vehicles import Mount
from services.sim.dynamics import cross, matmul, rotate, rotate_t
from services.sim.sensors.noise import NormalBlocks, mount_rotation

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
        water_rng=None,
        water_layer_far_m: float = 8.0,
        layer_offset_std_mps: float = 0.0,
        layer_offset_tau_s: float = 300.0,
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
        self._normals = NormalBlocks(rng, 4).next  # velocity 3, altitude 1
        self.water_rng = water_rng  # None: no water track (v1 samples)
        self.water_layer_far_m = water_layer_far_m
        self.layer_offset_std = layer_offset_std_mps
        self.layer_offset_tau_s = layer_offset_tau_s
        self._water_normals = NormalBlocks(water_rng, 5).next if water_rng is not None else None  # velocity 3, offset 2
        self._offset: tuple[float, float] | None = None  # the layer's horizontal velocity offset (map n, e), m/s
        self._offset_t_s = 0.0

    def velocity_std(self, speed: float) -> float:
        """1-sigma per component: percent-of-speed and absolute terms in quadrature (m/s)."""
        return math.hypot(self.noise.velocity_percent / 100.0 * speed, self.noise.velocity_std_mps)

    def water_velocity_std(self, speed: float) -> float:
        return math.hypot(self.noise.water_track_percent / 100.0 * speed, self.noise.water_track_std_mps)

    def _layer_offset(self, t_s: float, n: list[float]) -> tuple[float, float]:
        sd = self.layer_offset_std
        if self._offset is None:
            self._offset = (n[0] * sd, n[1] * sd)
        else:
            a = math.exp(-max(t_s - self._offset_t_s, 0.0) / self.layer_offset_tau_s)
            q = sd * math.sqrt(1.0 - a * a)
            self._offset = (a * self._offset[0] + q * n[0], a * self._offset[1] + q * n[1])
        self._offset_t_s = t_s
        return self._offset

    def _water_track(self, msg, state, world, R_sm, depth_m, ranges, w_lever) -> None:
        n = self._water_normals()
        ox, oy = self._layer_offset(world.time_s, n[3:])
        in_water = depth_m > 0.0 and all(not math.isfinite(r) or r > self.water_layer_far_m for r in ranges)
        vx, vy, vz = state.velocity_map.tolist()
        cx, cy, cz = state.current_map.tolist()
        wx, wy, wz = w_lever
        v_rel = rotate_t(R_sm, (vx - cx - ox + wx, vy - cy - oy + wy, vz - cz + wz))
        std = self.water_velocity_std(math.sqrt(v_rel[0] ** 2 + v_rel[1] ** 2 + v_rel[2] ** 2))
        msg.water_velocity_std_mps = std
        msg.water_track = in_water
        if in_water:
            set_vec(msg.water_velocity, [v + e * std for v, e in zip(v_rel, n[:3], strict=True)])
        else:
            set_vec(msg.water_velocity, (NAN, NAN, NAN))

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
        if self.water_rng is not None:
            self._water_track(msg, state, world, R_sm, pz + lz, ranges, (cx, cy, cz))
        return msg
