"""The optimised EKF (block propagation, column-range Jacobians, Cholesky solves) equals the
straightforward dense formulation -- 20x20 F (22x22 with the current states, +3 with the accelerometer bias), Phi = I + F dt + F^2 dt^2 / 2, dense H, S^-1 by
np.linalg.inv, Joseph-form covariance update -- to rounding, step by step on a synthetic survey."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopnav.geometry import skew
from coopnav.vehicles import Mount, UuvGeometry
from services.uuv_nav import synthetic
from services.uuv_nav.config import NavConfig
from services.uuv_nav.ekf import InsEkf, _rz
from services.uuv_nav.ekf_state import PC, TH, THC, B, C, D, P, V, W
from services.uuv_nav.ins import InsFrontEnd
from services.uuv_nav.lie import adjoint, inv, pose, so3_exp, so3_log

GRAVITY = np.array([0.0, 0.0, 9.81])


class DenseEkf(InsEkf):
    """The textbook EKF over the same state, written for clarity, not speed."""

    def predict(self, t_ns: int) -> None:
        dt = (t_ns - self.t_ns) * 1e-9
        if dt <= 0:
            return
        R, v, w, c, N = self.R, self.v, self.w, self.cfg, self.n
        accel = self.f_body is not None and c.use_accelerometer
        F = np.zeros((N, N))
        F[P, TH] = -R @ skew(v)
        F[P, V] = R
        F[TH, TH] = -skew(w)
        F[TH, W] = np.eye(3)
        F[B, D] = 1.0
        if accel:
            F[V, TH] = skew(R.T @ GRAVITY)
            F[V, V] = -skew(w)
            F[V, W] = skew(v)
            if self.has_accel_bias:
                F[V, self.A] = -np.eye(3)
        Phi = np.eye(N) + F * dt + 0.5 * (F @ F) * dt * dt
        if not self.bottom_lock and c.dvl_loss_velocity_random_walk is not None:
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
        if self.has_current:
            Q[C] = c.current_random_walk**2 * dt
        if self.has_accel_bias:
            Q[self.A] = c.accel_bias_random_walk**2 * dt
        self.P = Phi @ self.P @ Phi.T + np.diag(Q)
        self.p = self.p + R @ so3_exp(0.5 * dt * w) @ v * dt
        if accel:
            bias = self._x[self.A] if self.has_accel_bias else 0.0
            self.v = v + (self.f_body - bias + R.T @ GRAVITY - np.cross(w, v)) * dt
        self.R = R @ so3_exp(w * dt)
        self.b += self.d * dt
        self.t_ns = t_ns

    def _dense_update(self, r, H, Rn, gate=None) -> bool:
        S = H @ self.P @ H.T + Rn
        Sinv = np.linalg.inv(S)
        if gate is not None and float(r @ Sinv @ r) > gate:
            self.rejected_outliers += 1
            return False
        K = self.P @ H.T @ Sinv
        dx = K @ r
        IKH = np.eye(self.n) - K @ H
        self.P = IKH @ self.P @ IKH.T + K @ Rn @ K.T
        self.P = 0.5 * (self.P + self.P.T)
        self.p += dx[P]
        self.R = self.R @ so3_exp(dx[TH])
        self.v += dx[V]
        self.w += dx[W]
        self.b += dx[B]
        self.d += dx[D]
        self.p_c += dx[PC]
        self.R_c = self.R_c @ so3_exp(dx[THC])
        if self.has_current:
            self._x[C] += dx[C]
        if self.has_accel_bias:
            self._x[self.A] += dx[self.A]
        return True

    def set_specific_force(self, f_sensor, std) -> None:
        self.f_body = None if f_sensor is None else self.R_ahrs @ f_sensor
        self.f_var = std * std

    def update_ahrs(self, R_sensor, w_sensor, orient_std, rate_std) -> None:
        c = self.cfg
        r_att = so3_log((_rz(self.b) @ self.R).T @ R_sensor @ self.R_ahrs.T)
        H = np.zeros((6, self.n))
        H[0:3, TH] = np.eye(3)
        H[0:3, B] = self.R.T @ np.array([0.0, 0.0, 1.0])
        H[3:6, W] = np.eye(3)
        r = np.concatenate([r_att, self.R_ahrs @ w_sensor - self.w])
        so, sw = max(orient_std, c.min_orientation_std_rad), max(rate_std, c.min_angular_velocity_std_rps)
        self._dense_update(r, H, np.diag([so**2] * 3 + [sw**2] * 3))

    def update_dvl(self, v_dvl, std) -> bool:
        self.bottom_lock = True
        h = self.R_dvl.T @ (self.v + np.cross(self.w, self.r_dvl))
        H = np.zeros((3, self.n))
        H[:, V] = self.R_dvl.T
        H[:, W] = -self.R_dvl.T @ skew(self.r_dvl)
        s = max(std, self.cfg.min_velocity_std_mps)
        return self._dense_update(v_dvl - h, H, np.eye(3) * s**2, gate=400.0)

    def update_water_track(self, v_dvl, std) -> bool:
        c_map = np.array([*self._x[C], 0.0])
        u = self.R.T @ c_map
        h = self.R_dvl.T @ (self.v + np.cross(self.w, self.r_dvl) - u)
        H = np.zeros((3, self.n))
        H[:, TH] = -self.R_dvl.T @ skew(u)
        H[:, V] = self.R_dvl.T
        H[:, W] = -self.R_dvl.T @ skew(self.r_dvl)
        H[:, C] = -self.R_dvl.T @ self.R.T[:, 0:2]
        s = max(std, self.cfg.min_water_track_std_mps)
        return self._dense_update(v_dvl - h, H, np.eye(3) * s**2, gate=400.0)

    def update_depth(self, depth_m, std) -> bool:
        h = self.p[2] + (self.R @ self.r_depth)[2]
        H = np.zeros((1, self.n))
        H[0, 2] = 1.0
        H[0, TH] = -(self.R @ skew(self.r_depth))[2]
        s = max(std, self.cfg.min_depth_std_m)
        return self._dense_update(np.array([depth_m - h]), H, np.array([[s * s]]), gate=100.0)

    def update_gnss(self, pos_xy, std) -> bool:
        h = (self.p + self.R @ self.r_gnss)[:2]
        H = np.zeros((2, self.n))
        H[:, P] = np.eye(3)[:2]
        H[:, TH] = (-self.R @ skew(self.r_gnss))[:2]
        s = max(std, self.cfg.min_gnss_std_m)
        return self._dense_update(np.asarray(pos_xy) - h, H, np.eye(2) * s * s, gate=1000.0)

    def relative_covariance_since_clone(self) -> np.ndarray:
        T_rel = inv(pose(self.R_c, self.p_c)) @ self.pose()
        J = np.zeros((6, self.n))
        J[0:3, 3:6] = np.eye(3)
        J[3:6, 0:3] = self.R.T
        Xi_c = np.zeros((6, 6))
        Xi_c[0:3, 3:6] = np.eye(3)
        Xi_c[3:6, 0:3] = self.R_c.T
        J[:, 14:20] = -adjoint(inv(T_rel)) @ Xi_c
        return J @ self.P @ J.T


def _state(e: InsEkf) -> np.ndarray:
    current = e.current()[0] if e.has_current else []
    bias = e.accel_bias()[0] if e.has_accel_bias else []
    return np.concatenate([e.p, e.R.ravel(), e.v, e.w, [e.b, e.d], e.p_c, e.R_c.ravel(), current, bias])


def _cov_diff(P_a: np.ndarray, P_b: np.ndarray) -> float:
    """Largest difference in units of the entries' standard deviations (sqrt(P_ii P_jj))."""
    s = np.sqrt(np.abs(np.diag(P_b)))
    return float(np.max(np.abs(P_a - P_b) / np.outer(s, s)))


ROTATED = UuvGeometry(ahrs=Mount(rpy_rad=(0.02, -0.01, 0.03)), dvl=Mount(position_m=(-0.35, 0.02, 0.08),
                                                                         rpy_rad=(0.0, 0.0, math.pi / 4)))


@pytest.mark.parametrize(("use_accelerometer", "geometry", "water_track", "accel_bias"),
                         [(True, UuvGeometry(), False, False), (False, ROTATED, False, False),
                          (True, ROTATED, True, False), (True, UuvGeometry(), False, True),
                          (True, ROTATED, True, True), (False, UuvGeometry(), False, True)])
def test_optimised_ekf_matches_dense_reference_step_by_step(use_accelerometer, geometry, water_track, accel_bias):
    s = synthetic.generate(duration_s=90.0, seed=21, sensor_profile="low-cost", mbes=False, usbl_period_s=0,
                           dvl_loss=[(50.0, 60.0)], current_mps=(0.08, -0.05) if water_track else None,
                           accel_bias_mps2=(0.01, -0.02, 0.005) if accel_bias else (0.0, 0.0, 0.0))
    cfg = NavConfig.model_validate({"sensor_profile": "low-cost", "geometry": geometry.model_dump(),
                                    "ekf": {"use_accelerometer": use_accelerometer, "water_track": water_track,
                                            "accel_bias": accel_bias}})
    fast, ref = InsFrontEnd(cfg), InsFrontEnd(cfg)
    ref.ekf = DenseEkf(cfg.ekf, cfg.geometry, cfg.yaw_drift_rps())
    worst_state = worst_cov = worst_rel = 0.0
    steps = 0
    for i, (key, m) in enumerate(s.messages):
        kind = key.rsplit("/", 1)[1]
        for fe in (fast, ref):
            getattr(fe, f"on_{kind}")(m)
        if i % 1200 == 600 and fast.aligned:  # a keyframe now and then: the clone restarts
            fast.keyframe()
            ref.keyframe()
        if kind == "ahrs" and fast.aligned:
            steps += 1
            worst_state = max(worst_state, float(np.max(np.abs(_state(fast.ekf) - _state(ref.ekf)))))
            worst_cov = max(worst_cov, _cov_diff(fast.ekf.P, ref.ekf.P))
            S_fast, S_ref = fast.history.epochs[-1].S[-1], ref.history.epochs[-1].S[-1]
            if S_ref.any():
                worst_rel = max(worst_rel, _cov_diff(S_fast, S_ref))
    assert steps > 1500 and fast.counters == ref.counters
    assert fast.counters["dvl_no_lock"] > 0 and fast.ekf.rejected_outliers == ref.ekf.rejected_outliers
    assert fast.counters["water_track_used"] == (450 if water_track else 0)
    assert worst_state < 1e-9, worst_state
    assert worst_cov < 1e-9, worst_cov
    assert worst_rel < 1e-9, worst_rel
