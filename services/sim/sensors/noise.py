"""Seeded noise streams: one numpy Generator per named stream, all from the scenario seed.

A stream's generator depends only on (seed, name), so adding a sensor never changes the
noise of another one, and the same seed gives identical sensor streams.
"""

from __future__ import annotations

import zlib

import numpy as np

from coopnav.geometry import euler_to_rot
from coopnav.vehicles import Mount


def stream(seed: int, name: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(name.encode())]))


def mount_rotation(mount: Mount) -> np.ndarray:
    """Sensor -> body rotation of a mount."""
    return euler_to_rot(*mount.rpy_rad)


class Schedule:
    """Fires at multiples of the period (first at one period), on the first step at or after each."""

    def __init__(self, rate_hz: float):
        self.period_ns = int(round(1e9 / rate_hz))
        self.next_ns = self.period_ns

    def due(self, now_ns: int) -> bool:
        if now_ns < self.next_ns:
            return False
        self.next_ns += self.period_ns
        if self.next_ns <= now_ns:  # a step longer than the period: never fire a backlog
            self.next_ns = now_ns + self.period_ns
        return True
