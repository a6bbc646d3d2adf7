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


class NormalBlocks:
    """A sensor's standard normals, `per_sample` per sample, drawn from its stream `samples` samples at a
    time: numpy's per-call cost dominated a sample's few values. The same stream, value for value."""

    def __init__(self, rng: np.random.Generator, per_sample: int, samples: int = 64):
        self.rng, self.per_sample, self.samples = rng, per_sample, samples
        self._block: list[float] = []

    def next(self) -> list[float]:
        if not self._block:
            self._block = self.rng.standard_normal(self.per_sample * self.samples).tolist()[::-1]  # popped from the end
        b = self._block
        return [b.pop() for _ in range(self.per_sample)]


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
