"""INS front end: sensor messages -> EKF, with alignment, NaN rejection and the pose history.

Every sensor sample is checked (finite, sane) before it touches the filter; rejected
samples are counted by reason.  Samples are processed at their sample time; a sample
older than the filter by more than max_sample_age_s is dropped (counted), a slightly
older one is applied at the filter time.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from coopnav.geoframe import TrueNorth
from coopnav.geometry import quat_to_rot, vec

from .config import NavConfig
from .ekf import InsEkf
from .history import PoseHistory, Unaided
from .lie import sym_psd
from .odometry import DeadReckoning


def sample_ns(msg) -> int:
    return int(msg.header.sample_ns or msg.header.stamp_ns)


def _finite(*xs) -> bool:
    return all(math.isfinite(x) if isinstance(x, float) else bool(np.isfinite(x).all()) for x in xs)


def _velocity(msg, std: float) -> tuple[float, float, float] | None:
    """A DVL velocity (bottom or water track) and its 1-sigma, None unless finite and below 10 m/s."""
    v = _vec3(msg)
    if v is None or not math.isfinite(std) or math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) > 10.0:
        return None
    return v


def _vec3(msg) -> tuple[float, float, float] | None:
    """(x, y, z) of a Vector3 message, None unless all finite (scalar checks: cheaper than numpy's)."""
    x, y, z = msg.x, msg.y, msg.z
    return (x, y, z) if math.isfinite(x) and math.isfinite(y) and math.isfinite(z) else None


class InsFrontEnd:
    def __init__(self, cfg: NavConfig, defer_covariance: bool = False, true_north: TrueNorth | None = None):
        """defer_covariance: history samples compute their relative covariance only when read (the INS
        method reads it at keyframes only; the others at every pose output). true_north: the AHRS headings
        are true (AhrsSample v2), turned into the map's axes at the estimated position (None: the map's
        north is true north, the tangent plane)."""
        self.cfg = cfg
        self.true_north = true_north
        self.defer_covariance = defer_covariance
        self.ekf = InsEkf(cfg.ekf, cfg.geometry, cfg.yaw_drift_rps())
        self.history = PoseHistory()
        o = cfg.odometry
        self.dr = (DeadReckoning(o.velocity_correlation_s, o.drift_horizon_s or cfg.submap.assemble_duration_s,
                                 o.rotation_noise_scale) if cfg.odometry_source() == "dead_reckoning" else None)
        self._gyro_var = cfg.ekf.min_angular_velocity_std_rps**2
        self._t_last_ahrs: int | None = None
        self._dt_ahrs_s = 0.05
        self._reanchor = False  # the next dead-reckoning step takes the filter's position (GNSS fix, lock back)
        self._anchor_cov = np.zeros((3, 3))  # the covariance of that correction (map frame, m^2)
        self.counters: Counter[str] = Counter()
        self._last_ahrs: tuple[np.ndarray, float] | None = None
        self._last_depth: float | None = None
        self._first_ns: int | None = None
        self.lock_lost_ns: int | None = None  # first DVL sample without bottom lock since the last with it
        self.pending_resume: dict | None = None  # a checkpoint to resume from at the first AHRS sample (resume)

    @property
    def aligned(self) -> bool:
        return self.ekf.aligned

    def _reject(self, what: str) -> None:
        self.counters[f"rejected:{what}"] += 1

    def _advance(self, t_ns: int, what: str) -> bool:
        """Predict to t_ns; False if the sample is too old to use."""
        if self._first_ns is None:
            self._first_ns = t_ns
        if not self.ekf.aligned:
            return False
        if t_ns < self.ekf.t_ns - self.cfg.ekf.max_sample_age_s * 1e9:
            self.counters[f"stale:{what}"] += 1
            return False
        self.ekf.predict(t_ns)
        return True

    # ------------------------------------------------------------------ sensors
    def on_ahrs(self, msg) -> bool:
        """True when the filter pose was updated (publish a pose)."""
        t = sample_ns(msg)
        o = msg.orientation
        qw, qx, qy, qz = o.w, o.x, o.y, o.z
        wv = _vec3(msg.angular_velocity)
        nq2 = qw * qw + qx * qx + qy * qy + qz * qz
        if (wv is None or not math.isfinite(nq2) or not math.isfinite(msg.orientation_std_rad)
                or not math.isfinite(msg.angular_velocity_std) or abs(math.sqrt(nq2) - 1) > 1e-3):
            self._reject("ahrs")
            return False
        nq = math.sqrt(nq2)
        q = (qw / nq, qx / nq, qy / nq, qz / nq)
        if self.true_north is not None:
            q = self.true_north.ahrs_in_map(q, msg.header.version, float(self.ekf.p[0]), float(self.ekf.p[1]))
        R_s = quat_to_rot(q)
        self._last_ahrs = (R_s, msg.orientation_std_rad)
        self._gyro_var = max(msg.angular_velocity_std, self.cfg.ekf.min_angular_velocity_std_rps) ** 2
        if self._t_last_ahrs is not None and t > self._t_last_ahrs:
            self._dt_ahrs_s = min((t - self._t_last_ahrs) * 1e-9, 1.0)  # the rate sensor's sample interval
        self._t_last_ahrs = t
        if self.pending_resume is not None and not self.ekf.aligned:
            self._resume(self.pending_resume, t)
        if not self.ekf.aligned:
            self._try_align_without_gnss(t)
            return False
        if not self._advance(t, "ahrs"):
            return False
        f = _vec3(msg.linear_acceleration)
        usable = f is not None and math.isfinite(msg.linear_acceleration_std) and 0.0 < math.sqrt(
            f[0] * f[0] + f[1] * f[1] + f[2] * f[2]) < 50.0
        self.ekf.set_specific_force(np.array(f) if usable else None, msg.linear_acceleration_std)
        self.ekf.update_ahrs(R_s, np.array(wv), msg.orientation_std_rad, msg.angular_velocity_std)
        self._record()
        return True

    def on_dvl(self, msg) -> None:
        t = sample_ns(msg)
        if not msg.bottom_lock:
            self.counters["dvl_no_lock"] += 1
            if self._advance(t, "dvl"):
                self.ekf.dvl_lost()
                self._water_track(msg)
            if self.lock_lost_ns is None:
                self.lock_lost_ns = t
            return
        v = _velocity(msg.velocity, msg.velocity_std_mps)
        if v is None:
            self._reject("dvl")
            return
        if self._advance(t, "dvl"):
            lock_back = self.lock_lost_ns is not None and self.dr is not None
            P_before = self.ekf.P[0:3, 0:3].copy() if lock_back else None
            if not self.ekf.update_dvl(np.array(v), msg.velocity_std_mps):
                self.counters["outlier:dvl"] += 1
            self._water_track(msg)
            if lock_back:
                # Bottom lock is back: the filter's position has just been corrected through its
                # position-velocity(-bias) correlation, which the integrated velocity never sees.
                self._anchor_to_filter(P_before)
            self.lock_lost_ns = None

    def _water_track(self, msg) -> None:
        """The sample's water track (DvlSample v2; a v1 sample has none), with ekf.water_track; the filter is
        at the sample's time."""
        if not (self.ekf.has_current and msg.water_track):
            return
        v = _velocity(msg.water_velocity, msg.water_velocity_std_mps)
        if v is None:
            self._reject("dvl_water_track")
        elif self.ekf.update_water_track(np.array(v), msg.water_velocity_std_mps):
            self.counters["water_track_used"] += 1
        else:
            self.counters["outlier:dvl_water_track"] += 1

    def on_depth(self, msg) -> None:
        t = sample_ns(msg)
        if not _finite(msg.depth_m, msg.std_m) or not -5.0 < msg.depth_m < 11000.0:
            self._reject("depth")
            return
        self._last_depth = msg.depth_m
        if self._advance(t, "depth") and not self.ekf.update_depth(msg.depth_m, msg.std_m):
            self.counters["outlier:depth"] += 1

    def on_gnss(self, msg) -> None:
        if not msg.valid:
            return
        t = sample_ns(msg)
        pos = vec(msg.position_map)
        if not _finite(pos, msg.horizontal_std_m):
            self._reject("gnss")
            return
        if not self.ekf.aligned:
            self._align(t, pos[:2], msg.horizontal_std_m)
            return
        if self._advance(t, "gnss"):
            P_before = self.ekf.P[0:3, 0:3].copy()
            if self.ekf.update_gnss(pos[:2], msg.horizontal_std_m):
                self._anchor_to_filter(P_before)  # surfaced: the dead reckoning re-anchors to the GNSS-aided position
            else:
                self.counters["outlier:gnss"] += 1

    def _anchor_to_filter(self, P_before: np.ndarray) -> None:
        """The next dead-reckoning step takes the filter's position, which an update just corrected. The
        correction dx = K r has covariance P_before - P_after (position block): that much uncertainty
        goes into the step, so a graph node on either side of it does not read the jump as measured motion."""
        self._reanchor = True
        self._anchor_cov += sym_psd(P_before - self.ekf.P[0:3, 0:3])

    # ------------------------------------------------------------------ alignment
    def _align(self, t_ns: int, antenna_xy: np.ndarray | None, std_xy: float) -> None:
        if self._last_ahrs is None:
            return
        R_s, att_std = self._last_ahrs
        e = self.ekf
        R_b = R_s @ e.R_ahrs.T
        p = np.array(self.cfg.ekf.initial_position_m, dtype=float)
        pos_std = np.full(3, self.cfg.ekf.initial_position_std_m)
        if antenna_xy is not None:
            p[:2] = antenna_xy - (R_b @ e.r_gnss)[:2]
            pos_std[:2] = max(std_xy, self.cfg.ekf.min_gnss_std_m)
        if self._last_depth is not None:
            p[2] = self._last_depth - (R_b @ e.r_depth)[2]
            pos_std[2] = 0.2
        e.align(t_ns, R_b, p, pos_std, max(att_std, self.cfg.ekf.min_orientation_std_rad))
        self.counters["aligned_with_gnss" if antenna_xy is not None else "aligned_without_gnss"] += 1
        self.history.start_epoch(t_ns, e.pose())
        if self.dr is not None:
            self.dr.reset(e.pose(), t_ns, e.R @ e.v)

    def _resume(self, state: dict, t_ns: int) -> None:
        """A restarted process: the filter carries on from its last checkpoint if that is at most
        cfg.checkpoint.max_gap_s before the first sample (else it aligns as at a start)."""
        self.pending_resume = None
        gap_s = (t_ns - int(state["t_ns"])) * 1e-9
        if not 0.0 <= gap_s <= self.cfg.checkpoint.max_gap_s:
            self.counters["checkpoint_not_used"] += 1
            return
        e = self.ekf
        try:
            e.restore(state)
        except ValueError:  # another filter layout (ekf.water_track changed): align as at a start
            self.counters["checkpoint_not_used"] += 1
            return
        self.counters["resumed_from_checkpoint"] += 1
        self.history.start_epoch(e.t_ns, e.pose())
        if self.dr is not None:
            self.dr.reset(e.pose(), e.t_ns, e.R @ e.v)

    def _try_align_without_gnss(self, t_ns: int) -> None:
        if self._first_ns is None:
            self._first_ns = t_ns
        if t_ns - self._first_ns > self.cfg.ekf.align_timeout_s * 1e9:
            self._align(t_ns, None, math.inf)

    # ------------------------------------------------------------------ keyframes
    def _record(self) -> None:
        e = self.ekf
        if self.dr is not None:
            anchor = e.p.copy() if self._reanchor else None
            anchor_cov, self._anchor_cov = self._anchor_cov, np.zeros((3, 3))
            self._reanchor = False  # the next dead-reckoning step takes the filter's position (GNSS fix, lock back)
            unaided_s = 0.0 if self.lock_lost_ns is None or anchor is not None else (e.t_ns - self.lock_lost_ns) * 1e-9
            T = self.dr.step(e.t_ns, e.R, e.v, np.diag(e.P)[6:9], self._gyro_var, self._dt_ahrs_s, float(e.P[13, 13]),
                             anchor, unaided_s=max(unaided_s, 0.0), anchor_cov=anchor_cov if anchor is not None else None)
            # T, S and S_w are rebound by each step, never modified
            self.history.record(e.t_ns, T, self.dr.S, copy=False, unaided=self._unaided(self.dr.S_w, anchor is None))
        else:
            S = e.relative_covariance_deferred() if self.defer_covariance else e.relative_covariance_since_clone()
            self.history.record(e.t_ns, e.pose(), S, copy=False)
        self.history.prune(self.ekf.t_ns - int(self.cfg.ekf.history_s * 1e9))

    def _unaided(self, S_w: np.ndarray | None, unanchored: bool) -> Unaided:
        """The dead reckoning's terms for the motion over one interval (odometry.py, PoseHistory)."""
        e = self.ekf
        lost = self.lock_lost_ns if self.lock_lost_ns is not None and unanchored else -1
        return Unaided(S_w, lost, e.R @ e.P[6:9, 6:9] @ e.R.T, self.dr.anchors)

    def ahrs_yaw_at(self, t_ns: int) -> tuple[float, float] | None:
        """(body yaw the AHRS measured, its 1-sigma) if the latest AHRS sample is at t_ns, else None."""
        if self._last_ahrs is None or self._t_last_ahrs != t_ns:
            return None
        R_s, std = self._last_ahrs
        R_body = R_s @ self.ekf.R_ahrs.T
        return math.atan2(R_body[1, 0], R_body[0, 0]), float(std)

    def keyframe(self) -> tuple[int, np.ndarray]:
        """Clone the pose now (a keyframe); returns (time, INS pose)."""
        self._record()
        self.ekf.reset_clone()
        t = self.ekf.t_ns
        if self.dr is not None:
            T = self.dr.T.copy()
            self.dr.restart_epoch()
        else:
            T = self.ekf.pose()
        self.history.start_epoch(t, T, self._unaided(self.dr.S_w, True) if self.dr is not None else None)
        return t, T
