"""The USBL transceiver's mounting error in the pose graph (graph.usbl_mounting_error), estimated.

A USBL measures the reply's direction in its transceiver's frame, and the USV turns it into the map with
the frame it believes the transceiver has, R = R_map_transceiver (its mount and the USV's attitude). A
head really turned by small angles m about its own axes measures every true line of sight l as

    d = R E(m)^T R^T l        (d the line of sight the fix carries, from the transceiver T = z - d)

(E(m) the rotation of roll, pitch, yaw m, as the simulator turns its head: sensors.usbl_misalignment_rpy_rad)

so the fix is off by about (R m) x l: at 50 m down, 0.5 deg of roll is 0.44 m sideways, which no fix
noise averages away and dead reckoning sees only as the USV turns. A fix that carries d and R
(usbl_fix version 3) enters as

    fix:      T + k R E(m)^T R^T (R_b r + t - T) = z      (k the range scale, range_scale.py; else 1)
    between:  M(j+1) = M(j)  (+ a random walk in time)

M(j) = [roll, pitch, yaw] of the mounting error in units of 10 mrad (0.57 deg): iSAM2's relinearisation
thresholds are absolute, and in these units graph.relinearize_threshold (0.05) is 0.5 mrad, where the
factor is still linear to 1e-5 m at 50 m. In milliradians every fix factor of the chain was relinearised
whenever the estimate moved by 0.05 mrad, i.e. at nearly every update while it converged (7x the
navigation's CPU over 600 s of paper-high, against 2x now). One variable per
usbl_mounting_segment_fixes fixes, joined by the walk, so the graph stays a chain (as S(i), A(j)): one
variable shared by every fix would move every earlier pose at each update. Jacobians, with
w = R^T (p - T), Q = E(m)^T and H_p = [-R_b [r]x, R_b] the transponder's (right perturbation of Pose3):

    H_pose = k R Q R^T H_p (+ (R Q w) (g / 1000) H_p[down] with a depth gradient g of the scale)
    H_m    = k R (dQ/dm) w / 100   (by central differences; ~ k R Q [w]x / 100 for small m)
    H_s    = (R Q w) [1, p_down - z_ref] / 1000
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import M

from coopnav.geometry import euler_to_rot, skew

from . import range_scale

UNITS_PER_RAD = 1e2  # M(j) units per radian: 10 mrad
MIN_STD = 1e-9  # keeps a zero walk from making a singular noise model
EULER_STEP = 1e-6  # rad, for H_m


@dataclass(frozen=True)
class MountedFix:
    """One fix's measurement model: residual(pose, scale, mounting) and its Jacobians."""

    z: np.ndarray  # the fix, map NED
    line_of_sight: np.ndarray  # d: the transceiver -> the fix, map NED
    R: np.ndarray  # the transceiver frame -> map, as the USV used it
    lever: np.ndarray  # the transponder in the UUV body

    def residual(self, T_body: np.ndarray, m_units: np.ndarray, scale: tuple[np.ndarray, float] | None = None):
        """(error = prediction - z, H_pose (3x6), H_m (3x3), H_s (3x2) or None) at body pose T_body (4x4),
        mounting error m (M(j)'s units) and, with the range scale, scale = (S(i) value, its epoch depth)."""
        R_b, t = T_body[:3, :3], T_body[:3, 3]
        p = R_b @ self.lever + t
        transceiver = self.z - self.line_of_sight
        w = self.R.T @ (p - transceiver)
        m = np.asarray(m_units, dtype=float) / UNITS_PER_RAD
        Q = euler_to_rot(*m).T
        turned = self.R @ Q @ w  # the true line of sight as the misaligned head reports it
        k, g = 1.0, 0.0
        if scale is not None:
            k, g = range_scale.scale_at(scale[0], scale[1], p[2]), float(scale[0][1]) / range_scale.PER_MILLE
        H_p = np.hstack([-R_b @ skew(self.lever), R_b])
        H_pose = k * (self.R @ Q @ self.R.T) @ H_p + np.outer(turned, H_p[2]) * g
        H_m = np.empty((3, 3))
        for i in range(3):  # central differences: the Euler angles' own Jacobian, exact at any m
            step = np.zeros(3)
            step[i] = EULER_STEP
            H_m[:, i] = (euler_to_rot(*(m + step)).T - euler_to_rot(*(m - step)).T) @ w
        H_m = k * self.R @ H_m / (2 * EULER_STEP * UNITS_PER_RAD)
        H_s = None if scale is None else np.outer(turned, [1.0, p[2] - scale[1]]) / range_scale.PER_MILLE
        return transceiver + k * turned - self.z, H_pose, H_m, H_s


def mounted_fix_factor(x_key: int, m_key: int, fix: MountedFix, model,
                       scale: tuple[int, float] | None = None) -> gtsam.CustomFactor:
    """The fix of pose x_key through a head turned by M(m_key); scale = (S(i) key, its epoch depth) with the
    USBL's range scale estimated too."""
    keys = [x_key, m_key] + ([scale[0]] if scale is not None else [])

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        s = None if scale is None else (values.atVector(scale[0]), scale[1])
        e, H_pose, H_m, H_s = fix.residual(values.atPose3(x_key).matrix(), values.atVector(m_key), s)
        if H is not None:
            H[0], H[1] = H_pose, H_m
            if scale is not None:
                H[2] = H_s
        return e

    return gtsam.CustomFactor(model, keys, error)


@dataclass
class MountingVariable:
    """The mounting-error variable a fix uses, and what is known of it before the fix."""

    i: int
    key: int  # M(i)
    new: list  # [(factor, first guess)] making M(i) (its prior, or the walk from M(i-1)); [] if current
    x: np.ndarray  # [roll, pitch, yaw], 10 mrad
    P: np.ndarray  # its 3x3 covariance, (10 mrad)^2

    def rad(self) -> tuple[np.ndarray, np.ndarray]:
        """(estimate, 1-sigma per axis), rad."""
        return self.x / UNITS_PER_RAD, np.sqrt(np.maximum(np.diag(self.P), 0.0)) / UNITS_PER_RAD


class MountingChain:
    """M(0), M(1), ...: which variable a fix joins, and the chain's bookkeeping."""

    def __init__(self, prior_std_rad: float, walk_rad: float, segment_fixes: int):
        self.prior_sigmas = np.full(3, prior_std_rad * UNITS_PER_RAD)
        self.walk = walk_rad * UNITS_PER_RAD  # 10 mrad / sqrt(s)
        self.segment_fixes = segment_fixes
        self.i: int | None = None  # the current variable (None: no fix has used one)
        self.members = 0
        self.t_last_ns = 0

    def variable_for(self, isam: gtsam.ISAM2, t_ns: int) -> MountingVariable:
        if self.i is None:
            prior = gtsam.PriorFactorVector(M(0), np.zeros(3), gtsam.noiseModel.Diagonal.Sigmas(self.prior_sigmas))
            return MountingVariable(0, M(0), [(prior, np.zeros(3))], np.zeros(3), np.diag(self.prior_sigmas**2))
        x = np.asarray(isam.calculateEstimateVector(M(self.i)))
        P = np.asarray(isam.marginalCovariance(M(self.i)))
        if self.members < self.segment_fixes:
            return MountingVariable(self.i, M(self.i), [], x, P)
        sigma = max(self.walk * math.sqrt(max(t_ns - self.t_last_ns, 0) * 1e-9), MIN_STD)
        between = gtsam.BetweenFactorVector(M(self.i), M(self.i + 1), np.zeros(3),
                                            gtsam.noiseModel.Isotropic.Sigma(3, sigma))
        return MountingVariable(self.i + 1, M(self.i + 1), [(between, x)], x, P + np.eye(3) * sigma**2)

    def used(self, var: MountingVariable, t_ns: int) -> None:
        """A fix with var went into the graph (the chain advances only then)."""
        self.members = 1 if var.i != self.i else self.members + 1
        self.i = var.i
        self.t_last_ns = max(self.t_last_ns, t_ns)
