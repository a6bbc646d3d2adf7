"""Random parts of the link model: delivery probability, Gilbert-Elliott bursts, latency.

Pure numpy; each direction owns one `LossModel` with its own generator, so the
traffic of one direction never changes the random draws of the other.
"""

from __future__ import annotations

import math

import numpy as np

from services.acoustic_link.params import LinkParams


def delivery_probability(p: LinkParams, range_m: float, size_bytes: int) -> float:
    """P_ok(r, n) of params.py (0 beyond the hard maximum range)."""
    if p.max_range_m is not None and range_m > p.max_range_m:
        return 0.0
    range_term = p.p_max
    if p.max_range_m is not None:
        range_term *= 1.0 - (range_m / p.max_range_m) ** p.range_exponent
    size_term = (1.0 - p.bit_error_rate) ** (8 * size_bytes)
    return max(0.0, range_term * size_term)


def serialization_s(p: LinkParams, size_bytes: int) -> float:
    return 0.0 if p.bitrate_bps is None else 8.0 * size_bytes / p.bitrate_bps


def propagation_s(p: LinkParams, range_m: float) -> float:
    return range_m / p.sound_speed_mps if p.propagation_delay else 0.0


class LossModel:
    """Decides each transmission's fate and draws its latency, reorder hold and duplicate."""

    def __init__(self, params: LinkParams, rng: np.random.Generator):
        self.p = params
        self.rng = rng
        self.bad = False  # Gilbert-Elliott state

    def _step_state(self) -> None:
        if self.p.burst_fraction <= 0:
            self.bad = False
            return
        u = self.rng.random()
        self.bad = u >= self.p.p_bad_to_good if self.bad else u < self.p.p_good_to_bad

    def fate(self, range_m: float, size_bytes: int) -> str:
        """'delivered' | 'lost_range' | 'lost_burst' | 'lost_random'."""
        self._step_state()  # the channel evolves with every transmission, even lost ones
        if self.p.max_range_m is not None and range_m > self.p.max_range_m:
            return "lost_range"
        if self.bad and self.rng.random() < self.p.burst_loss:
            return "lost_burst"
        p_ok = delivery_probability(self.p, range_m, size_bytes)
        if p_ok < 1.0 and self.rng.random() >= p_ok:
            return "lost_random"
        return "delivered"

    def latency_s(self) -> float:
        p = self.p
        base, jit = p.latency_s, p.latency_jitter_s
        if p.latency_distribution == "constant" or jit == 0:
            return base
        if p.latency_distribution == "uniform":
            return base + self.rng.uniform(0.0, jit)
        if p.latency_distribution == "normal":
            return max(0.0, self.rng.normal(base, jit))
        return base + self.rng.exponential(jit)

    def reorder_hold_s(self) -> float:
        if self.p.reorder_probability > 0 and self.rng.random() < self.p.reorder_probability:
            return self.rng.uniform(0.0, self.p.reorder_max_s)
        return 0.0

    def duplicate(self) -> bool:
        return self.p.duplicate_probability > 0 and self.rng.random() < self.p.duplicate_probability


def expected_delivery_ratio(p: LinkParams, range_m: float, size_bytes: int) -> float:
    """Long-run delivered fraction at a fixed range (stationary Gilbert-Elliott mixture)."""
    p_ok = delivery_probability(p, range_m, size_bytes)
    pi_b = p.burst_fraction
    return (1 - pi_b) * p_ok + pi_b * (1 - p.burst_loss) * p_ok


def ns(seconds: float) -> int:
    return int(math.floor(seconds * 1e9 + 0.5))
