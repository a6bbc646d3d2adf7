"""INS error-state EKF in the local NED map frame (paper section 2).

Nominal state: position p (map, m), attitude R (body FRD -> map), body velocity v
(m/s), body angular velocity w (rad/s), the AHRS yaw offset b (rad: AHRS yaw = true
yaw + b) and its drift rate d (rad/s), plus a clone (p_c, R_c) of the pose at the last
keyframe (stochastic cloning), so the covariance of the motion since the keyframe
comes straight out of the filter.

Error state (20): dp(0:3) map, dth(3:6) body, dv(6:9), dw(9:12), db(12), dd(13),
dp_c(14:17), dth_c(17:20).  R = R_hat Exp(dth), p = p_hat + dp.

Process model: p' = R v, R' = R [w]x, v' = f + R^T g - w x v (AHRS specific force f; a random
walk if there is none), w' random walk, b' = d, d' = 0.
Measurements: AHRS orientation (Rz(b) R) and rate, DVL velocity at its lever arm,
depth sensor at its lever arm, GNSS horizontal position at the antenna.
"""

from __future__ import annotations

import math

import numpy as np

from coopnav.geometry import euler_to_rot, skew
from coopnav.vehicles import UuvGeometry

from .config import EkfConfig
from .lie import adjoint, inv, pose, so3_exp, so3_log

P, TH, V, W, B, D, PC, THC = (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), 12, 13, slice(14, 17), slice(17, 20))
N = 20
E_Z = np.array([0.0, 0.0, 1.0])
I_N = np.eye(N)
GRAVITY = np.array([0.0, 0.0, 9.81])  # m/s^2, map (NED, down)


def _mount(m) -> tuple[np.ndarray, np.ndarray]:
    return euler_to_rot(*m.rpy_rad), np.array(m.position_m, dtype=float)


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class InsEkf:
    def __init__(self, cfg: EkfConfig, geometry: UuvGeometry, yaw_drift_rps: float):
        self.cfg = cfg
        self.yaw_drift_rps = yaw_drift_rps
        self.R_ahrs, _ = _mount(geometry.ahrs)
        self.R_dvl, self.r_dvl = _mount(geometry.dvl)
        _, self.r_depth = _mount(geometry.depth)
        _, self.r_gnss = _mount(geometry.gnss)
        self.aligned = False
        self.t_ns = 0
        self.p = np.zeros(3)
        self.R = np.eye(3)
        self.v = np.zeros(3)
        self.w = np.zeros(3)
        self.b = 0.0
        self.d = 0.0
        self.p_c = np.zeros(3)
        self.R_c = np.eye(3)
        self.P = np.eye(N)
        self.bottom_lock = True
        self.rejected_outliers = 0
        self.f_body: np.ndarray | None = None  # latest specific force, body frame (m/s^2)
        self.f_var = 0.0

    # ------------------------------------------------------------------ alignment
    def align(self, t_ns: int, R_body: np.ndarray, p: np.ndarray, pos_std: np.ndarray, att_std: float) -> None:
        """Initial alignment: attitude from the AHRS, position from GNSS (+ depth)."""
        c = self.cfg
        self.t_ns, self.R, self.p = t_ns, R_body.copy(), np.asarray(p, float).copy()
        self.v[:] = 0.0
        self.w[:] = 0.0
        self.b = self.d = 0.0
        sd = np.zeros(N)
        sd[P] = pos_std
        sd[TH] = att_std
        sd[V] = c.initial_velocity_std_mps
        sd[W] = 0.05
        sd[B] = att_std  # the AHRS offset starts at its white-noise level
        sd[D] = max(self.yaw_drift_rps, 1e-9)
        self.P = np.diag(sd**2)
        self.aligned = True
        self.reset_clone()

    # ------------------------------------------------------------------ prediction
    def predict(self, t_ns: int) -> None:
        dt = (t_ns - self.t_ns) * 1e-9
        if dt <= 0:
            return
        R, v, w = self.R, self.v, self.w
        R_mid = R @ so3_exp(0.5 * dt * w)
        F = np.zeros((N, N))
        F[P, TH] = -R @ skew(v)
        F[P, V] = R
        F[TH, TH] = -skew(w)
        F[TH, W] = np.eye(3)
        F[B, D] = 1.0
        c = self.cfg
        accel = self.f_body is not None and c.use_accelerometer
        if accel:
            F[V, TH] = skew(R.T @ GRAVITY)
            F[V, V] = -skew(w)
            F[V, W] = skew(v)
        Phi = I_N + F * dt + 0.5 * (F @ F) * dt * dt
        if not self.bottom_lock:
            q_v2 = c.dvl_loss_velocity_random_walk**2
        elif accel:
            q_v2 = c.velocity_random_walk**2 + self.f_var
        else:
            q_v2 = c.velocity_random_walk_no_accel**2
        Q = np.zeros(N)
        Q[V] = q_v2 * dt
        Q[TH] = c.attitude_random_walk**2 * dt
        Q[W] = c.angular_rate_random_walk**2 * dt
        Q[B] = c.yaw_bias_random_walk**2 * dt
        self.P = Phi @ self.P @ Phi.T + np.diag(Q)
        self.p = self.p + R_mid @ v * dt
        if accel:
            self.v = v + (self.f_body + R.T @ GRAVITY - np.cross(w, v)) * dt
        self.R = R @ so3_exp(w * dt)
        self.b += self.d * dt
        self.t_ns = t_ns

    # ------------------------------------------------------------------ updates
    def _update(self, r: np.ndarray, H: np.ndarray, Rn: np.ndarray, gate: float | None = None) -> bool:
        S = H @ self.P @ H.T + Rn
        Sinv = np.linalg.inv(S)
        if gate is not None and float(r @ Sinv @ r) > gate:
            self.rejected_outliers += 1
            return False
        K = self.P @ H.T @ Sinv
        dx = K @ r
        IKH = I_N - K @ H
        self.P = IKH @ self.P @ IKH.T + K @ Rn @ K.T  # Joseph form
        self.P = 0.5 * (self.P + self.P.T)
        self.p += dx[P]
        self.R = self.R @ so3_exp(dx[TH])
        self.v += dx[V]
        self.w += dx[W]
        self.b += dx[B]
        self.d += dx[D]
        self.p_c += dx[PC]
        self.R_c = self.R_c @ so3_exp(dx[THC])
        return True

    def set_specific_force(self, f_sensor: np.ndarray | None, std: float) -> None:
        """Accelerometer input (sensor frame, m/s^2) used by the following predictions."""
        self.f_body = None if f_sensor is None else self.R_ahrs @ f_sensor
        self.f_var = std * std

    def update_ahrs(self, R_sensor: np.ndarray, w_sensor: np.ndarray, orient_std: float, rate_std: float) -> None:
        c = self.cfg
        R_meas = R_sensor @ self.R_ahrs.T
        r_att = so3_log((_rz(self.b) @ self.R).T @ R_meas)
        H = np.zeros((6, N))
        H[0:3, TH] = np.eye(3)
        H[0:3, B] = self.R.T @ E_Z
        H[3:6, W] = np.eye(3)
        r = np.concatenate([r_att, self.R_ahrs @ w_sensor - self.w])
        so = max(orient_std, c.min_orientation_std_rad)
        sw = max(rate_std, c.min_angular_velocity_std_rps)
        self._update(r, H, np.diag([so**2] * 3 + [sw**2] * 3))

    def update_dvl(self, v_dvl: np.ndarray, std: float) -> bool:
        """v_dvl = R_dvl^T (v + w x r_dvl) in the DVL frame."""
        self.bottom_lock = True
        h = self.R_dvl.T @ (self.v + np.cross(self.w, self.r_dvl))
        H = np.zeros((3, N))
        H[:, V] = self.R_dvl.T
        H[:, W] = -self.R_dvl.T @ skew(self.r_dvl)
        s = max(std, self.cfg.min_velocity_std_mps)
        return self._update(v_dvl - h, H, np.eye(3) * s**2, gate=400.0)

    def dvl_lost(self) -> None:
        self.bottom_lock = False  # predict through it, with inflated velocity noise

    def update_depth(self, depth_m: float, std: float) -> bool:
        h = self.p[2] + (self.R @ self.r_depth)[2]
        H = np.zeros((1, N))
        H[0, 2] = 1.0
        H[0, TH] = -(self.R @ skew(self.r_depth))[2]
        s = max(std, self.cfg.min_depth_std_m)
        return self._update(np.array([depth_m - h]), H, np.array([[s * s]]), gate=100.0)

    def update_gnss(self, pos_xy: np.ndarray, std: float) -> bool:
        h = (self.p + self.R @ self.r_gnss)[:2]
        H = np.zeros((2, N))
        H[:, P] = np.eye(3)[:2]
        H[:, TH] = (-self.R @ skew(self.r_gnss))[:2]
        s = max(std, self.cfg.min_gnss_std_m)
        return self._update(np.asarray(pos_xy) - h, H, np.eye(2) * s * s, gate=1000.0)

    # ------------------------------------------------------------------ outputs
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

    def pose_xi_covariance(self) -> np.ndarray:
        J = self._xi_jacobian(self.R)
        return J @ self.P[0:6, 0:6] @ J.T

    def relative_since_clone(self) -> tuple[np.ndarray, np.ndarray]:
        """(T_c^-1 T, covariance of its right perturbation [phi, rho])."""
        T_c = pose(self.R_c, self.p_c)
        T_rel = inv(T_c) @ self.pose()
        J = np.zeros((6, N))
        J[:, 0:6] = self._xi_jacobian(self.R)
        J[:, 14:20] = -adjoint(inv(T_rel)) @ self._xi_jacobian(self.R_c)
        return T_rel, J @ self.P @ J.T

    def reset_clone(self) -> None:
        """Clone the current pose (a keyframe): the relative covariance restarts at zero."""
        self.p_c, self.R_c = self.p.copy(), self.R.copy()
        self.P[14:20, :] = self.P[0:6, :]
        self.P[:, 14:20] = self.P[:, 0:6]
        self.P[14:20, 14:20] = self.P[0:6, 0:6]
