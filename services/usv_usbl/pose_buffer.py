"""Time-indexed buffers of the USV's GNSS positions and AHRS attitudes, interpolated at a time.

Besides the usable samples, a buffer remembers the time of every sample its stream spoke
(`see`, also for invalid or rejected ones): a stream arrives in time order, so once it has
spoken at or after t (`reached(t)`), nothing it sends later can change the value at t.
"""

from __future__ import annotations

import bisect
import math

import numpy as np


def slerp(q0: np.ndarray, q1: np.ndarray, f: float) -> np.ndarray:
    """Spherical interpolation of unit quaternions (w, x, y, z), shortest arc."""
    d = float(np.dot(q0, q1))
    if d < 0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + f * (q1 - q0)
    else:
        th = math.acos(d)
        q = (math.sin((1 - f) * th) * q0 + math.sin(f * th) * q1) / math.sin(th)
    return q / np.linalg.norm(q)


class SampleBuffer:
    """Samples (t_ns, value) kept in time order for `horizon_ns`; linear or slerp interpolation."""

    def __init__(self, horizon_ns: int, quaternion: bool = False):
        self.horizon_ns = horizon_ns
        self.quaternion = quaternion
        self.times: list[int] = []
        self.values: list[np.ndarray] = []
        self.spoken: list[int] = []  # times of every sample seen (valid or not), ascending

    def see(self, t_ns: int) -> None:
        """The stream spoke at t_ns (a usable sample or not)."""
        if self.spoken and t_ns <= self.spoken[-1]:
            return  # a stream never goes back; a repeat adds nothing
        self.spoken.append(t_ns)
        cut = bisect.bisect_left(self.spoken, t_ns - self.horizon_ns)
        if cut:
            del self.spoken[:cut]

    def reached(self, t_ns: int) -> bool:
        return bool(self.spoken) and self.spoken[-1] >= t_ns

    def first_spoken_at_or_after(self, t_ns: int) -> int | None:
        i = bisect.bisect_left(self.spoken, t_ns)
        return self.spoken[i] if i < len(self.spoken) else None

    def add(self, t_ns: int, value) -> None:
        self.see(t_ns)
        v = np.asarray(value, dtype=float)
        if self.quaternion:
            v = v / np.linalg.norm(v)
        i = bisect.bisect_right(self.times, t_ns)
        if i > 0 and self.times[i - 1] == t_ns:
            self.values[i - 1] = v  # same stamp: keep the newest
            return
        self.times.insert(i, t_ns)
        self.values.insert(i, v)
        cut = bisect.bisect_left(self.times, self.times[-1] - self.horizon_ns)
        if cut:
            del self.times[:cut], self.values[:cut]

    @property
    def latest_ns(self) -> int | None:
        return self.times[-1] if self.times else None

    def covers(self, t_ns: int) -> bool:
        return bool(self.times) and self.times[0] <= t_ns <= self.times[-1]

    def at(self, t_ns: int, max_extrapolation_ns: int = 0) -> np.ndarray | None:
        """Value at t_ns: interpolated inside; up to max_extrapolation_ns before the first
        sample held, after the last extrapolated at the last interval's (angular) velocity."""
        if not self.times:
            return None
        if t_ns <= self.times[0]:
            return self.values[0].copy() if self.times[0] - t_ns <= max_extrapolation_ns else None
        if t_ns >= self.times[-1]:
            if t_ns - self.times[-1] > max_extrapolation_ns:
                return None
            if len(self.times) < 2 or t_ns == self.times[-1]:
                return self.values[-1].copy()
            (t0, t1), (v0, v1) = self.times[-2:], self.values[-2:]
            f = 1.0 + (t_ns - t1) / (t1 - t0)  # constant (angular) velocity of the last interval
            return slerp(v0, v1, f) if self.quaternion else v0 + f * (v1 - v0)
        i = bisect.bisect_right(self.times, t_ns)
        t0, t1 = self.times[i - 1], self.times[i]
        f = (t_ns - t0) / (t1 - t0)
        v0, v1 = self.values[i - 1], self.values[i]
        return slerp(v0, v1, f) if self.quaternion else v0 + f * (v1 - v0)
