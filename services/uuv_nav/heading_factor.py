"""AHRS heading factors with the AHRS yaw offset as a graph variable (smoothing the yaw drift).

The AHRS reports yaw = true yaw + b(t), with an offset that drifts at a constant rate (the
EKF's model, ekf.py: b' = d, d' = 0): b(t) = b0 + d (t - t0).  The EKF estimates b0 and d
causally, so in the first legs of a survey its drift rate is still poorly known (low-cost
profile: 1-sigma 3e-5 rad/s after 230 s vs 7e-6 at the end) and the heading it hands the
submaps is off by up to ~1 deg.  Terrain loop closures are relative and tie every later leg to
that early heading, so the whole map inherits it.  Here A = [b0 (rad), d (rad/s)] is one graph
variable A(0) and every keyframe gets the AHRS yaw it measured:

    e_k = wrap(yaw(R_k) + o_k - yaw_ahrs_k) + (b0 + d tau_k - o_k),   sigma = AHRS orientation std,

so the drift rate learnt over the whole mission corrects the early headings (a smoother in
hindsight, which the causal INS filter cannot be).  o_k is the offset predicted when the factor
is made: only the small angle difference is wrapped, so the error stays continuous in A however
far the offset drifts (past pi on long missions) and wherever A is linearised.  One variable
shared by all keyframes would make every update move every pose (the drift rate changes), so
iSAM2's cost per update would grow with the mission: the offset is a chain A(0), A(1), ...,
one variable per graph.ahrs_offset_segment_keyframes keyframes, each with its own epoch, joined
by the same drift model (offset_between: b_{j+1} = b_j + d_j dt, d_{j+1} = d_j + a small random
walk), which keeps the whole-mission smoothing and a sparse graph.
Jacobians (right perturbation of Pose3 [phi, rho]): d yaw / d phi = g^T R with
g = [-R00 R20, -R10 R20, c^2] / c^2, c^2 = R00^2 + R10^2 (yaw of R = atan2(R10, R00));
d e / d A = [1, tau_k].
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


def heading_error(R: np.ndarray, a: np.ndarray, tau_s: float, offset_ref: float, yaw_meas: float) -> float:
    return wrap(yaw_of(R) + offset_ref - yaw_meas) + (float(a[0]) + float(a[1]) * tau_s - offset_ref)


def ahrs_heading_factor(x_key: int, a_key: int, yaw_meas: float, tau_s: float, offset_ref: float,
                        std_rad: float) -> gtsam.CustomFactor:
    """AHRS yaw measured at keyframe x_key, tau_s after the offset's epoch; offset_ref = the offset predicted then."""
    model = gtsam.noiseModel.Isotropic.Sigma(1, std_rad)
    H_a = np.array([[1.0, tau_s]])

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        R = values.atPose3(this.keys()[0]).rotation().matrix()
        a = values.atVector(this.keys()[1])
        if H is not None:
            H[0] = np.hstack([yaw_jacobian(R), np.zeros(3)]).reshape(1, 6)
            H[1] = H_a
        return np.array([heading_error(R, a, tau_s, offset_ref, yaw_meas)])

    return gtsam.CustomFactor(model, [x_key, a_key], error)


def offset_prior(a_key: int, b0: float, d: float, b0_std: float, d_std: float) -> gtsam.PriorFactorVector:
    """Prior on A(0) = [b0, d]: the EKF's own belief at the first keyframe."""
    return gtsam.PriorFactorVector(a_key, np.array([b0, d]),
                                   gtsam.noiseModel.Diagonal.Sigmas(np.array([max(b0_std, 1e-9), max(d_std, 1e-12)])))


OFFSET_CONTINUITY_STD_RAD = 1e-6  # b_{j+1} = b_j + d_j dt holds exactly in the model; this only conditions it


def offset_between(a_key: int, b_key: int, dt_s: float, rate_walk: float) -> gtsam.CustomFactor:
    """The drift model from offset variable a (epoch t_j) to b (epoch t_j + dt_s)."""
    return drift_between(a_key, b_key, dt_s,
                         np.array([OFFSET_CONTINUITY_STD_RAD, max(rate_walk * math.sqrt(max(dt_s, 0.0)), 1e-12)]))


def drift_between(a_key: int, b_key: int, dt_s: float, sigmas: np.ndarray) -> gtsam.CustomFactor:
    """[value, rate] variables dt_s apart: value_b = value_a + rate_a dt_s, rate_b = rate_a, 1-sigma `sigmas`
    (the AHRS offset chain here, the OWTT clock chain in range_clock.py)."""
    H_a, H_b = np.array([[-1.0, -dt_s], [0.0, -1.0]]), np.eye(2)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        a = values.atVector(this.keys()[0])
        b = values.atVector(this.keys()[1])
        if H is not None:
            H[0] = H_a
            H[1] = H_b
        return np.array([b[0] - a[0] - a[1] * dt_s, b[1] - a[1]])

    return gtsam.CustomFactor(gtsam.noiseModel.Diagonal.Sigmas(sigmas), [a_key, b_key], error)
