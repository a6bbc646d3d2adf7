"""Acoustic measurements in the pose graph, each at the time it was measured (PoseGraph's mixin).

USBL fix z at its ping time:         R r + t = z,  r = transponder lever arm (gtsam.GPSFactorArm);
                                     with graph.usbl_range_scale and the fix's line of sight d,
                                     T + k (R r + t - T) = z, T = z - d, k the USBL's range scale
                                     (a chain S(i), range_scale.py); with graph.usbl_mounting_error and
                                     the transceiver's attitude R, T + k R E(m)^T R^T (R r + t - T) = z,
                                     m its mounting error (a chain M(j), usbl_mounting.py)
One-way travel time range at the     |R r + t - L(j)| (+ B(i)) = c (t_arrival - t_emitted),
time its signal arrived (OWTT):      L(j) the USV transducer at the emission (a Point3 variable
                                     with the USV's own position covariance as its prior), so the
                                     USV's uncertainty enters along the line of sight exactly;
                                     B(i) an optional range bias (the modems' clock offset x c),
                                     a chain of variables joined by a random walk

A measurement between two nodes splits the INS edge joining them through a new node U(m) at
its time (within usbl_node_merge_s of a node it attaches to that node); late and out-of-order
ones are placed the same way. Each is gated on its innovation against the graph's prediction
(Mahalanobis, chi-square), and after usbl_gate_reopen consecutive gated ones the next is taken.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, C, L, U

from coopnav.geometry import euler_to_rot, skew

from . import range_scale, usbl_mounting
from .graph_recovery import pose3
from .lie import adjoint, inv
from .range_clock import clock_between, clock_prior, clock_range_factor, propagate

SEEN_IDS = 4096  # duplicate detection window (measurements)
NAN = float("nan")


@dataclass
class FixResult:
    status: str  # "used" | "gated" | "duplicate" | "too_old" | "dropped" (GTSAM could not take it)
    mahalanobis: float = float("nan")
    node: int = 0
    bias_m: float = float("nan")  # a range's bias as predicted before it (graph.owtt_range_bias), m
    bias_std_m: float = float("nan")
    range_scale: float = float("nan")  # a fix's USBL range scale as predicted before it (graph.usbl_range_scale)
    range_scale_std: float = float("nan")
    # the transceiver's mounting error (roll, pitch, yaw, rad) as known before the fix (graph.usbl_mounting_error)
    mounting_rad: tuple = (NAN, NAN, NAN)
    mounting_std_rad: tuple = (NAN, NAN, NAN)


def transponder_factor(key: int, z: np.ndarray, lever: np.ndarray, model) -> gtsam.GPSFactorArm:
    """Error R r + t - z of the transponder at lever arm r (body) against fix z (map).

    GTSAM's GPSFactorArm is exactly this factor (Jacobian [-R [r]x, R]) in C++: a Python
    CustomFactor would call back into Python at every relinearisation of every fix.
    """
    return gtsam.GPSFactorArm(key, np.asarray(z, dtype=float), np.asarray(lever, dtype=float), model)


def robust(kernel: str, k: float, model):
    """`model` under an M-estimator (kernel "huber" / "cauchy", threshold k in units of its sigma), or as it is."""
    if kernel == "none":
        return model
    estimator = {"huber": gtsam.noiseModel.mEstimator.Huber, "cauchy": gtsam.noiseModel.mEstimator.Cauchy}[kernel]
    return gtsam.noiseModel.Robust.Create(estimator.Create(k), model)


def _memoized(odo):
    memo: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def once(t1: int, t2: int) -> tuple[np.ndarray, np.ndarray]:
        r = memo.get((t1, t2))
        if r is None:
            r = memo[(t1, t2)] = odo(t1, t2)
        return r

    return once


@dataclass
class _Bias:
    """The range-bias variable a range uses (acoustic_factors._range_bias)."""

    i: int
    key: int  # B(i), or C(i) with owtt_clock_drift
    new: list  # [(factor, key, first guess)] making a new variable
    estimate_m: float  # the bias at the range's time
    variance_m2: float
    tau_s: float  # the range's time after the variable's epoch (C(i) only)


@dataclass
class _Placement:
    """Where a measurement at t_ns goes: an existing node, or a new one between nodes i and i + 1."""

    i: int
    t_ns: int
    attach: int | None  # an existing node's key, or None: a new U(m)
    T_pred: np.ndarray  # predicted body pose at t_ns (4x4)
    S_pose: np.ndarray  # its 6x6 covariance ([rot, trans], right perturbation)


class AcousticFactors:
    """add_usbl_fix and add_owtt_range for PoseGraph (which holds times, keys, edges and iSAM2)."""

    def _admit(self, ident: tuple, t_ns: int, now_ns: int, t_oldest_odometry: int) -> str | None:
        """'duplicate' / 'too_old', or None: go on."""
        if ident in self._seen_set:
            return "duplicate"
        self._seen.append(ident)
        self._seen_set.add(ident)
        if len(self._seen) > SEEN_IDS:
            self._seen_set.discard(self._seen.popleft())
        if t_ns < self.times[0] or t_ns < now_ns - self.cfg.usbl_max_age_s * 1e9 or t_ns < t_oldest_odometry:
            return "too_old"
        return None

    def _place(self, t_ns: int, odo) -> _Placement:
        i = bisect.bisect_right(self.times, t_ns) - 1  # node A at or before the measurement
        ta, ka = self.times[i], self.keys[i]
        merge = int(self.cfg.usbl_node_merge_s * 1e9)
        attach = None
        if t_ns - ta <= merge:
            attach = ka
        elif i + 1 < len(self.times) and self.times[i + 1] - t_ns <= merge:
            attach = self.keys[i + 1]
        if attach is not None:
            return _Placement(i, t_ns, attach, self.pose(attach), self.marginal(attach))
        T_ab, S_ab = odo(ta, t_ns)
        Ad = adjoint(inv(T_ab))
        return _Placement(i, t_ns, None, self.pose(ka) @ T_ab, Ad @ self.marginal(ka) @ Ad.T + S_ab)

    def _gate(self, kind: str, d2: float, chi2: float) -> bool:
        """True: pass (or the gate reopens after usbl_gate_reopen consecutive rejections of this kind)."""
        if d2 > chi2:
            self._consecutive_gated[kind] += 1
            if self._consecutive_gated[kind] < self.cfg.usbl_gate_reopen:
                return False
        self._consecutive_gated[kind] = 0
        return True

    def _insert(self, at: _Placement, odo, g: gtsam.NonlinearFactorGraph, v: gtsam.Values,
                factors: list) -> int | None:
        """Add the measurement's factors (each made from the node's key) at its node, a new U(m) splitting the
        INS edge if needed; its key, or None if GTSAM could not take the update (nothing entered; the split
        edge is still there).  g must be empty: the new INS edges come first (their factor indices are kept)."""
        edges, remove, split = [], [], None
        attach = at.attach
        if attach is None:
            attach = U(self.n_usbl_nodes)
            ta, ka = self.times[at.i], self.keys[at.i]
            self._chain(g, edges, ka, attach, ta, at.t_ns, odo)
            if at.i + 1 < len(self.times):
                kb, tb = self.keys[at.i + 1], self.times[at.i + 1]
                split = (ka, kb)
                remove.append(self.edge_index[split])
                self._chain(g, edges, attach, kb, at.t_ns, tb, odo)
            v.insert(attach, pose3(at.T_pred))
        for make in factors:
            g.add(make(attach))
        idx = self._update(g, v, remove, extra=self.cfg.extra_update_iterations)
        if idx is None:
            return None
        # Node lists and edge map change only once iSAM2 took the update (a rebuild remaps edge_index).
        if split is not None:
            del self.edge_index[split]
        if at.attach is None:
            self.n_usbl_nodes += 1
            self._insert_node(at.i + 1, at.t_ns, attach)
        self._commit_edges(edges, idx)
        return attach

    # ------------------------------------------------------------------ USBL
    def add_usbl_fix(self, t_ns: int, ping_id: int, z: np.ndarray, cov: np.ndarray, now_ns: int, odo,
                     t_oldest_odometry: int, line_of_sight: np.ndarray | None = None,
                     transceiver_rpy: np.ndarray | None = None) -> FixResult:
        """A fix z (map, 3x3 cov) of the transponder measured at t_ns; line_of_sight, the vector from the
        USV's transceiver to z, lets the graph estimate the USBL's range scale (graph.usbl_range_scale), and with
        transceiver_rpy, the transceiver frame's attitude, its mounting error (graph.usbl_mounting_error)."""
        refused = self._admit((int(ping_id), int(t_ns)), t_ns, now_ns, t_oldest_odometry)
        if refused:
            return FixResult(refused)
        odo = _memoized(odo)  # the prediction and the new edge need the same INS motion
        at = self._place(t_ns, odo)
        z = np.asarray(z, dtype=float)
        p = at.T_pred[:3, :3] @ self.lever + at.T_pred[:3, 3]  # the transponder, predicted
        scale = mount = mounted = None
        if self.cfg.usbl_range_scale and line_of_sight is not None:
            scale = self._scales.variable_for(self.isam, t_ns, float(p[2]))
            if not scale.new:
                self._estimate[scale.key] = scale.x  # the latest estimate read: a rebuild starts from it
        if self.cfg.usbl_mounting_error and line_of_sight is not None and transceiver_rpy is not None:
            mount = self._mountings.variable_for(self.isam, t_ns)
            if not mount.new:
                self._estimate[mount.key] = mount.x
            mounted = usbl_mounting.MountedFix(z, np.asarray(line_of_sight, dtype=float),
                                               euler_to_rot(*transceiver_rpy), self.lever)
        if mount is None:
            d2, reported = self._fix_gate_distance(at, p, z, cov, line_of_sight, scale)
            known = {}
        else:
            d2, reported = self._mounted_gate_distance(at, p, mounted, cov, scale, mount)
            known = dict(zip(("mounting_rad", "mounting_std_rad"), (tuple(a) for a in mount.rad()), strict=True))
        if not self._gate("usbl", d2, self.cfg.usbl_gate_chi2):
            return FixResult("gated", d2, 0, *reported, **known)
        model = self._usbl_model(cov)
        v = gtsam.Values()
        factors = []
        for var in (scale, mount):  # a new S(i) or M(j): its prior, or its model from the one before
            for factor, first_guess in var.new if var is not None else ():
                factors.append(lambda k, f=factor: f)
                v.insert(var.key, first_guess)
        if mount is not None:
            scale_keys = None if scale is None else (scale.key, scale.z_ref)
            factors.append(lambda k: usbl_mounting.mounted_fix_factor(k, mount.key, mounted, model, scale_keys))
        elif scale is not None:
            factors.append(lambda k: range_scale.scaled_fix_factor(k, scale.key, scale.z_ref, z, line_of_sight,
                                                                   self.lever, model))  # fmt: skip
        else:
            factors.append(lambda k: transponder_factor(k, z, self.lever, model))
        key = self._insert(at, odo, gtsam.NonlinearFactorGraph(), v, factors)
        if key is None:
            return FixResult("dropped", d2, 0, *reported, **known)
        self.n_usbl += 1
        if scale is not None:
            self._scales.used(scale, t_ns)
        if mount is not None:
            self._mountings.used(mount, t_ns)
        return FixResult("used", d2, key, *reported, **known)

    def _mounted_gate_distance(self, at: _Placement, p: np.ndarray, fix: usbl_mounting.MountedFix, cov: np.ndarray,
                               scale: range_scale.ScaleVariable | None,
                               mount: usbl_mounting.MountingVariable) -> tuple[float, tuple]:
        """_fix_gate_distance through a head turned by the mounting error (and scaled, with the range scale); p the
        transponder as predicted."""
        s = None if scale is None else (scale.x, scale.z_ref)
        e, H_pose, H_m, H_s = fix.residual(at.T_pred, mount.x, s)
        S = H_pose @ at.S_pose @ H_pose.T + H_m @ mount.P @ H_m.T + cov
        if scale is None:
            return float(e @ np.linalg.solve(S, e)), (NAN, NAN, NAN, NAN)
        S += H_s @ scale.P @ H_s.T
        return float(e @ np.linalg.solve(S, e)), (NAN, NAN, *scale.at(float(p[2])))

    def _fix_gate_distance(self, at: _Placement, p: np.ndarray, z: np.ndarray, cov: np.ndarray, line_of_sight,
                           scale: range_scale.ScaleVariable | None) -> tuple[float, tuple]:
        """Squared Mahalanobis distance of fix z from the graph's prediction p of the transponder at its placement,
        and what the fix reports of the range scale: (bias_m, bias_std_m, scale, scale_std), NaN where not
        estimated."""
        R = at.T_pred[:3, :3]
        Hx = np.hstack([-R @ skew(self.lever), R])
        if scale is None:
            nu, S = z - p, Hx @ at.S_pose @ Hx.T + cov
            return float(nu @ np.linalg.solve(S, nu)), (NAN, NAN, NAN, NAN)
        k, k_std = scale.at(float(p[2]))
        true_los = p - (z - np.asarray(line_of_sight, dtype=float))  # from the transceiver the fix implies
        H_pose = k * Hx + np.outer(true_los, Hx[2]) * (scale.x[1] / range_scale.PER_MILLE)
        H_s = np.outer(true_los, [1.0, p[2] - scale.z_ref]) / range_scale.PER_MILLE
        nu = line_of_sight - k * true_los  # z - (transceiver + k true_los)
        S = H_pose @ at.S_pose @ H_pose.T + H_s @ scale.P @ H_s.T + cov
        return float(nu @ np.linalg.solve(S, nu)), (NAN, NAN, k, k_std)

    # ------------------------------------------------------------------ one-way travel time
    def add_owtt_range(self, t_ns: int, ident: tuple, usv_position: np.ndarray, usv_cov: np.ndarray,
                       range_m: float, range_std_m: float, now_ns: int, odo, t_oldest_odometry: int) -> FixResult:
        """Range range_m (1-sigma range_std_m: the timing alone) at the signal's arrival time t_ns from the
        USV transducer at usv_position (map, 3x3 usv_cov) to the UUV's transponder."""
        refused = self._admit(("range", *ident), t_ns, now_ns, t_oldest_odometry)
        if refused:
            return FixResult(refused)
        odo = _memoized(odo)
        at = self._place(t_ns, odo)
        R = at.T_pred[:3, :3]
        p = R @ self.lever + at.T_pred[:3, 3]
        d = p - usv_position
        r_geom = float(np.linalg.norm(d))
        u = d / max(r_geom, 1e-6)  # line of sight, USV -> UUV
        H_p = np.hstack([-R @ skew(self.lever), R])
        bias = self._range_bias(t_ns) if self.cfg.owtt_range_bias else None
        b_est, b_var = (0.0, 0.0) if bias is None else (bias.estimate_m, bias.variance_m2)
        scale = self._range_scales.variable_for(self.isam, t_ns, float(p[2])) if self.cfg.owtt_range_scale else None
        if scale is None:
            k, k_std, H = 1.0, 0.0, u @ H_p
        else:
            if not scale.new:
                self._estimate[scale.key] = scale.x  # the latest estimate read: a rebuild starts from it
            k, k_std = scale.at(float(p[2]))
            H = k * (u @ H_p) + r_geom * (scale.x[1] / range_scale.PER_MILLE) * H_p[2]
        S = float(H @ at.S_pose @ H + k**2 * (u @ usv_cov @ u) + range_std_m**2 + b_var + (r_geom * k_std) ** 2)
        d2 = (range_m - k * r_geom - b_est) ** 2 / S
        reported = ((b_est, b_var**0.5) if bias is not None else (NAN, NAN)) + ((k, k_std) if scale else (NAN, NAN))
        if not self._gate("range", d2, self.cfg.owtt_gate_chi2):
            return FixResult("gated", d2, 0, *reported)
        point = L(self.n_ranges)
        v = gtsam.Values()
        v.insert(point, np.asarray(usv_position, dtype=float))
        usv_model = gtsam.noiseModel.Gaussian.Covariance(0.5 * (usv_cov + usv_cov.T) + np.eye(3) * 1e-8)
        range_model = robust(self.cfg.owtt_robust_kernel, self.cfg.owtt_robust_k,
                             gtsam.noiseModel.Isotropic.Sigma(1, max(range_std_m, self.cfg.min_owtt_range_std_m)))
        transponder = gtsam.Pose3(gtsam.Rot3(), self.lever)
        factors = [lambda k: gtsam.PriorFactorPoint3(point, np.asarray(usv_position, dtype=float), usv_model)]
        # New chain variables (a bias's or a scale's): the prior or the link from the previous one, a first guess.
        new = ([(f, scale.key, value) for f, value in scale.new] if scale is not None else []) + (
            list(bias.new) if bias is not None else [])
        for f, key, value in new:
            factors.append(lambda k, f=f: f)
            v.insert(key, value)
        if scale is not None:
            with_bias = None if bias is None else (bias.key, bias.tau_s if self.cfg.owtt_clock_drift else None)
            factors.append(lambda k: range_scale.scaled_range_factor(k, point, scale.key, scale.z_ref, range_m,
                                                                     self.lever, range_model, with_bias))  # fmt: skip
        elif bias is None:
            factors.append(lambda k: gtsam.RangeFactorWithTransform3D(k, point, range_m, range_model, transponder))
        elif self.cfg.owtt_clock_drift:
            factors.append(lambda k: clock_range_factor(k, point, bias.key, range_m, bias.tau_s, self.lever,
                                                        range_model))  # fmt: skip
        else:
            factors.append(lambda k: gtsam.RangeFactorWithTransformBias3D(k, point, bias.key, range_m, range_model,
                                                                          transponder))  # fmt: skip
        key = self._insert(at, odo, gtsam.NonlinearFactorGraph(), v, factors)
        if key is None:
            return FixResult("dropped", d2, 0, *reported)
        self.n_ranges += 1
        if scale is not None:
            self._range_scales.used(scale, t_ns)
        if bias is not None:  # the chain advances only with an update that went in
            if bias.i != self._bias_i:
                self._bias_members, self._bias_epoch_ns = 0, t_ns
            self._bias_members += 1
            self._bias_i, self._bias_t_ns = bias.i, t_ns
        return FixResult("used", d2, key, *reported)

    def _range_bias(self, t_ns: int) -> _Bias:
        """The bias variable a range at t_ns uses: the first with its prior, the current one, or after
        owtt_bias_segment_ranges ranges a new one joined to it by the walk. B(i) a double (the bias); with
        owtt_clock_drift C(i) = [bias at its epoch, rate] (range_clock.py)."""
        c = self.cfg
        drift = c.owtt_clock_drift
        if self._bias_i is None:
            if drift:
                prior = clock_prior(C(0), c.owtt_bias_prior_std_m, c.owtt_bias_rate_prior_std_mps)
                return _Bias(0, C(0), [(prior, C(0), np.zeros(2))], 0.0, c.owtt_bias_prior_std_m**2, 0.0)
            prior = gtsam.PriorFactorDouble(B(0), 0.0, gtsam.noiseModel.Isotropic.Sigma(1, c.owtt_bias_prior_std_m))
            return _Bias(0, B(0), [(prior, B(0), 0.0)], 0.0, c.owtt_bias_prior_std_m**2, 0.0)
        i = self._bias_i
        if drift:
            x = self._estimate[C(i)] = np.asarray(self.isam.calculateEstimateVector(C(i)))
            P = np.asarray(self.isam.marginalCovariance(C(i)))
        else:
            x = np.array([float(self.isam.calculateEstimateDouble(B(i))), 0.0])
            P = np.diag([float(self.isam.marginalCovariance(B(i))[0, 0]), 0.0])
            self._estimate[B(i)] = x[:1]
        tau = (t_ns - self._bias_epoch_ns) * 1e-9  # < 0 for a range older than the epoch (reordered)
        if self._bias_members < c.owtt_bias_segment_ranges:
            return _Bias(i, C(i) if drift else B(i), [], *propagate(x, P, tau), tau)
        if drift:  # C(i+1) starts at this range
            between = clock_between(C(i), C(i + 1), tau, c.owtt_bias_walk, c.owtt_bias_rate_walk)
            b, var = propagate(x, P, tau)
            walk_var = c.owtt_bias_walk**2 * max(tau, 0.0)
            return _Bias(i + 1, C(i + 1), [(between, C(i + 1), np.array([b, x[1]]))], b, var + walk_var, 0.0)
        dt = max(t_ns - self._bias_t_ns, 0) * 1e-9
        walk_var = c.owtt_bias_walk**2 * dt + 1e-12
        walk = gtsam.BetweenFactorDouble(B(i), B(i + 1), 0.0, gtsam.noiseModel.Isotropic.Sigma(1, walk_var**0.5))
        return _Bias(i + 1, B(i + 1), [(walk, B(i + 1), float(x[0]))], float(x[0]), float(P[0, 0]) + walk_var, 0.0)
