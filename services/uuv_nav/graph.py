"""GTSAM iSAM2 pose graph over keyframes X(k) and USBL / range nodes U(m) (paper Fig. 2).

Nodes form one time-ordered chain joined by INS between-factors whose covariance is the
EKF's covariance growth between the two times (PoseHistory.relative).  A USBL fix is
applied at the time it was measured: if that time falls between two nodes, the INS
edge joining them is removed and replaced by two edges through a new node U(m) at the
fix time (late and out-of-order fixes included); a fix within usbl_node_merge_s of a
node attaches to it.  USBL factors constrain the *transponder* position
R * r_transponder + t (a lever-arm factor, gtsam.GPSFactorArm), with the fix's own 3x3 covariance;
a one-way travel time range is placed the same way, at its arrival time, against the USV's
transducer position L(j) (acoustic_factors.py).
Loop closures are robust (Cauchy/Huber) between-factors.  Each keyframe also gets a unary
depth factor (map z only, from the EKF's depth-sensor-aided estimate): the depth sensor is an
absolute measurement, which relative INS edges alone would turn into a random walk.
With an AHRS offset prior at X(0), each keyframe also gets the AHRS yaw it measured through the
AHRS yaw-offset variable A(0) = [offset at X(0), drift rate] (heading_factor.py): the graph then
smooths the heading with the drift rate learnt over the whole mission.
With graph.usbl_range_scale / owtt_range_scale the USBL's and the OWTT ranges' sound-speed errors are
chains S(i) / R(i) = [scale error at a depth, gradient with depth] (range_scale.py); with
graph.usbl_mounting_error the USBL transceiver's mounting error is a chain M(j) (usbl_mounting.py).
Pose3 noise is ordered rotation (rad) first, then translation (m).

A failed iSAM2 update is survived: the graph is rebuilt from the factors kept and the update
retried once with weak priors, else dropped (graph_recovery.py).
"""

from __future__ import annotations

import bisect
import time
from collections import Counter, deque
from collections.abc import Callable

import gtsam
import numpy as np
from gtsam.symbol_shorthand import A, R, X

from . import range_scale, usbl_mounting
from .acoustic_factors import AcousticFactors
from .config import GraphConfig, RegistrationConfig
from .graph_recovery import GTSAM_ERRORS, as_array, rebuild, with_weak_priors
from .graph_recovery import pose3 as _pose3
from .heading_factor import ahrs_heading_factor, offset_between, offset_prior
from .lie import adjoint, inv

Odometry = Callable[[int, int], tuple[np.ndarray, np.ndarray]]  # (t1, t2) -> (T_12, Sigma_12)


def _mat(p: gtsam.Pose3) -> np.ndarray:
    return p.matrix()


class NotInGraph(KeyError, RuntimeError):
    """A variable the graph does not hold (never added, or its update was dropped after a GTSAM failure)."""


class PoseGraph(AcousticFactors):
    def __init__(self, cfg: GraphConfig, reg_cfg: RegistrationConfig, transponder_lever: np.ndarray):
        self.cfg = cfg
        self.reg_cfg = reg_cfg
        self.lever = np.asarray(transponder_lever, dtype=float)
        p = gtsam.ISAM2Params()
        p.setRelinearizeThreshold(cfg.relinearize_threshold)
        p.relinearizeSkip = cfg.relinearize_skip
        p.enablePartialRelinearizationCheck = cfg.partial_relinearization_check
        p.setFactorization(cfg.factorization)
        self._isam_params = p
        self.isam = gtsam.ISAM2(p)
        # What a rebuild needs: the factors in the graph (iSAM index -> factor; shared with iSAM, so only
        # references) and each variable's latest estimate read (Pose3 as 4x4, A as a 2-vector).
        self._factors: dict[int, gtsam.NonlinearFactor] = {}
        self._estimate: dict[int, np.ndarray] = {}
        self.counters: Counter[str] = Counter()  # graph_update_failed, graph_rebuilt, graph_retry_used, graph_factors_dropped
        self.failures: list[str] = []  # the first failures' reasons (bounded), for the shell to log
        self.times: list[int] = []  # node times, sorted
        self.keys: list[int] = []
        self.edge_index: dict[tuple[int, int], int] = {}  # INS edge (key_a, key_b) -> factor index
        self._pose_cache: dict[int, np.ndarray] = {}
        self._marginal_cache: dict[int, np.ndarray] = {}
        self.n_usbl_nodes = 0
        self.n_loops = 0
        self.n_usbl = 0
        self.n_ranges = 0  # one-way travel time ranges in the graph (each with its USV position L(j))
        self._seen: deque[tuple] = deque()  # the last SEEN_FIXES fix / range ids, oldest first
        self._seen_set: set[tuple] = set()  # the same ids, for O(1) duplicate checks
        self._consecutive_gated = {"usbl": 0, "range": 0}
        # The OWTT range-bias chain (acoustic_factors.py): the current B(i) or C(i) (None: none yet), the times
        # of its first and last range and how many ranges it has.
        self._bias_i: int | None = None
        self._bias_epoch_ns = 0
        self._bias_t_ns = 0
        self._bias_members = 0
        # The USBL range-scale chain S(i) (range_scale.py), with graph.usbl_range_scale.
        # and the OWTT range-scale chain R(i), with graph.owtt_range_scale.
        scale_model = (cfg.usbl_range_scale_prior_std, cfg.usbl_range_scale_gradient_prior_std,
                       cfg.usbl_range_scale_walk, cfg.usbl_range_scale_gradient_walk, cfg.usbl_range_scale_segment_fixes)
        self._scales = range_scale.ScaleChain(*scale_model)
        self._range_scales = range_scale.ScaleChain(*scale_model, symbol=R)
        # The USBL mounting-error chain M(j) (usbl_mounting.py), with graph.usbl_mounting_error.
        self._mountings = usbl_mounting.MountingChain(cfg.usbl_mounting_prior_std_rad, cfg.usbl_mounting_walk,
                                                      cfg.usbl_mounting_segment_fixes)
        self.last_update_ms = 0.0
        # The AHRS offset chain (heading_factor.py): the current variable A(j), its epoch (ns; None: no heading
        # factors) and how many keyframes it already has.
        self._offset_j = 0
        self._offset_t0: int | None = None
        self._offset_members = 0

    # ------------------------------------------------------------------ noise models
    def _ins_model(self, S: np.ndarray):
        c = self.cfg
        if c.ins_information == "constant":
            return gtsam.noiseModel.Diagonal.Precisions(np.array([c.ins_info_rotation] * 3 + [c.ins_info_translation] * 3))
        floor = np.array([c.min_ins_rotation_std_rad**2] * 3 + [c.min_ins_translation_std_m**2] * 3)
        return gtsam.noiseModel.Gaussian.Covariance(0.5 * (S + S.T) + np.diag(floor))

    def _loop_model(self, info: np.ndarray):
        base = gtsam.noiseModel.Gaussian.Information(0.5 * (info + info.T))
        k = self.reg_cfg.robust_k
        if self.reg_cfg.robust_kernel == "cauchy":
            return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Cauchy.Create(k), base)
        if self.reg_cfg.robust_kernel == "huber":
            return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(k), base)
        return base

    def _usbl_model(self, cov: np.ndarray):
        if self.cfg.usbl_information == "constant":
            return gtsam.noiseModel.Isotropic.Precision(3, self.cfg.usbl_info_translation)
        return gtsam.noiseModel.Gaussian.Covariance(0.5 * (cov + cov.T) + np.eye(3) * 1e-8)

    # ------------------------------------------------------------------ updates
    def _update(self, g: gtsam.NonlinearFactorGraph, v: gtsam.Values, remove: list[int] = (),
                extra: int = 0) -> list[int] | None:
        """iSAM2 update; the new factors' indices (in g's order), or None if GTSAM failed even on the retry
        (the update is then dropped and the graph is as before it).  remove: factor indices before the call."""
        t0 = time.perf_counter()
        try:
            idx = self._apply(g, v, list(remove), extra)
        except GTSAM_ERRORS as e:
            self._note_failure(e, g, v)
            remap = self._rebuild()
            try:
                idx = self._apply(with_weak_priors(g, v), v, [remap[i] for i in remove], extra)[: g.size()]
                self.counters["graph_retry_used"] += 1
            except GTSAM_ERRORS as e2:
                self._note_failure(e2, g, v, retry=True)
                self.counters["graph_factors_dropped"] += g.size()
                self._rebuild()
                idx = None
        self._pose_cache.clear()  # estimates are computed per key on demand (the full set is O(n))
        self._marginal_cache.clear()
        self.last_update_ms = (time.perf_counter() - t0) * 1e3
        return idx

    def _apply(self, g: gtsam.NonlinearFactorGraph, v: gtsam.Values, remove: list[int], extra: int) -> list[int]:
        """One iSAM2 update, then the bookkeeping a rebuild needs (O(factors in the update))."""
        idx = list(self.isam.update(g, v, remove).getNewFactorsIndices())
        for _ in range(extra):
            self.isam.update()
        # iSAM2 back-substitutes lazily, at the first estimate query: a NaN or indeterminate system (QR does
        # not check while eliminating) raises there, so query now, while the update can still be undone.
        # Every update is followed by a query anyway: this only moves that work (estimates are unchanged).
        self.isam.calculateEstimatePose3(X(0))
        for i in remove:
            del self._factors[i]
        for j, i in enumerate(idx):
            self._factors[i] = g.at(j)
        for key in v.keys():
            self._estimate[key] = as_array(v, key)
        return idx

    def _note_failure(self, e: Exception, g: gtsam.NonlinearFactorGraph, v: gtsam.Values, retry: bool = False) -> None:
        self.counters["graph_update_failed"] += 1
        if len(self.failures) < 8:
            keys = ", ".join(str(gtsam.Symbol(k)).strip() for k in v.keys()) or "none"
            what = "retry with weak priors failed, update dropped" if retry else "rebuilding iSAM2 and retrying"
            self.failures.append(f"iSAM2 update ({g.size()} factors, new variables {keys}) raised "
                                 f"{type(e).__name__}: {' '.join(str(e).split())[:300]}; {what}")

    def _rebuild(self) -> dict[int, int]:
        """Fresh iSAM2 from the kept factors (graph_recovery.rebuild); old -> new factor index, edge_index remapped."""
        self.isam, remap, best = rebuild(self._factors, self._estimate, self._isam_params, self.cfg.factorization)
        self._factors = {remap[i]: f for i, f in self._factors.items()}
        self.edge_index = {e: remap[i] for e, i in self.edge_index.items()}
        for key in self._estimate:
            self._estimate[key] = as_array(best, key)
        self._pose_cache.clear()
        self._marginal_cache.clear()
        self.counters["graph_rebuilt"] += 1
        return remap

    def initialize(self, t_ns: int, T0: np.ndarray, S0: np.ndarray,
                   ahrs_offset: tuple[float, float, float, float] | None = None) -> int:
        """Prior on X(0); ahrs_offset = (b0 rad, d rad/s, their 1-sigmas): the EKF's AHRS yaw offset at t_ns,
        which becomes the variable A(0) of the keyframes' AHRS heading factors (heading_factor.py)."""
        g = gtsam.NonlinearFactorGraph()
        floor = np.diag([1e-10] * 3 + [1e-6] * 3)
        g.add(gtsam.PriorFactorPose3(X(0), _pose3(T0), gtsam.noiseModel.Gaussian.Covariance(S0 + floor)))
        v = gtsam.Values()
        v.insert(X(0), _pose3(T0))
        self._offset_t0 = None
        if ahrs_offset is not None and self.cfg.ahrs_heading_factor:
            b0, d, b0_std, d_std = ahrs_offset
            g.add(offset_prior(A(0), b0, d, b0_std, d_std))
            v.insert(A(0), np.array([b0, d]))
            self._offset_j, self._offset_t0, self._offset_members = 0, t_ns, 0
        if self._update(g, v) is None:
            raise ValueError("pose graph: the prior on X(0) cannot be solved: " + self.failures[-1])
        self.times, self.keys = [t_ns], [X(0)]
        return X(0)

    def _insert_node(self, i: int, t_ns: int, key: int) -> None:
        self.times.insert(i, t_ns)
        self.keys.insert(i, key)

    def _chain(self, g: gtsam.NonlinearFactorGraph, edges: list, ka: int, kb: int, ta: int, tb: int, odo: Odometry):
        T, S = odo(ta, tb)
        g.add(gtsam.BetweenFactorPose3(ka, kb, _pose3(T), self._ins_model(S)))
        edges.append((ka, kb))
        return T

    def _commit_edges(self, edges: list, indices: list[int], offset: int = 0) -> None:
        for e, i in zip(edges, indices[offset : offset + len(edges)], strict=True):
            self.edge_index[e] = i

    def add_keyframe(self, k: int, t_ns: int, odo: Odometry, depth: tuple[float, float] | None = None,
                     ahrs_yaw: tuple[float, float] | None = None) -> bool:
        """X(k) after the latest node, joined by the INS motion since it; depth = (map z, 1-sigma) of the
        body origin from the EKF: a unary factor on z alone (x, y free); ahrs_yaw = (AHRS body yaw, 1-sigma)
        measured at t_ns: a heading factor through the AHRS offset A(0).  False: GTSAM could not take it
        (dropped; X(k) is not in the graph)."""
        g, v, edges = gtsam.NonlinearFactorGraph(), gtsam.Values(), []
        ka, ta = self.keys[-1], self.times[-1]
        T = self._chain(g, edges, ka, X(k), ta, t_ns, odo)
        if depth is not None and self.cfg.depth_factor:
            z_m, std_m = depth
            only_z = gtsam.noiseModel.Diagonal.Precisions(np.array([0.0, 0.0, 1.0 / max(std_m, self.cfg.min_depth_std_m) ** 2]))
            g.add(gtsam.GPSFactor(X(k), gtsam.Point3(0.0, 0.0, z_m), only_z))
        offset = None
        if self._offset_t0 is not None and ahrs_yaw is not None:
            offset = self._offset_for(g, v, t_ns)
            j, t0, a = offset
            yaw_meas, std = ahrs_yaw
            tau = (t_ns - t0) * 1e-9
            g.add(ahrs_heading_factor(X(k), A(j), yaw_meas, tau, float(a[0] + a[1] * tau),
                                      max(std, self.cfg.min_ahrs_heading_std_rad)))
        v.insert(X(k), _pose3(self.pose(ka) @ T))
        idx = self._update(g, v)
        if idx is None:
            return False
        self._commit_edges(edges, idx)
        self.times.append(t_ns)
        self.keys.append(X(k))
        if offset is not None:  # the chain advances only with an update that went in
            j, t0, _ = offset
            self._offset_members = 1 if j != self._offset_j else self._offset_members + 1
            self._offset_j, self._offset_t0 = j, t0
        return True

    def _offset_for(self, g: gtsam.NonlinearFactorGraph, v: gtsam.Values, t_ns: int) -> tuple[int, int, np.ndarray]:
        """(j, epoch, estimate) of the offset variable a keyframe at t_ns uses: the current A(j), or once it has
        ahrs_offset_segment_keyframes keyframes a new A(j+1) at t_ns (its drift-model factor and first guess
        are added to g, v)."""
        j, t0 = self._offset_j, self._offset_t0
        a = self._estimate[A(j)] = np.asarray(self.isam.calculateEstimateVector(A(j)))
        if self._offset_members < self.cfg.ahrs_offset_segment_keyframes:
            return j, t0, a
        dt = (t_ns - t0) * 1e-9
        g.add(offset_between(A(j), A(j + 1), dt, self.cfg.ahrs_drift_rate_walk))
        b = np.array([a[0] + a[1] * dt, a[1]])
        v.insert(A(j + 1), b)
        return j + 1, t_ns, b

    def add_loop_closure(self, k_target: int, k_source: int, T_meas: np.ndarray, info: np.ndarray) -> bool:
        """False: GTSAM could not take it (dropped)."""
        g = gtsam.NonlinearFactorGraph()
        g.add(gtsam.BetweenFactorPose3(X(k_target), X(k_source), _pose3(T_meas), self._loop_model(info)))
        if self._update(g, gtsam.Values(), extra=self.cfg.extra_update_iterations) is None:
            return False
        self.n_loops += 1
        return True

    # ------------------------------------------------------------------ queries
    @property
    def estimate(self) -> gtsam.Values:
        return self.isam.calculateEstimate()

    def pose(self, key: int) -> np.ndarray:
        T = self._pose_cache.get(key)
        if T is None:
            self._require(key)
            T = self._pose_cache[key] = self._estimate[key] = _mat(self.isam.calculateEstimatePose3(key))
        return T

    def marginal(self, key: int) -> np.ndarray:
        S = self._marginal_cache.get(key)
        if S is None:
            self._require(key)
            S = self._marginal_cache[key] = np.asarray(self.isam.marginalCovariance(key))
        return S

    def _require(self, key: int) -> None:
        if not self.isam.valueExists(key):
            raise NotInGraph(f"{str(gtsam.Symbol(key)).strip()} is not in the pose graph")

    def relative_covariance(self, ka: int, kb: int) -> np.ndarray:
        """Covariance of T_a^-1 T_b ([rot, trans], right perturbation) from the joint marginal."""
        jm = self.isam.jointMarginalCovariance([ka, kb])
        Saa, Sab, Sbb = jm.at(ka, ka), jm.at(ka, kb), jm.at(kb, kb)
        Ad = adjoint(inv(inv(self.pose(ka)) @ self.pose(kb)))
        J = np.hstack([-Ad, np.eye(6)])
        S = np.block([[Saa, Sab], [Sab.T, Sbb]])
        return J @ S @ J.T

    def latest(self) -> tuple[int, int]:
        return self.times[-1], self.keys[-1]

    def node_before(self, t_ns: int) -> tuple[int, int]:
        i = max(0, bisect.bisect_right(self.times, t_ns) - 1)
        return self.times[i], self.keys[i]

    def keyframe_keys(self) -> list[tuple[int, int]]:
        return [(t, k) for t, k in zip(self.times, self.keys, strict=True) if gtsam.Symbol(k).chr() == ord("x")]
