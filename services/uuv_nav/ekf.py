"""INS error-state EKF in the local NED map frame (paper section 2).

Nominal state: position p (map, m), attitude R (body FRD -> map), body velocity v
(m/s), body angular velocity w (rad/s), the AHRS yaw offset b (rad: AHRS yaw = true
yaw + b) and its drift rate d (rad/s), plus a clone (p_c, R_c) of the pose at the last
keyframe (stochastic cloning), so the covariance of the motion since the keyframe
comes straight out of the filter; with ekf.water_track also the ocean current c (map north,
east, m/s) that the DVL's water track measures the velocity relative to; with ekf.accel_bias
the accelerometer's bias a (body, m/s^2).

Error state (20, 22 with the current, +3 with the bias): dp(0:3) map, dth(3:6) body, dv(6:9),
dw(9:12), db(12), dd(13), dp_c(14:17), dth_c(17:20), dc(20:22), da(last 3).  R = R_hat Exp(dth),
p = p_hat + dp.

Process model: p' = R v, R' = R [w]x, v' = f - a + R^T g - w x v (AHRS specific force f; a random
walk if there is none), w' random walk, b' = d, d' = 0, c' and a' random walks (v is over ground:
the current enters only through water track; the bias only through the velocity's dynamics, so
bottom track, or GNSS at the surface, makes it observable and an unaided dive then keeps it).
Measurements: AHRS orientation (Rz(b) R) and rate, DVL velocity at its lever arm (bottom track:
R_dvl^T (v + w x r_dvl); water track: R_dvl^T (v + w x r_dvl - R^T c)), depth sensor at its lever
arm, GNSS horizontal position at the antenna.  Bottom track and water track together, or GNSS
and water track at the surface, make c observable; without bottom lock water track then keeps the
velocity measured, to the current's uncertainty.

Cost (this runs ~30 predictions and updates per simulated second, per instance): the clone
has no dynamics, so the transition is Phi = blockdiag(Phi_14, I_6) and only the 14x14 block
and the 14x6 cross-covariance are propagated; each measurement Jacobian is non-zero on one
contiguous column range [lo, hi), so H P = H_c P[lo:hi]; K = (S^-1 H P)^T and the
covariance update P - K H P is the Joseph form's value for this optimal gain (one LAPACK
Cholesky solve for K and S^-1 r: np.linalg.inv's Python overhead exceeds the arithmetic).  The
results equal the dense textbook form to rounding (tests/test_nav_ekf_equivalence.py).  The bias
couples into the dynamic block: Phi's rows 0:14 get the 14x3 block Gamma at its columns, applied
beside Phi's (the bias rows are the identity).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dposv as _dposv

from coopnav.geometry import euler_to_rot
from coopnav.vehicles import UuvGeometry

from .config import EkfConfig
from .ekf_outputs import EkfOutputs
from .ekf_state import I_NC, NC, PC, TH, B, C, D, N, P, V, W
from .lie import skew, so3_exp, so3_log

G = 9.81  # m/s^2, gravity along map z (NED, down)


def _mount(m) -> tuple[np.ndarray, np.ndarray]:
    return euler_to_rot(*m.rpy_rad), np.array(m.position_m, dtype=float)


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class InsEkf(EkfOutputs):
    def __init__(self, cfg: EkfConfig, geometry: UuvGeometry, yaw_drift_rps: float):
        self.cfg = cfg
        self.yaw_drift_rps = yaw_drift_rps
        self.R_ahrs, _ = _mount(geometry.ahrs)
        self._ahrs_identity = bool(np.array_equal(self.R_ahrs, np.eye(3)))
        self.R_dvl, self.r_dvl = _mount(geometry.dvl)
        _, self.r_depth = _mount(geometry.depth)
        _, self.r_gnss = _mount(geometry.gnss)
        # Constant parts of the DVL and depth/GNSS Jacobians.
        self._H_dvl = np.hstack([self.R_dvl.T, -self.R_dvl.T @ skew(self.r_dvl)])  # columns V, W (6:12)
        self._skew_depth = skew(self.r_depth)
        self._skew_gnss = skew(self.r_gnss)
        self._H_ahrs = np.zeros((6, 10))  # columns TH, V, W, B (3:13); the B column is set per update
        self._H_ahrs[0:3, 0:3] = np.eye(3)
        self._H_ahrs[3:6, 6:9] = np.eye(3)
        self._Rn_ahrs_key: tuple[float, float] | None = None
        self._Rn_ahrs = np.eye(6)
        self.has_current = cfg.water_track
        self.has_accel_bias = cfg.accel_bias
        n = N + 2 if self.has_current else N
        self.A = slice(n, n + 3)  # the accelerometer bias's states, with ekf.accel_bias
        self.n = n = n + 3 if self.has_accel_bias else n
        self._q_diag = slice(3 * (n + 1), 13 * (n + 1), n + 1)  # flat indices of the diagonal entries 3..12 of P
        self._c_diag = slice(20 * (n + 1), 22 * (n + 1), n + 1)  # and of the current's (20, 21)
        self._a_diag = slice(self.A.start * (n + 1), self.A.stop * (n + 1), n + 1)  # and of the bias's
        self._J_rel = np.zeros((6, n))
        self._J_rel[0:3, 3:6] = np.eye(3)
        self.aligned = False
        self.t_ns = 0
        # The vector-space states live in one buffer laid out like the error state, so an update adds
        # dx in one operation; p, v, w, p_c are views of it (always written in place), b and d its
        # entries 12 and 13.  The attitude slots (3:6, 17:20) are scratch: attitudes are matrices.
        self._x = np.zeros(n)
        self.p, self.v, self.w, self.p_c = self._x[P], self._x[V], self._x[W], self._x[PC]
        self.R = np.eye(3)
        self.R_c = np.eye(3)
        self.P = np.eye(n)
        self.bottom_lock = True
        self.rejected_outliers = 0
        self.f_body: np.ndarray | None = None  # latest specific force, body frame (m/s^2)
        self.f_var = 0.0
        # Continuous-time error dynamics of the 14 dynamic states; constant entries set once.
        self._F = np.zeros((NC, NC))
        self._F[TH, W] = np.eye(3)
        self._F[B, D] = 1.0
        self._F_accel = False
        self._q_v2 = -1.0
        self._q_rate = np.zeros(10)

    @property
    def b(self) -> float:
        return float(self._x[B])

    @b.setter
    def b(self, value: float) -> None:
        self._x[B] = value

    @property
    def d(self) -> float:
        return float(self._x[D])

    @d.setter
    def d(self, value: float) -> None:
        self._x[D] = value

    # ------------------------------------------------------------------ alignment
    def align(self, t_ns: int, R_body: np.ndarray, p: np.ndarray, pos_std: np.ndarray, att_std: float) -> None:
        """Initial alignment: attitude from the AHRS, position from GNSS (+ depth)."""
        c = self.cfg
        self.t_ns, self.R = t_ns, R_body.copy()
        self._x[:] = 0.0
        self.p[:] = p
        sd = np.zeros(self.n)
        if self.has_current:
            sd[C] = c.initial_current_std_mps
        if self.has_accel_bias:
            sd[self.A] = c.initial_accel_bias_std_mps2
        sd[P] = pos_std
        sd[TH] = att_std
        sd[V] = c.initial_velocity_std_mps
        sd[W] = 0.05
        sd[B] = att_std  # the AHRS offset starts at its white-noise level
        sd[D] = max(self.yaw_drift_rps, 1e-9)
        self.P = np.diag(sd**2)
        self.aligned = True
        self.reset_clone()

    # ------------------------------------------------------------------ checkpoint
    def state(self) -> dict[str, np.ndarray]:
        """The filter's whole state (copies): what a restarted process resumes from (checkpoint.py)."""
        return {"t_ns": np.int64(self.t_ns), "x": self._x.copy(), "R": self.R.copy(), "R_c": self.R_c.copy(),
                "P": self.P.copy(), "bottom_lock": np.bool_(self.bottom_lock)}  # fmt: skip

    def restore(self, state: dict[str, np.ndarray]) -> None:
        """Resume from state() (aligned): the next prediction carries it to the next sample's time.
        ValueError if its state has another size (ekf.water_track or ekf.accel_bias changed across the restart)."""
        if np.shape(state["x"]) != (self.n,) or np.shape(state["P"]) != (self.n, self.n):
            raise ValueError(f"a checkpoint of {np.shape(state['x'])[0]} states, this filter has {self.n}")
        self.t_ns = int(state["t_ns"])
        self._x[:] = state["x"]  # in place: p, v, w, p_c are views of it
        self.R, self.R_c, self.P = state["R"].copy(), state["R_c"].copy(), state["P"].copy()
        self.bottom_lock = bool(state["bottom_lock"])
        self.aligned = True
        self.reset_clone()

    # ------------------------------------------------------------------ prediction
    def predict(self, t_ns: int) -> None:
        dt = (t_ns - self.t_ns) * 1e-9
        if dt <= 0:
            return
        R = self.R
        c = self.cfg
        accel = self.f_body is not None and c.use_accelerometer
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
        vx, vy, vz = self.v.tolist()
        wx, wy, wz = self.w.tolist()
        # Error dynamics F (14x14), written from scalars: row i of -R [v]x is v x R_i.
        F = self._F
        F[P, 3:9] = ((vy * r02 - vz * r01, vz * r00 - vx * r02, vx * r01 - vy * r00, r00, r01, r02),
                     (vy * r12 - vz * r11, vz * r10 - vx * r12, vx * r11 - vy * r10, r10, r11, r12),
                     (vy * r22 - vz * r21, vz * r20 - vx * r22, vx * r21 - vy * r20, r20, r21, r22))
        F[TH, TH] = ((0.0, wz, -wy), (-wz, 0.0, wx), (wy, -wx, 0.0))  # -[w]x
        if accel:
            gx, gy, gz = r20 * G, r21 * G, r22 * G  # R^T g
            F[V, 3:12] = ((0.0, -gz, gy, 0.0, wz, -wy, 0.0, -vz, vy),  # [R^T g]x, -[w]x, [v]x
                          (gz, 0.0, -gx, -wz, 0.0, wx, vz, 0.0, -vx),
                          (-gy, gx, 0.0, wy, -wx, 0.0, -vy, vx, 0.0))
        elif self._F_accel:
            F[V, :] = 0.0
        self._F_accel = accel
        Phi = F @ F
        Phi *= 0.5 * dt * dt
        Phi += F * dt
        Phi += I_NC
        if not self.bottom_lock and c.dvl_loss_velocity_random_walk is not None:
            q_v2 = c.dvl_loss_velocity_random_walk**2
        elif accel:
            q_v2 = c.velocity_random_walk**2 + self.f_var
        else:
            q_v2 = c.velocity_random_walk_no_accel**2
        if q_v2 != self._q_v2:  # process noise rates on the diagonal 3..12, per second
            self._q_v2 = q_v2
            a2, w2 = c.attitude_random_walk**2, c.angular_rate_random_walk**2
            self._q_rate = np.array((a2, a2, a2, q_v2, q_v2, q_v2, w2, w2, w2, c.yaw_bias_random_walk**2))
        # P <- blockdiag(Phi, I) P blockdiag(Phi, I)^T + Q, in place: rows 0:14, then columns 0:14.
        Pm = self.P
        if not Pm.flags.c_contiguous:
            self.P = Pm = np.ascontiguousarray(Pm)
        if self.has_accel_bias and accel:
            # Gamma = F_a dt + F F_a dt^2 / 2 with F_a = -I at rows V (dv' = -da): -(E_V dt + F[:, V] dt^2 / 2).
            Gamma = F[:, V] * (-0.5 * dt * dt)
            Gamma[(6, 7, 8), (0, 1, 2)] -= dt
            A = self.A
            Pm[:NC] = Phi @ Pm[:NC] + Gamma @ Pm[A]
            Pm[:, :NC] = Pm[:, :NC] @ Phi.T + Pm[:, A] @ Gamma.T
        else:
            Pm[:NC] = Phi @ Pm[:NC]
            Pm[:, :NC] = Pm[:, :NC] @ Phi.T
        Pm.reshape(-1)[self._q_diag] += self._q_rate * dt
        if self.has_current:
            Pm.reshape(-1)[self._c_diag] += c.current_random_walk**2 * dt
        if self.has_accel_bias:
            Pm.reshape(-1)[self._a_diag] += c.accel_bias_random_walk**2 * dt
        h = 0.5 * dt
        E_half = so3_exp((h * wx, h * wy, h * wz))
        R_mid = R @ E_half
        self.p += R_mid @ self.v * dt
        if accel:
            fx, fy, fz = (self.f_body - self._x[self.A]).tolist() if self.has_accel_bias else self.f_body.tolist()
            cx, cy, cz = wy * vz - wz * vy, wz * vx - wx * vz, wx * vy - wy * vx  # w x v
            self.v[:] = (vx + (fx + gx - cx) * dt, vy + (fy + gy - cy) * dt, vz + (fz + gz - cz) * dt)
        self.R = R_mid @ E_half  # R Exp(w dt) = R Exp(w dt / 2)^2
        self._x[B] += self._x[D] * dt
        self.t_ns = t_ns

    # ------------------------------------------------------------------ updates
    def _update(self, r: np.ndarray, lo: int, hi: int, H_c: np.ndarray, Rn: np.ndarray, gate: float | None = None) -> bool:
        """Measurement update with H non-zero only in columns lo:hi (H_c = H[:, lo:hi])."""
        Pm = self.P
        m = len(r)
        if gate is None:
            HP = H_c @ Pm[lo:hi]
            S = HP[:, lo:hi] @ H_c.T + Rn
            X = self._solve(S, HP)  # S^-1 H P = K^T
            dx = r @ X  # K r
        else:
            n = self.n
            HPr = np.empty((m, n + 1))  # [H P | r]: one solve gives S^-1 H P (= K^T) and S^-1 r for the gate
            HP = HPr[:, :n]
            np.matmul(H_c, Pm[lo:hi], out=HP)
            HPr[:, n] = r
            S = HP[:, lo:hi] @ H_c.T + Rn
            Xr = self._solve(S, HPr)
            Sinv_r = Xr[:, n]
            if float(r @ Sinv_r) > gate:
                self.rejected_outliers += 1
                return False
            X = Xr[:, :n]
            dx = Sinv_r @ HP  # K r
        Pm = Pm - X.T @ HP  # P - K H P
        self.P = 0.5 * (Pm + Pm.T)
        self._x += dx  # p, v, w, b, d, p_c (and c, a)
        d = dx.tolist()
        self.R = self.R @ so3_exp(d[3:6])
        self.R_c = self.R_c @ so3_exp(d[17:20])
        return True

    @staticmethod
    def _solve(S: np.ndarray, B: np.ndarray) -> np.ndarray:
        """S^-1 B for the SPD innovation covariance S (Cholesky; a scalar division when 1x1)."""
        if S.shape[0] == 1:
            return B / S[0, 0]
        _, X, info = _dposv(S, B)
        if info != 0:  # not positive definite (cannot happen with Rn > 0 and a PSD P): plain solve
            X = np.linalg.solve(S, B)
        return X

    def set_specific_force(self, f_sensor: np.ndarray | None, std: float) -> None:
        """Accelerometer input (sensor frame, m/s^2) used by the following predictions."""
        if f_sensor is None:
            self.f_body = None
        else:  # an identity mount is exact: skip the product
            self.f_body = f_sensor if self._ahrs_identity else self.R_ahrs @ f_sensor
        self.f_var = std * std

    def update_ahrs(self, R_sensor: np.ndarray, w_sensor: np.ndarray, orient_std: float, rate_std: float) -> None:
        c = self.cfg
        R_meas = R_sensor if self._ahrs_identity else R_sensor @ self.R_ahrs.T
        r_att = so3_log((_rz(float(self._x[B])) @ self.R).T @ R_meas)
        # H: rows 0:3 = [I at TH, R^T e_z at B], rows 3:6 = [I at W]; columns TH..B = 3:13.
        H_c = self._H_ahrs
        H_c[0:3, 9] = self.R[2]
        r = np.empty(6)
        r[0:3] = r_att
        np.subtract(w_sensor if self._ahrs_identity else self.R_ahrs @ w_sensor, self.w, out=r[3:6])
        so = max(orient_std, c.min_orientation_std_rad) ** 2
        sw = max(rate_std, c.min_angular_velocity_std_rps) ** 2
        if self._Rn_ahrs_key != (so, sw):  # the stds rarely change: keep the matrix
            self._Rn_ahrs_key, self._Rn_ahrs = (so, sw), np.diag((so, so, so, sw, sw, sw))
        self._update(r, 3, 13, H_c, self._Rn_ahrs)

    def update_dvl(self, v_dvl: np.ndarray, std: float) -> bool:
        """v_dvl = R_dvl^T (v + w x r_dvl) in the DVL frame."""
        self.bottom_lock = True
        H_c = self._H_dvl  # [R_dvl^T, -R_dvl^T [r_dvl]x] on columns V, W
        h = H_c[:, 0:3] @ self.v + H_c[:, 3:6] @ self.w  # -[r]x w = w x r
        s = max(std, self.cfg.min_velocity_std_mps) ** 2
        return self._update(v_dvl - h, 6, 12, H_c, np.diag((s, s, s)), gate=400.0)

    def update_water_track(self, v_dvl: np.ndarray, std: float) -> bool:
        """v_dvl = R_dvl^T (v + w x r_dvl - R^T c) in the DVL frame, c = (c_n, c_e, 0) in the map.

        With R = R_hat Exp(dth), R^T c ~ u + [u]x dth (u = R_hat^T c), so the Jacobian is
        -R_dvl^T [u]x at TH, the bottom-track one at V, W and -R_dvl^T R^T[:, 0:2] at C: columns 3:22."""
        if not self.has_current:
            raise RuntimeError("water track needs the current states (ekf.water_track)")
        R = self.R
        u = R[0:2].T @ self._x[C]  # R^T c, body frame
        H_c = np.zeros((3, 19))
        H_c[:, 0:3] = -self.R_dvl.T @ skew(u)
        H_c[:, 3:9] = self._H_dvl
        H_c[:, 17:19] = -self.R_dvl.T @ R[0:2].T
        h = self._H_dvl[:, 0:3] @ (self.v - u) + self._H_dvl[:, 3:6] @ self.w
        s = max(std, self.cfg.min_water_track_std_mps) ** 2
        return self._update(v_dvl - h, 3, 22, H_c, np.diag((s, s, s)), gate=400.0)

    def current(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(the current (north, east) in the map, m/s; its 2x2 covariance), None without the current states."""
        return (self._x[C].copy(), self.P[C, C].copy()) if self.has_current else None

    def accel_bias(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(the accelerometer bias, body frame, m/s^2; its 3x3 covariance), None without the bias states."""
        return (self._x[self.A].copy(), self.P[self.A, self.A].copy()) if self.has_accel_bias else None

    def dvl_lost(self) -> None:
        self.bottom_lock = False  # predict through it (ekf.dvl_loss_velocity_random_walk)

    def update_depth(self, depth_m: float, std: float) -> bool:
        R = self.R
        h = self.p[2] + float(R[2] @ self.r_depth)
        H_c = np.empty((1, 4))  # columns z (2) and TH (3:6)
        H_c[0, 0] = 1.0
        H_c[0, 1:4] = -(R[2] @ self._skew_depth)
        s = max(std, self.cfg.min_depth_std_m)
        return self._update(np.array([depth_m - h]), 2, 6, H_c, np.array([[s * s]]), gate=100.0)

    def update_gnss(self, pos_xy: np.ndarray, std: float) -> bool:
        R = self.R
        h = self.p[:2] + R[:2] @ self.r_gnss
        H_c = np.zeros((2, 6))  # columns P (0:3) and TH (3:6)
        H_c[0, 0] = H_c[1, 1] = 1.0
        H_c[:, 3:6] = -R[:2] @ self._skew_gnss
        s = max(std, self.cfg.min_gnss_std_m) ** 2
        return self._update(np.asarray(pos_xy, dtype=float) - h, 0, 6, H_c, np.diag((s, s)), gate=1000.0)
