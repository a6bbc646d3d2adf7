"""What the INS filter gives out (a mixin of InsEkf, services/uuv_nav/ekf.py): its pose and covariance, the AHRS
offset it estimates, and, from the clone of the pose at the last keyframe (stochastic cloning), the motion since
that keyframe with its covariance, which the pose graph takes as an odometry factor."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .ekf_state import B, D
from .lie import pose, skew


class EkfOutputs:
    def pose(self) -> np.ndarray:
        return pose(self.R, self.p)

    def pose_covariance(self) -> np.ndarray:
        """6x6 over [x, y, z (map), roll, pitch, yaw (body small angles)] (NavPose order)."""
        return self.P[0:6, 0:6].copy()

    @staticmethod
    def _xi_jacobian(R: np.ndarray) -> np.ndarray:
        """Maps (dp, dth) to the right-perturbation xi = [dth, R^T dp]."""
        J = np.zeros((6, 6))
        J[0:3, 3:6] = np.eye(3)
        J[3:6, 0:3] = R.T
        return J

    def ahrs_offset(self) -> tuple[float, float, float, float]:
        """(b rad, d rad/s, 1-sigma of b, 1-sigma of d): the AHRS yaw offset and its drift rate now."""
        return self.b, self.d, math.sqrt(self.P[B, B]), math.sqrt(self.P[D, D])

    def pose_xi_covariance(self) -> np.ndarray:
        J = self._xi_jacobian(self.R)
        return J @ self.P[0:6, 0:6] @ J.T

    def relative_since_clone(self) -> tuple[np.ndarray, np.ndarray]:
        """(T_c^-1 T, covariance of its right perturbation [phi, rho])."""
        R_rel, t_rel = self.R_c.T @ self.R, self.R_c.T @ (self.p - self.p_c)
        return pose(R_rel, t_rel), self._relative_covariance(R_rel, t_rel, self.R, self.P)

    def relative_covariance_since_clone(self) -> np.ndarray:
        return self._relative_covariance(self.R_c.T @ self.R, self.R_c.T @ (self.p - self.p_c), self.R, self.P)

    def relative_covariance_deferred(self) -> Callable[[], np.ndarray]:
        """relative_covariance_since_clone() of the state now, evaluated when called (most samples never are).

        R and R_c are never modified in place (only rebound), so the snapshot keeps references to them."""
        R, R_c, dp, Pm = self.R, self.R_c, self.p - self.p_c, self.P.copy()
        return lambda: self._relative_covariance(R_c.T @ R, R_c.T @ dp, R, Pm)

    def _relative_covariance(self, R_rel: np.ndarray, t_rel: np.ndarray, R: np.ndarray, Pm: np.ndarray) -> np.ndarray:
        """J P J^T with xi_rel = xi - Ad(T_rel^-1) xi_c, xi = [dth, R^T dp], i.e. (A = R_rel^T)
        phi = dth - A dth_c,  rho = R^T (dp - dp_c) + A [t_rel]x dth_c."""
        A = R_rel.T
        Rt = R.T
        J = self._J_rel  # constant I at (phi, dth); the rest is overwritten
        J[3:6, 0:3] = Rt
        J[0:3, 17:20] = -A
        J[3:6, 14:17] = -Rt
        J[3:6, 17:20] = A @ skew(t_rel)
        return J @ Pm @ J.T

    def reset_clone(self) -> None:
        """Clone the current pose (a keyframe): the relative covariance restarts at zero."""
        self.p_c[:] = self.p
        self.R_c = self.R.copy()
        self.P[14:20, :] = self.P[0:6, :]
        self.P[:, 14:20] = self.P[:, 0:6]
        self.P[14:20, 14:20] = self.P[0:6, 0:6]
