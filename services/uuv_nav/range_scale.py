"""The USBL's range scale in the pose graph (graph.usbl_range_scale): its sound-speed error, estimated.

A USBL turns each ping's two-way travel time into a slant range with the sound speed it was given; in
water whose speed varies with depth every range is the true one times k = (assumed speed) x (mean
slowness between the two depths: for a straight ray it depends on the transceiver's and the transponder's
depth alone), so a fix is the transceiver T plus k times the true line of sight. A fix that carries its
measured line of sight d = z - T (usbl_fix version 2) gives T, and then, with z_p the transponder's depth,

    fix:      T + k (R r + t - T) = z,   T = z - d,   k = 1 + (s_i + g_i (z_p - z_i)) / 1000
    between:  s_{i+1} = s_i + g_i (z_{i+1} - z_i),  g_{i+1} = g_i  (+ random walks in time)

S(i) = [s_i, g_i]: the scale error in parts per thousand at depth z_i (S(i)'s first fix) and its
gradient with depth, per mille per metre (in a thermocline k moves ~2e-4 per metre the UUV descends;
per mille units keep iSAM2's absolute relinearisation and wildfire thresholds small against the scale).
One variable per usbl_range_scale_segment_fixes fixes, joined by the depth model, so the graph stays a
chain (as C(i) over time, range_clock.py). Jacobians (right perturbation of Pose3 [phi, rho]), H_p =
[-R [r]x, R] the transponder's: k H_p + (p - T) (g / 1000) H_p[down], and (p - T) [1, z_p - z_i] / 1000.

One-way travel time ranges have the same error (the UUV turns travel times into ranges with the speed it
believes, graph.owtt_range_scale), as their own chain R(i) of the same form:

    range:    k |R r + t - L(j)| (+ the clock bias B(i) or C(i)) = c (t_arrival - t_emitted)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import S

from coopnav.geometry import skew

from .heading_factor import drift_between

PER_MILLE = 1e3  # S(i) units per unit of scale
MIN_STD = 1e-9  # keeps a zero walk from making a singular noise model


def scale_at(x: np.ndarray, z_ref: float, z: float) -> float:
    """k at depth z from S(i) = x, whose epoch depth is z_ref."""
    return 1.0 + (float(x[0]) + float(x[1]) * (z - z_ref)) / PER_MILLE


def scaled_fix_factor(x_key: int, s_key: int, z_ref: float, z: np.ndarray, line_of_sight: np.ndarray,
                      lever: np.ndarray, model) -> gtsam.CustomFactor:
    """Fix z (map) of the transponder at body lever arm r of pose x_key, ranged by a USBL whose scale is
    S(s_key) (epoch depth z_ref), measured along line_of_sight from its transceiver."""
    z = np.asarray(z, dtype=float)
    transceiver = z - np.asarray(line_of_sight, dtype=float)
    lever = np.asarray(lever, dtype=float)
    lever_skew = skew(lever)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        x, s = this.keys()
        T = values.atPose3(x)
        R = T.rotation().matrix()
        p = R @ lever + T.translation()
        true_los = p - transceiver
        v = values.atVector(s)
        k = scale_at(v, z_ref, p[2])
        if H is not None:
            H_p = np.hstack([-R @ lever_skew, R])
            H[0] = k * H_p + np.outer(true_los, H_p[2]) * (v[1] / PER_MILLE)
            H[1] = np.outer(true_los, [1.0, p[2] - z_ref]) / PER_MILLE
        return transceiver + k * true_los - z

    return gtsam.CustomFactor(model, [x_key, s_key], error)


def scaled_range_factor(x_key: int, l_key: int, s_key: int, z_ref: float, range_m: float, lever: np.ndarray,
                        model, bias: tuple[int, float | None] | None = None) -> gtsam.CustomFactor:
    """Range range_m from the USV transducer L(l_key) to the transponder (body lever arm) of pose x_key, scaled by
    R(s_key) (epoch depth z_ref); bias = (B(i) key, None) adds that double, (C(i) key, tau_s) adds c0 + c1 tau."""
    lever = np.asarray(lever, dtype=float)
    lever_skew = skew(lever)
    keys = [x_key, l_key, s_key] + ([bias[0]] if bias is not None else [])
    tau = None if bias is None else bias[1]

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        T = values.atPose3(x_key)
        R = T.rotation().matrix()
        p = R @ lever + T.translation()
        d = p - values.atPoint3(l_key)
        r = float(np.linalg.norm(d))
        v = values.atVector(s_key)
        k = scale_at(v, z_ref, p[2])
        b = 0.0
        if bias is not None:
            b = values.atDouble(bias[0]) if tau is None else float(values.atVector(bias[0]) @ [1.0, tau])
        if H is not None:
            u = d / max(r, 1e-9)
            H_p = np.hstack([-R @ lever_skew, R])
            H[0] = (k * (u @ H_p) + r * (v[1] / PER_MILLE) * H_p[2]).reshape(1, 6)
            H[1] = (-k * u).reshape(1, 3)
            H[2] = np.array([[r, r * (p[2] - z_ref)]]) / PER_MILLE
            if bias is not None:
                H[3] = np.array([[1.0]]) if tau is None else np.array([[1.0, tau]])
        return np.array([k * r + b - range_m])

    return gtsam.CustomFactor(model, keys, error)


@dataclass
class ScaleVariable:
    """The scale variable a fix uses, and what is known of it before the fix."""

    i: int
    key: int  # S(i)
    new: list  # [(factor, first guess)] making S(i) (its prior, or the depth model from S(i-1)); [] if current
    x: np.ndarray  # [s per mille, g per mille / m] at its epoch depth
    P: np.ndarray  # its 2x2 covariance
    z_ref: float  # its epoch depth, m

    def at(self, z: float) -> tuple[float, float]:
        """(k, 1-sigma of k) at depth z."""
        J = np.array([1.0, z - self.z_ref])
        return scale_at(self.x, self.z_ref, z), math.sqrt(max(float(J @ self.P @ J), 0.0)) / PER_MILLE


class ScaleChain:
    """S(0), S(1), ... (or another symbol's): which variable a fix or range joins, and the chain's bookkeeping."""

    def __init__(self, prior_std: float, gradient_prior_std: float, walk: float, gradient_walk: float,
                 segment_fixes: int, symbol=S):
        self.symbol = symbol
        # Config in units of scale (per metre, per sqrt(s)); the variables in per mille.
        self.prior_sigmas = np.array([prior_std, gradient_prior_std]) * PER_MILLE
        self.walks = np.array([walk, gradient_walk]) * PER_MILLE
        self.segment_fixes = segment_fixes
        self.i: int | None = None  # the current variable (None: no fix has used one)
        self.z_ref = 0.0
        self.members = 0
        self.t_last_ns = 0

    def variable_for(self, isam: gtsam.ISAM2, t_ns: int, z: float) -> ScaleVariable:
        """The variable of a fix at t_ns with the transponder at depth z."""
        sym = self.symbol
        if self.i is None:
            prior = gtsam.PriorFactorVector(sym(0), np.zeros(2), gtsam.noiseModel.Diagonal.Sigmas(self.prior_sigmas))
            return ScaleVariable(0, sym(0), [(prior, np.zeros(2))], np.zeros(2), np.diag(self.prior_sigmas**2), z)
        x = np.asarray(isam.calculateEstimateVector(sym(self.i)))
        P = np.asarray(isam.marginalCovariance(sym(self.i)))
        if self.members < self.segment_fixes:
            return ScaleVariable(self.i, sym(self.i), [], x, P, self.z_ref)
        dz = z - self.z_ref
        dt = max(t_ns - self.t_last_ns, 0) * 1e-9
        sigmas = np.maximum(self.walks * math.sqrt(dt), MIN_STD)
        between = drift_between(sym(self.i), sym(self.i + 1), dz, sigmas)
        F = np.array([[1.0, dz], [0.0, 1.0]])
        x_new = F @ x
        return ScaleVariable(self.i + 1, sym(self.i + 1), [(between, x_new)], x_new, F @ P @ F.T + np.diag(sigmas**2), z)

    def used(self, var: ScaleVariable, t_ns: int) -> None:
        """A fix with var went into the graph (the chain advances only then)."""
        self.members = 1 if var.i != self.i else self.members + 1
        self.i, self.z_ref = var.i, var.z_ref
        self.t_last_ns = max(self.t_last_ns, t_ns)
