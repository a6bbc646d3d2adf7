"""Dead-reckoning odometry for the pose graph: the EKF's velocity and attitude integrated.

Why not the EKF pose itself: every AHRS update moves the EKF position through its
position-heading correlation (centimetres per update at 20 Hz on the low-cost profile), so
differences of filtered positions carry ~0.1 m of lateral noise per second, far beyond the
filter's own relative covariance.  Integrating the (smooth) filtered body velocity with the
filtered attitude,

    p_dr(k+1) = p_dr(k) + (R_k v_k + R_k+1 v_k+1) dt / 2,   R_dr = R_ekf,

has centimetre relative error over tens of seconds.  Its covariance is propagated with
independent increments, so the motion between any two times within an epoch is exact for
PoseHistory.relative and splitting an INS edge at a USBL fix time loses nothing:

    Sigma(k+1) = Ad(dT^-1) Sigma(k) Ad(dT^-1)^T + Q(dt),   dT = T_dr(k)^-1 T_dr(k+1),
    Q = diag(q_rot dt (+ yaw-drift part), q_vel dt),  right perturbation [phi, rho] (body),

with q_rot = gyro_std^2 * dt_ahrs (angle random walk of the rate sensor: an upper bound
on the AHRS-aided attitude's relative error), the yaw-drift part sigma_d^2 * horizon (the
EKF's remaining AHRS drift-rate uncertainty: an error that grows linearly with time, spread
over one keyframe interval), and q_vel = var(v_ekf) * velocity_correlation_s (the filtered
velocity error is white on the DVL time scale).  At a GNSS update (surfaced), and when bottom
lock comes back, the position re-anchors to the EKF's, which the update has just corrected; the
step carries that correction's covariance (P_before - P_after), or a graph node on either side of
it would take the jump for measured motion.

Without bottom lock the filtered velocity error persists (a bias until the next lock), so the
increments are not independent: the motion over [t1, t2] within such a span is off by about the
velocity error at t1 times (t2 - t1). The graph's edges keep independent increments, with the
velocity variance spread as var_v * 2 t dt so that any edge from before the lock loss gets the
total var_v t^2 right (a short edge late in the dive gets far more than its var_v dt^2). The
online pose, the latest node plus the motion since (PoseHistory.relative_to_latest), takes the
motion over one interval instead: S_w, the same propagation with only the white part of the
velocity term, plus (the span's own term, PoseHistory._persistent)

    P_v(s) h^2 + (P_v(t2) - P_v(s)) h^2 / 3,   s = max(t1, lock loss), h = t2 - s,

with P_v the filter's velocity covariance in the map frame (constant there: the accelerometer
carries the velocity, and its error does not turn with the vehicle) and the second term its
growth over the interval (a random walk's).
"""

from __future__ import annotations

import numpy as np

from .lie import adjoint_inv, inv, pose


class DeadReckoning:
    def __init__(self, velocity_correlation_s: float, drift_horizon_s: float, rotation_noise_scale: float = 1.0):
        self.velocity_correlation_s = velocity_correlation_s
        self.drift_horizon_s = drift_horizon_s
        self.rotation_noise_scale = rotation_noise_scale
        self.T: np.ndarray | None = None  # current dead-reckoned pose (map)
        self.S = np.zeros((6, 6))  # covariance of T_epoch^-1 T since the last reset
        # the same without the persistent part of the velocity term; None while it has none (equal to S)
        self.S_w: np.ndarray | None = None
        self.anchors = 0  # re-anchors so far: an interval across one takes S (PoseHistory.relative_to_latest)
        self._R_v: np.ndarray | None = None  # R v of the previous step (map-frame velocity)
        self._t_ns = 0

    def reset(self, T: np.ndarray, t_ns: int, R_v: np.ndarray) -> None:
        self.T, self._t_ns, self._R_v = T.copy(), t_ns, R_v
        self.S, self.S_w = np.zeros((6, 6)), None
        self.anchors += 1

    def restart_epoch(self) -> None:
        """A keyframe: the relative covariance restarts at zero (the pose carries on)."""
        self.S, self.S_w = np.zeros((6, 6)), None

    def step(self, t_ns: int, R: np.ndarray, v: np.ndarray, var_v: np.ndarray, gyro_var: float, dt_gyro_s: float,
             drift_var: float, anchor: np.ndarray | None = None, unaided_s: float = 0.0,
             anchor_cov: np.ndarray | None = None) -> np.ndarray:
        """Advance to t_ns with the filter's attitude R, body velocity v (variances var_v); returns T_dr.

        unaided_s: time since the DVL last had bottom lock. Unaided, the filtered velocity error is
        not white but persists (a bias until the next lock), so the position error grows as
        sigma_v * t: the increment's variance is var_v * 2 t dt, i.e. a correlation time of 2 t.
        anchor_cov: the covariance (map frame) of the filter's correction the anchor carries, added to the step."""
        R_v = R @ v
        if self.T is None:
            self.reset(pose(R, anchor if anchor is not None else np.zeros(3)), t_ns, R_v)
            return self.T
        dt = (t_ns - self._t_ns) * 1e-9
        if dt <= 0:
            return self.T
        p = self.T[:3, 3] + 0.5 * (self._R_v + R_v) * dt if anchor is None else anchor
        T_new = pose(R, p)
        dT = inv(self.T) @ T_new
        A = adjoint_inv(dT)
        q = np.empty(6)
        q[0:3] = self.rotation_noise_scale * gyro_var * dt_gyro_s * dt
        q[3:6] = var_v * self.velocity_correlation_s * dt
        common = np.diag(q)
        if anchor is not None:
            self.anchors += 1
            if anchor_cov is not None:
                common[3:6, 3:6] += R.T @ anchor_cov @ R  # rho is in the body frame
        if drift_var > 0:  # yaw about map z, expressed in the body frame
            e = R[2]
            common[0:3, 0:3] += np.outer(e, e) * (drift_var * self.drift_horizon_s * dt)
        S = A @ self.S @ A.T + common
        S_w = None if self.S_w is None else A @ self.S_w @ A.T + common
        if 2.0 * unaided_s > self.velocity_correlation_s:  # the persistent part, spread (module docstring)
            if S_w is None:
                S_w = S.copy()  # they part here
            S[3:6, 3:6] += np.diag(var_v * ((2.0 * unaided_s - self.velocity_correlation_s) * dt))
        self.S = 0.5 * (S + S.T)
        self.S_w = None if S_w is None else 0.5 * (S_w + S_w.T)
        self.T, self._R_v, self._t_ns = T_new, R_v, t_ns
        return self.T
