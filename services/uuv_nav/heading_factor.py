"""AHRS heading factors with the AHRS yaw offset as graph variables (smoothing the yaw drift).

The AHRS reports yaw = true yaw + b(t), with an offset that drifts at a rate d (the EKF's
model, ekf.py: b' = d + a small random walk).  The EKF estimates b and d causally, so in the
first legs of a survey its drift rate is still poorly known (low-cost profile: 1-sigma
3e-5 rad/s after 230 s vs 7e-6 at the end) and the heading it hands the submaps is off by up
to ~1 deg.  Terrain loop closures are relative and tie every later leg to that early heading,
so the whole map inherits it.  Here each keyframe k has an offset variable A(k) = [b (rad),
d (rad/s)], chained by the same process model, and the AHRS yaw it measured:

    offset chain:   [b_k - b_j - d_j dt,  d_k - d_j] ~ N(0, diag(q_b dt, q_d dt))
    heading:        wrap(yaw(R_k) + b_k - yaw_ahrs_k) ~ N(0, AHRS orientation std^2)

so the drift rate learnt over the whole mission corrects the early headings (a smoother in
hindsight, which the causal INS filter cannot be).  The chain keeps every factor local in
time, so the iSAM2 cost per keyframe stays flat.  Jacobians (right perturbation of Pose3
[phi, rho]): d yaw / d phi = g^T R with g = [-R00 R20, -R10 R20, c^2] / c^2, c^2 = R00^2 +
R10^2 (yaw of R = atan2(R10, R00)).
"""

from __future__ import annotations

import math

import gtsam
import numpy as np


def wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def yaw_of(R: np.ndarray) -> float:
    return math.atan2(R[1, 0], R[0, 0])


def yaw_jacobian(R: np.ndarray) -> np.ndarray:
    """d yaw(R Exp(phi)) / d phi at phi = 0 (1x3)."""
    c2 = max(R[0, 0] ** 2 + R[1, 0] ** 2, 1e-12)
    g = np.array([-R[0, 0] * R[2, 0], -R[1, 0] * R[2, 0], c2]) / c2
    return g @ R


def heading_error(R: np.ndarray, b: float, yaw_meas: float) -> float:
    return wrap(yaw_of(R) + b - yaw_meas)


def ahrs_heading_factor(x_key: int, a_key: int, yaw_meas: float, std_rad: float) -> gtsam.CustomFactor:
    """AHRS yaw measured at keyframe x_key, whose AHRS offset is a_key."""
    model = gtsam.noiseModel.Isotropic.Sigma(1, std_rad)
    H_a = np.array([[1.0, 0.0]])

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        R = values.atPose3(this.keys()[0]).rotation().matrix()
        b = float(values.atVector(this.keys()[1])[0])
        if H is not None:
            H[0] = np.hstack([yaw_jacobian(R), np.zeros(3)]).reshape(1, 6)
            H[1] = H_a
        return np.array([heading_error(R, b, yaw_meas)])

    return gtsam.CustomFactor(model, [x_key, a_key], error)


def offset_between(a_j: int, a_k: int, dt_s: float, offset_rw: float, rate_rw: float) -> gtsam.CustomFactor:
    """Process model of the AHRS offset from one keyframe to the next (linear: constant Jacobians)."""
    model = gtsam.noiseModel.Diagonal.Sigmas(np.array([max(offset_rw, 1e-9), max(rate_rw, 1e-12)]) * np.sqrt(max(dt_s, 1e-3)))
    H_j, H_k = np.array([[-1.0, -dt_s], [0.0, -1.0]]), np.eye(2)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        aj, ak = values.atVector(this.keys()[0]), values.atVector(this.keys()[1])
        if H is not None:
            H[0], H[1] = H_j, H_k
        return np.array([ak[0] - aj[0] - aj[1] * dt_s, ak[1] - aj[1]])

    return gtsam.CustomFactor(model, [a_j, a_k], error)


def offset_prior(a_key: int, b0: float, d: float, b0_std: float, d_std: float) -> gtsam.PriorFactorVector:
    """Prior on A(0) = [b, d]: the EKF's own belief at the first keyframe."""
    return gtsam.PriorFactorVector(a_key, np.array([b0, d]),
                                   gtsam.noiseModel.Diagonal.Sigmas(np.array([max(b0_std, 1e-9), max(d_std, 1e-12)])))
