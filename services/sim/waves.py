"""Surface gravity waves: the sea surface's elevation from a JONSWAP spectrum, as a sum of components.

A sea state (significant wave height Hs, peak period Tp, mean direction) is the JONSWAP spectrum

    S(w) = alpha g^2 w^-5 exp(-5/4 (wp / w)^4) gamma^r,   r = exp(-(w - wp)^2 / (2 s^2 wp^2)),
    s = 0.07 below the peak, 0.09 above it                (gamma = 1: Pierson-Moskowitz)

cut into `components` bands of equal width over [0.5 wp, 3 wp], each a long-crested deep-water
wave of amplitude a_i = sqrt(2 S(w_i) dw), wavenumber k_i = w_i^2 / g (the dispersion relation),
a random phase and, for a short-crested sea, a direction drawn uniformly within +/- spreading of
the mean. alpha is set so that the components' variance gives the Hs asked for exactly
(Hs = 4 sqrt(m0)). The elevation (m, up) at map north/east and sim time t is

    eta(n, e, t) = sum_i a_i cos(w_i t - k_i (n cos th_i + e sin th_i) + phi_i)

The simulator floats the USV's buoyancy points on it (services/sim/world.py), so the hull heaves,
rolls and pitches with the waves, and its GNSS antenna has a fix where it is above eta. The UUV
meets a calm surface: awash in waves at the start, a small AUV's antenna would lose most of its
GNSS fixes before the dive, and its navigation would not align by the time the autopilot must
command (sim.command_arm_s); that phase is not modelled.
Everything is drawn once from the run's seed: the same seed, the same sea.
"""

from __future__ import annotations

import math

import numpy as np

from services.sim.config import WaveConfig

GRAVITY = 9.81
BAND = (0.5, 3.0)  # the components span this many peak frequencies (nearly all of the spectrum's energy)


def jonswap(w: np.ndarray, wp: float, gamma: float) -> np.ndarray:
    """The JONSWAP shape (alpha = 1) at angular frequencies w (rad/s), peak wp."""
    sigma = np.where(w <= wp, 0.07, 0.09)
    r = np.exp(-((w - wp) ** 2) / (2.0 * sigma**2 * wp**2))
    return GRAVITY**2 * w**-5.0 * np.exp(-1.25 * (wp / w) ** 4) * gamma**r


class Waves:
    """The sea surface of one run (module doc); no components in a calm sea."""

    def __init__(self, cfg: WaveConfig, rng: np.random.Generator):
        self.cfg = cfg
        wp = 2.0 * math.pi / cfg.peak_period_s
        edges = np.linspace(BAND[0] * wp, BAND[1] * wp, cfg.components + 1)
        dw = float(edges[1] - edges[0])
        w = 0.5 * (edges[:-1] + edges[1:]) + rng.uniform(-0.5, 0.5, cfg.components) * dw * 0.5  # jittered: no repeat
        phase = rng.uniform(0.0, 2.0 * math.pi, cfg.components)
        spread = rng.uniform(-1.0, 1.0, cfg.components) * math.radians(cfg.spreading_deg)
        a = np.sqrt(2.0 * jonswap(w, wp, cfg.gamma) * dw)
        m0 = float(np.sum(a**2) / 2.0)
        a *= (cfg.significant_height_m / 4.0) / math.sqrt(m0) if cfg.significant_height_m > 0 else 0.0
        heading = math.radians(cfg.direction_deg) + spread
        k = w**2 / GRAVITY
        keep = a > 0.0
        self.amplitude_m, self.omega_rad_s, self.phase_rad = a[keep], w[keep], phase[keep]
        self.k_north, self.k_east = (k * np.cos(heading))[keep], (k * np.sin(heading))[keep]  # rad/m
        self._k = np.vstack([self.k_north, self.k_east])  # (2, N): points (P, 2) @ _k is each one's k . x

    @property
    def calm(self) -> bool:
        return not len(self.amplitude_m)

    def elevations(self, north, east, t_s: float) -> np.ndarray:
        """Sea surface height (m, up) above the mean at map points (north, east: arrays) and sim time t_s."""
        points = np.array([north, east], dtype=float).T  # (P, 2), or (2,) for one point
        return np.cos(self.omega_rad_s * t_s + self.phase_rad - points @ self._k) @ self.amplitude_m

    def elevation(self, north: float, east: float, t_s: float) -> float:
        return float(self.elevations(north, east, t_s))

    def significant_height(self) -> float:
        """4 sqrt(m0) of the components (m): the configured Hs."""
        return 4.0 * math.sqrt(float(np.sum(self.amplitude_m**2)) / 2.0)
