"""The modems' clocks in one-way travel time ranges: a range bias that drifts (graph.owtt_clock_drift).

A range is c (t_arrival - t_emitted) with the arrival stamped by the UUV's clock and the emission by
the USV's, so it carries c times the clocks' offset, which drifts: a temperature-compensated crystal
~1 ppm (1.5 mm/s of range, 4 m over a 45-minute dive), an oven one ~0.01 ppm.  The bias is the chain
C(i) = [b (m) at the epoch of C(i), rate (m/s)], one variable per graph.owtt_bias_segment_ranges ranges:

    range:    |R r + t - L(j)| + b_i + rate_i tau = c (t_arrival - t_emitted),   tau = t - epoch_i
    between:  b_{i+1} = b_i + rate_i dt (+ a phase walk),  rate_{i+1} = rate_i (+ a rate walk)

(the AHRS offset chain's drift model, heading_factor.py, with a clock's noise on both rows).
Jacobians (right perturbation of Pose3 [phi, rho]): d|p - L|/d pose = u^T [-R [r]x, R],
d/dL = -u^T, d/dC = [1, tau], u the unit line of sight L -> p.
"""

from __future__ import annotations

import math

import gtsam
import numpy as np

from coopnav.geometry import skew

from .heading_factor import drift_between

MIN_STD = 1e-12  # keeps a zero walk from making a singular noise model


def clock_range_factor(x_key: int, l_key: int, c_key: int, range_m: float, tau_s: float, lever: np.ndarray,
                       model) -> gtsam.CustomFactor:
    """Range range_m from the USV transducer L(j) to the transponder (body lever arm) of pose x_key, biased by
    C(i) = [b, rate] tau_s after its epoch."""
    lever = np.asarray(lever, dtype=float)
    lever_skew = skew(lever)
    H_c = np.array([[1.0, tau_s]])

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        x, point, clock = this.keys()
        T = values.atPose3(x)
        R = T.rotation().matrix()
        d = R @ lever + T.translation() - values.atPoint3(point)
        r = float(np.linalg.norm(d))
        if H is not None:
            u = d / max(r, 1e-9)
            H[0] = (u @ np.hstack([-R @ lever_skew, R])).reshape(1, 6)
            H[1] = -u.reshape(1, 3)
            H[2] = H_c
        c = values.atVector(clock)
        return np.array([r + float(c[0]) + float(c[1]) * tau_s - range_m])

    return gtsam.CustomFactor(model, [x_key, l_key, c_key], error)


def clock_prior(c_key: int, bias_std_m: float, rate_std_mps: float) -> gtsam.PriorFactorVector:
    """C(0) ~ N([0, 0], diag(bias_std_m, rate_std_mps)^2): synchronized at the dive, drift unknown."""
    sigmas = np.array([max(bias_std_m, MIN_STD), max(rate_std_mps, MIN_STD)])
    return gtsam.PriorFactorVector(c_key, np.zeros(2), gtsam.noiseModel.Diagonal.Sigmas(sigmas))


def clock_between(a_key: int, b_key: int, dt_s: float, bias_walk: float, rate_walk: float) -> gtsam.CustomFactor:
    """The drift model from C(i) (key a) to C(i+1) (key b, dt_s later): walks in m/sqrt(s) and m/s/sqrt(s)."""
    root_dt = math.sqrt(max(dt_s, 0.0))
    return drift_between(a_key, b_key, dt_s,
                         np.array([max(bias_walk * root_dt, MIN_STD), max(rate_walk * root_dt, MIN_STD)]))


def propagate(c: np.ndarray, P: np.ndarray, tau_s: float) -> tuple[float, float]:
    """The bias tau_s after the epoch of C = c (covariance P): estimate m, variance m^2."""
    J = np.array([1.0, tau_s])
    return float(c[0] + c[1] * tau_s), float(J @ P @ J)
