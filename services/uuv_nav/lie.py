"""SO(3)/SE(3) helpers in numpy, in GTSAM's conventions.

Pose errors are right perturbations T = T_hat * Exp(xi) with xi = [phi, rho]
(rotation first, like gtsam.Pose3), phi in rad and rho in m (body frame).
Poses are 4x4 homogeneous matrices body -> map.
These run at sensor rate (several thousand calls per simulated minute), so 3-vectors are
handled as Python floats and every result is built with one array constructor: numpy's
per-call overhead, not arithmetic, is what costs here.
"""

from __future__ import annotations

import math

import numpy as np


def skew(v) -> np.ndarray:
    """[v]x: skew(v) @ u = v x u."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    return np.array(((0.0, -z, y), (z, 0.0, -x), (-y, x, 0.0)))


def so3_exp(phi) -> np.ndarray:
    """Rodrigues: I + sin(a)/a K + (1 - cos a)/a^2 K^2, K = [phi]x, K^2 = phi phi^T - a^2 I."""
    x, y, z = float(phi[0]), float(phi[1]), float(phi[2])
    a = math.sqrt(x * x + y * y + z * z)
    if a < 1e-9:
        return np.array(((1.0, -z, y), (z, 1.0, -x), (-y, x, 1.0)))
    s = math.sin(a) / a
    c = (1 - math.cos(a)) / (a * a)
    xy, xz, yz = c * (x * y), c * (x * z), c * (y * z)
    sx, sy, sz = s * x, s * y, s * z
    return np.array((
        (1.0 + c * (-z * z - y * y), xy - sz, xz + sy),
        (xy + sz, 1.0 + c * (-z * z - x * x), yz - sx),
        (xz - sy, yz + sx, 1.0 + c * (-y * y - x * x)),
    ))


def so3_log(R) -> np.ndarray:
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = np.asarray(R).tolist()
    c = max(-1.0, min(1.0, (r00 + r11 + r22 - 1.0) / 2.0))
    a = math.acos(c)
    wx, wy, wz = r21 - r12, r02 - r20, r10 - r01
    if a < 1e-7:
        return np.array((0.5 * wx, 0.5 * wy, 0.5 * wz))
    if math.pi - a < 1e-6:  # near pi: axis from the symmetric part
        B = (np.asarray(R) + np.eye(3)) / 2.0
        axis = np.sqrt(np.maximum(np.diag(B), 0.0))
        i = int(np.argmax(axis))
        axis = B[i] / max(axis[i], 1e-12)
        return a * axis / np.linalg.norm(axis)
    k = a / (2 * math.sin(a))
    return np.array((k * wx, k * wy, k * wz))


def pose(R, t) -> np.ndarray:
    T = np.zeros((4, 4))
    T[:3, :3] = R
    T[:3, 3] = t
    T[3, 3] = 1.0
    return T


def inv(T) -> np.ndarray:
    Rt = T[:3, :3].T
    return pose(Rt, -Rt @ T[:3, 3])


def adjoint(T) -> np.ndarray:
    """Ad(T) for xi = [phi, rho]: Exp(Ad(T) xi) = T Exp(xi) T^-1."""
    R, t = T[:3, :3], T[:3, 3]
    A = np.zeros((6, 6))
    A[:3, :3] = R
    A[3:, 3:] = R
    A[3:, :3] = skew(t) @ R
    return A


def adjoint_inv(T) -> np.ndarray:
    """Ad(T^-1) = [[R^T, 0], [[u]x R^T, R^T]], u = -R^T t, from scalars (it runs per published pose)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = T[:3, :3].tolist()
    t0, t1, t2 = T[:3, 3].tolist()
    u0 = -(r00 * t0 + r10 * t1 + r20 * t2)
    u1 = -(r01 * t0 + r11 * t1 + r21 * t2)
    u2 = -(r02 * t0 + r12 * t1 + r22 * t2)
    # ([u]x R^T)_ij = sum_k [u]x_ik R_jk
    return np.array((
        (r00, r10, r20, 0.0, 0.0, 0.0),
        (r01, r11, r21, 0.0, 0.0, 0.0),
        (r02, r12, r22, 0.0, 0.0, 0.0),
        (u1 * r02 - u2 * r01, u1 * r12 - u2 * r11, u1 * r22 - u2 * r21, r00, r10, r20),
        (u2 * r00 - u0 * r02, u2 * r10 - u0 * r12, u2 * r20 - u0 * r22, r01, r11, r21),
        (u0 * r01 - u1 * r00, u0 * r11 - u1 * r10, u0 * r21 - u1 * r20, r02, r12, r22),
    ))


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
