"""A sound-speed profile c(z) and the travel time of a straight ray through it.

The profile is piecewise linear in depth between (depth m, speed m/s) points, constant above the first
and below the last (a CTD or XBT cast, say). A straight ray from depth z1 to z2 spends in each depth
slice the same fraction of its length, so its travel time is its length times the mean slowness
(1/c) over [z1, z2]; 1 / mean slowness is the harmonic-mean sound speed USBL and OWTT systems use.
Refraction bends real rays and changes their time slightly; over the ~100 m and steep angles between a
USV and a UUV that is millimetres to centimetres, well below what the harmonic mean itself corrects
(decimetres against one constant speed), so it is not modelled. Over a linear piece c = a + b z the slowness integrates to ln(c2/c1) / b.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


class SoundSpeedProfile:
    def __init__(self, points: Sequence[tuple[float, float]]):
        """points: (depth m, sound speed m/s), depths strictly increasing, speeds > 0."""
        if len(points) < 1:
            raise ValueError("a sound-speed profile needs at least one (depth, speed) point")
        z = np.array([float(p[0]) for p in points])
        c = np.array([float(p[1]) for p in points])
        if np.any(np.diff(z) <= 0):
            raise ValueError("sound-speed profile depths must strictly increase")
        if np.any(c <= 0) or not np.all(np.isfinite(c)) or not np.all(np.isfinite(z)):
            raise ValueError("sound-speed profile speeds must be finite and > 0")
        self.z, self.c = z, c
        # cumulative slowness integral S(z_i) = int_{z_0}^{z_i} dz / c at the points
        seg = [_slowness_integral(z[i], c[i], z[i + 1], c[i + 1]) for i in range(len(z) - 1)]
        self._S = np.concatenate([[0.0], np.cumsum(seg)])

    @classmethod
    def constant(cls, speed_mps: float) -> SoundSpeedProfile:
        return cls([(0.0, speed_mps)])

    def speed(self, depth_m: float) -> float:
        return float(np.interp(depth_m, self.z, self.c))

    def _integral(self, depth_m: float) -> float:
        """int_{z_0}^{depth} dz / c(z) (negative above z_0)."""
        z, c = self.z, self.c
        if depth_m <= z[0]:
            return (depth_m - z[0]) / c[0]
        if depth_m >= z[-1]:
            return self._S[-1] + (depth_m - z[-1]) / c[-1]
        i = int(np.searchsorted(z, depth_m, side="right")) - 1
        return self._S[i] + _slowness_integral(z[i], c[i], depth_m, self.speed(depth_m))

    def mean_slowness(self, z1_m: float, z2_m: float) -> float:
        """Mean of 1/c over the depths between z1 and z2, s/m (1/c at z1 when they are equal)."""
        if abs(z2_m - z1_m) < 1e-9:
            return 1.0 / self.speed(z1_m)
        return (self._integral(z2_m) - self._integral(z1_m)) / (z2_m - z1_m)

    def harmonic_mean_speed(self, z1_m: float, z2_m: float) -> float:
        return 1.0 / self.mean_slowness(z1_m, z2_m)

    def travel_time(self, a: np.ndarray, b: np.ndarray) -> float:
        """Straight-ray travel time between map points a and b (NED: index 2 is depth), s."""
        return float(np.linalg.norm(np.asarray(b) - np.asarray(a))) * self.mean_slowness(float(a[2]), float(b[2]))


def _slowness_integral(z1: float, c1: float, z2: float, c2: float) -> float:
    """int dz / c over [z1, z2] with c linear from c1 to c2."""
    if abs(c2 - c1) < 1e-12 * c1:
        return (z2 - z1) / c1
    b = (c2 - c1) / (z2 - z1)
    return math.log(c2 / c1) / b
