"""SO(3)/SE(3) helpers in numpy, in GTSAM's conventions.

Pose errors are right perturbations T = T_hat * Exp(xi) with xi = [phi, rho]
(rotation first, like gtsam.Pose3), phi in rad and rho in m (body frame).
Poses are 4x4 homogeneous matrices body -> map.
"""

from __future__ import annotations

import math

import numpy as np

from coopnav.geometry import skew

_I3 = np.eye(3)


def so3_exp(phi) -> np.ndarray:
    x, y, z = float(phi[0]), float(phi[1]), float(phi[2])
    a = math.sqrt(x * x + y * y + z * z)
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    if a < 1e-9:
        return _I3 + K
    return _I3 + math.sin(a) / a * K + (1 - math.cos(a)) / (a * a) * (K @ K)


def so3_log(R) -> np.ndarray:
    c = max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0))
    a = math.acos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if a < 1e-7:
        return 0.5 * w
    if math.pi - a < 1e-6:  # near pi: axis from the symmetric part
        B = (R + np.eye(3)) / 2.0
        axis = np.sqrt(np.maximum(np.diag(B), 0.0))
        i = int(np.argmax(axis))
        axis = B[i] / max(axis[i], 1e-12)
        return a * axis / np.linalg.norm(axis)
    return a / (2 * math.sin(a)) * w


def pose(R, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def inv(T) -> np.ndarray:
    R, t = T[:3, :3], T[:3, 3]
    return pose(R.T, -R.T @ t)


def adjoint(T) -> np.ndarray:
    """Ad(T) for xi = [phi, rho]: Exp(Ad(T) xi) = T Exp(xi) T^-1."""
    R, t = T[:3, :3], T[:3, 3]
    A = np.zeros((6, 6))
    A[:3, :3] = R
    A[3:, 3:] = R
    A[3:, :3] = skew(t) @ R
    return A


def log_pose(T) -> np.ndarray:
    """Small-error logarithm [phi, R^T-free translation] (first order, for gating)."""
    return np.concatenate([so3_log(T[:3, :3]), T[:3, 3]])


def interpolate(T0, T1, a: float) -> np.ndarray:
    """Pose a in [0, 1] of the way from T0 to T1 (slerp rotation, lerp position)."""
    R0, R1 = T0[:3, :3], T1[:3, :3]
    R = R0 @ so3_exp(a * so3_log(R0.T @ R1))
    return pose(R, (1 - a) * T0[:3, 3] + a * T1[:3, 3])


def sym_psd(S, floor=None) -> np.ndarray:
    """Symmetrise and clamp eigenvalues (to per-axis floor variances if given)."""
    S = 0.5 * (S + S.T)
    w, V = np.linalg.eigh(S)
    w = np.maximum(w, 1e-18)
    S = (V * w) @ V.T
    if floor is not None:
        S = S + np.diag(floor)
    return S
