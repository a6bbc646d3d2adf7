"""The UUV as the USV sees it: the latest USBL fixes, a velocity estimate, a short prediction;
and where the UUV last reported itself (its uuv_status packet: its own navigation estimate)."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class Fix:
    t_s: float  # measurement time (sim), s
    north: float
    east: float
    depth: float
    slant_range_m: float


class UuvTrack:
    def __init__(self, window_s: float = 20.0):
        self.window_s = window_s
        self.fixes: deque[Fix] = deque()
        self.rejected = 0
        self._velocity: tuple[float, float] | None = None  # of the fixes now held (they change at the fix rate)

    def add(self, fix: Fix) -> bool:
        if not all(math.isfinite(v) for v in (fix.t_s, fix.north, fix.east, fix.depth, fix.slant_range_m)):
            self.rejected += 1
            return False
        if self.fixes and fix.t_s <= self.fixes[-1].t_s:
            self.rejected += 1  # duplicate or out of order: keep the track monotonic
            return False
        self.fixes.append(fix)
        while self.fixes and fix.t_s - self.fixes[0].t_s > self.window_s:
            self.fixes.popleft()
        self._velocity = None
        return True

    @property
    def last(self) -> Fix | None:
        return self.fixes[-1] if self.fixes else None

    def age(self, now_s: float) -> float:
        return math.inf if not self.fixes else now_s - self.fixes[-1].t_s

    def velocity(self) -> tuple[float, float]:
        """Least-squares horizontal velocity over the window (m/s, map); zero with < 3 fixes.
        Asked every control step (10 Hz), computed once per new fix (1 Hz)."""
        if self._velocity is None:
            self._velocity = self._fit_velocity()
        return self._velocity

    def _fit_velocity(self) -> tuple[float, float]:
        if len(self.fixes) < 3:
            return 0.0, 0.0
        t0 = self.fixes[0].t_s
        ts = [f.t_s - t0 for f in self.fixes]
        tm = sum(ts) / len(ts)
        den = sum((t - tm) ** 2 for t in ts)
        if den < 1e-6:
            return 0.0, 0.0
        out = []
        for attr in ("north", "east"):
            ys = [getattr(f, attr) for f in self.fixes]
            ym = sum(ys) / len(ys)
            out.append(sum((t - tm) * (y - ym) for t, y in zip(ts, ys, strict=True)) / den)
        return out[0], out[1]

    def predict(self, now_s: float, max_s: float) -> tuple[float, float]:
        f = self.last
        vn, ve = self.velocity()
        dt = max(0.0, min(max_s, now_s - f.t_s))
        return f.north + vn * dt, f.east + ve * dt


@dataclass(frozen=True)
class Reported:
    """The UUV's own estimate from a uuv_status packet (map frame)."""

    t_s: float  # time of the estimate (sim), s
    north: float
    east: float
    heading_rad: float
    speed_mps: float  # through the water

    def predict(self, now_s: float, max_s: float) -> tuple[float, float]:
        """Dead-reckoned on along its heading at its speed (the UUV keeps going between packets)."""
        dt = max(0.0, min(max_s, now_s - self.t_s))
        vn, ve = self.velocity()
        return self.north + vn * dt, self.east + ve * dt

    def velocity(self) -> tuple[float, float]:
        return self.speed_mps * math.cos(self.heading_rad), self.speed_mps * math.sin(self.heading_rad)

    @staticmethod
    def from_status(delivered_s: float, status) -> Reported:
        """status: coopnav.uuv_status.UuvStatus delivered at delivered_s; its estimate time is a uint32
        of ms (wraps every ~49.7 days), taken as the latest such time at or before the delivery."""
        back_ms = (int(round(delivered_s * 1000)) - status.time_ms) % 2**32
        return Reported(delivered_s - back_ms / 1000, status.north_m, status.east_m, status.heading_rad, status.speed_mps)
