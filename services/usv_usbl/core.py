"""USBL fix core: buffers the USV pose, waits until it brackets each ping, computes the fix.

Pure (no zenoh). The shell feeds GNSS antenna positions, AHRS attitudes and raw
USBL measurements with their sample times, and polls for finished fixes.
A measurement is resolved as soon as both buffers bracket its ping time; after
`max_wait_ns` of sim time it is resolved with the pose extrapolated by at most
`max_extrapolation_ns`, or dropped (counted "no_pose").
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from coopnav import geometry
from services.usv_usbl.fixmodel import FixNoise, Mounts, fix_covariance, transponder_position
from services.usv_usbl.pose_buffer import SampleBuffer


@dataclass(frozen=True)
class Measurement:
    ping_id: int
    sample_ns: int  # ping time
    slant_range_m: float
    horizontal_angle_rad: float
    vertical_angle_rad: float


@dataclass(frozen=True)
class Fix:
    sample_ns: int
    ping_id: int
    position: np.ndarray  # UUV transponder, map NED, m
    covariance: np.ndarray  # 3x3, m^2
    slant_range_m: float
    transceiver_position: np.ndarray  # map NED, m


class UsblCore:
    def __init__(
        self,
        mounts: Mounts,
        noise: FixNoise,
        ahrs_rotation_bs: np.ndarray | None = None,
        max_wait_ns: int = 500_000_000,
        max_extrapolation_ns: int = 250_000_000,
        buffer_ns: int = 10_000_000_000,
    ):
        self.mounts = mounts
        self.noise = noise
        self.R_bs = np.eye(3) if ahrs_rotation_bs is None else np.asarray(ahrs_rotation_bs, dtype=float)
        self.max_wait_ns = max_wait_ns
        self.max_extrapolation_ns = max_extrapolation_ns
        self.gnss = SampleBuffer(buffer_ns)
        self.attitude = SampleBuffer(buffer_ns, quaternion=True)  # body -> map
        self.pending: list[Measurement] = []
        self.counters: Counter[str] = Counter()

    # ------------------------------------------------------------------ inputs
    def add_gnss(self, t_ns: int, antenna_map) -> None:
        p = np.asarray(antenna_map, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            self.counters["bad_gnss"] += 1
            return
        self.gnss.add(t_ns, p)

    def add_ahrs(self, t_ns: int, q_sensor_to_map) -> None:
        q = np.asarray(q_sensor_to_map, dtype=float)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 0.5:
            self.counters["bad_ahrs"] += 1
            return
        R_map_body = geometry.quat_to_rot(q / np.linalg.norm(q)) @ self.R_bs.T
        self.attitude.add(t_ns, geometry.rot_to_quat(R_map_body))

    def add_measurement(self, m: Measurement) -> None:
        values = (m.slant_range_m, m.horizontal_angle_rad, m.vertical_angle_rad)
        if not all(np.isfinite(values)) or m.slant_range_m <= 0:
            self.counters["bad_measurement"] += 1
            return
        self.pending.append(m)

    # ------------------------------------------------------------------ output
    def poll(self, now_ns: int) -> list[Fix]:
        fixes, waiting = [], []
        for m in self.pending:
            t = m.sample_ns
            if self.gnss.covers(t) and self.attitude.covers(t):
                fixes.append(self._fix(m, self.gnss.at(t), self.attitude.at(t)))
            elif now_ns - t >= self.max_wait_ns:
                p, q = (
                    self.gnss.at(t, self.max_extrapolation_ns),
                    self.attitude.at(t, self.max_extrapolation_ns),
                )
                if p is None or q is None:
                    self.counters["no_pose"] += 1
                else:
                    self.counters["extrapolated_pose"] += 1
                    fixes.append(self._fix(m, p, q))
            else:
                waiting.append(m)
        self.pending = waiting
        self.counters["fixes"] += len(fixes)
        return fixes

    def _fix(self, m: Measurement, antenna_map: np.ndarray, q_body: np.ndarray) -> Fix:
        rpy = geometry.quat_to_euler(q_body)
        args = (m.slant_range_m, m.horizontal_angle_rad, m.vertical_angle_rad)
        pos, transceiver = transponder_position(*args, antenna_map, rpy, self.mounts)
        cov = fix_covariance(*args, rpy, self.mounts, self.noise)
        return Fix(m.sample_ns, m.ping_id, pos, cov, m.slant_range_m, transceiver)
