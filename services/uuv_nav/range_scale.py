"""The USBL's range scale in the pose graph (graph.usbl_range_scale): its sound-speed error, estimated.

A USBL turns each ping's two-way travel time into a slant range with the sound speed it was given; in
water whose speed differs along the path every range is the true one times k = (assumed speed) x
(mean slowness of the path), so a fix is the transceiver T plus k times the true line of sight. A fix
that carries its measured line of sight d = z - T (usbl_fix version 2) gives T, and then

    fix:      T + k (R r + t - T) = z,   T = z - d,   k = 1 + s / 1000
    between:  s_{i+1} = s_i  (+ a random walk: the path's mean slowness moves with the UUV's depth)

with S(i) = s, the scale error in parts per thousand (iSAM2's relinearisation and wildfire thresholds are
absolute: in these units 0.05 and 0.001 are 5e-5 and 1e-6 of scale), one variable per
usbl_range_scale_segment_fixes fixes, joined by the walk, so the graph stays a chain (as B(i) and A(j)).
Jacobians (right perturbation of Pose3 [phi, rho]): k [-R [r]x, R] and (R r + t - T) / 1000.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import S

from coopnav.geometry import skew

PER_MILLE = 1e3  # S(i) units per unit of scale
MIN_STD = 1e-9  # keeps a zero walk from making a singular noise model


def scale(s_per_mille: float) -> float:
    """k from the variable's value."""
    return 1.0 + s_per_mille / PER_MILLE


def scaled_fix_factor(x_key: int, s_key: int, z: np.ndarray, line_of_sight: np.ndarray, lever: np.ndarray,
                      model) -> gtsam.CustomFactor:
    """Fix z (map) of the transponder at body lever arm r of pose x_key, ranged by a USBL whose scale is
    1 + S(s_key) / 1000, measured along line_of_sight from its transceiver."""
    z = np.asarray(z, dtype=float)
    transceiver = z - np.asarray(line_of_sight, dtype=float)
    lever = np.asarray(lever, dtype=float)
    lever_skew = skew(lever)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        x, s = this.keys()
        T = values.atPose3(x)
        R = T.rotation().matrix()
        true_los = R @ lever + T.translation() - transceiver
        k = scale(values.atDouble(s))
        if H is not None:
            H[0] = k * np.hstack([-R @ lever_skew, R])
            H[1] = (true_los / PER_MILLE).reshape(3, 1)
        return transceiver + k * true_los - z

    return gtsam.CustomFactor(model, [x_key, s_key], error)


@dataclass
class ScaleVariable:
    """The scale variable a fix uses, and what is known of it before the fix."""

    i: int
    key: int  # S(i)
    new: list  # [(factor, first guess)] making S(i) (its prior, or the walk from S(i-1)); [] for the current one
    estimate: float  # per mille
    variance: float  # per mille^2


class ScaleChain:
    """S(0), S(1), ...: which variable a fix at t_ns joins, and the chain's bookkeeping."""

    def __init__(self, prior_std: float, walk: float, segment_fixes: int):
        self.prior_std = prior_std * PER_MILLE  # config in units of scale; the variable in per mille
        self.walk = walk * PER_MILLE
        self.segment_fixes = segment_fixes
        self.i: int | None = None  # the current variable (None: no fix has used one)
        self.members = 0
        self.t_last_ns = 0

    def variable_for(self, isam: gtsam.ISAM2, t_ns: int) -> ScaleVariable:
        if self.i is None:
            prior = gtsam.PriorFactorDouble(S(0), 0.0, gtsam.noiseModel.Isotropic.Sigma(1, self.prior_std))
            return ScaleVariable(0, S(0), [(prior, 0.0)], 0.0, self.prior_std**2)
        s = float(isam.calculateEstimateDouble(S(self.i)))
        var = float(isam.marginalCovariance(S(self.i))[0, 0])
        if self.members < self.segment_fixes:
            return ScaleVariable(self.i, S(self.i), [], s, var)
        dt = max(t_ns - self.t_last_ns, 0) * 1e-9
        walk_std = max(self.walk * math.sqrt(dt), MIN_STD)
        between = gtsam.BetweenFactorDouble(S(self.i), S(self.i + 1), 0.0, gtsam.noiseModel.Isotropic.Sigma(1, walk_std))
        return ScaleVariable(self.i + 1, S(self.i + 1), [(between, s)], s, var + walk_std**2)

    def used(self, var: ScaleVariable, t_ns: int) -> None:
        """A fix with var went into the graph (the chain advances only then)."""
        self.members = 1 if var.i != self.i else self.members + 1
        self.i = var.i
        self.t_last_ns = max(self.t_last_ns, t_ns)
