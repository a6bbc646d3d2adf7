"""iSAM2 pose graph: USBL fixes at their measured times, late and out of order; gating; robust loop closures."""

from __future__ import annotations

import gtsam
import numpy as np
from gtsam.symbol_shorthand import U, X

from services.uuv_nav.config import GraphConfig, RegistrationConfig
from services.uuv_nav.graph import PoseGraph
from services.uuv_nav.lie import pose, so3_exp

S = 1_000_000_000
LEVER = np.array([-0.2, 0.0, -0.13])


def truth(t_ns: int) -> np.ndarray:
    """Straight run north at 1 m/s with a slow turn, 20 m deep."""
    t = t_ns / S
    yaw = 0.002 * t
    return pose(so3_exp([0, 0, yaw]), [t, 0.05 * t * t * 0.01, 20.0])


def drifting_odometry(bias_per_s=0.005):
    """INS with a known along-track scale error (1 + bias): relative poses and covariance growing with dt."""

    def odo(t1: int, t2: int):
        T = np.linalg.inv(truth(t1)) @ truth(t2)
        T[:3, 3] *= 1 + bias_per_s
        dt = (t2 - t1) / S
        return T, np.diag([1e-8 * dt] * 3 + [2e-3 * dt] * 3)

    return odo


def make_graph(n_keyframes=3, kf_s=60, cfg=None):
    g = PoseGraph(cfg or GraphConfig(), RegistrationConfig(), LEVER)
    odo = drifting_odometry()
    g.initialize(0, truth(0), np.diag([1e-8] * 3 + [1e-4] * 3))
    for k in range(1, n_keyframes):
        g.add_keyframe(k, k * kf_s * S, odo)
    return g, odo


def fix_at(t_ns: int, noise=(0.0, 0.0, 0.0)):
    T = truth(t_ns)
    return T[:3, :3] @ LEVER + T[:3, 3] + np.asarray(noise), np.eye(3) * 0.01


def fixes_every_2_s(g: PoseGraph, odo, fix) -> tuple[float, list]:
    """Feed g a USBL fix every 2 s for 4 minutes, fix(t_ns, rng) -> (z, cov, *add_usbl_fix's optional arguments);
    (the largest keyframe position error afterwards, m, and each fix's FixResult)."""
    rng = np.random.default_rng(5)
    results = []
    for t_s in np.arange(2.0, 240.0, 2.0):
        t = int(t_s * S)
        z, cov, *extra = fix(t, rng)
        results.append(g.add_usbl_fix(t, int(t_s), z, cov, t + S, odo, 0, *extra))
    err = max(np.linalg.norm(g.pose(k)[:3, 3] - truth(t)[:3, 3]) for t, k in zip(g.times, g.keys, strict=True))
    return err, results


def n_ins_edges(g: PoseGraph) -> int:
    return len(g.edge_index)


def test_late_fix_splits_the_edge_at_its_measured_time():
    g, odo = make_graph(3)  # X0 @0, X1 @60, X2 @120
    z, cov = fix_at(90 * S)
    before = np.linalg.norm(g.pose(X(2))[:3, 3] - truth(120 * S)[:3, 3])
    r = g.add_usbl_fix(90 * S, 1, z, cov, now_ns=125 * S, odo=odo, t_oldest_odometry=0)
    assert r.status == "used" and r.node == U(0)
    assert g.times == [0, 60 * S, 90 * S, 120 * S]
    assert g.keys == [X(0), X(1), U(0), X(2)]
    assert (X(1), X(2)) not in g.edge_index and (X(1), U(0)) in g.edge_index and (U(0), X(2)) in g.edge_index
    assert n_ins_edges(g) == len(g.keys) - 1
    # The node sits where the fix says (transponder lever arm applied), and the later keyframe moved too.
    T_u = g.pose(U(0))
    assert np.linalg.norm(T_u[:3, :3] @ LEVER + T_u[:3, 3] - z) < 0.15
    after = np.linalg.norm(g.pose(X(2))[:3, 3] - truth(120 * S)[:3, 3])
    assert after < 0.5 * before


def test_out_of_order_fixes_land_in_time_order():
    g, odo = make_graph(3)
    for t_s, pid in [(100, 7), (95, 6), (61, 5), (119, 8)]:
        z, cov = fix_at(t_s * S)
        assert g.add_usbl_fix(t_s * S, pid, z, cov, now_ns=121 * S, odo=odo, t_oldest_odometry=0).status == "used"
    assert g.times == sorted(g.times)
    assert [t // S for t in g.times] == [0, 60, 61, 95, 100, 119, 120]
    assert n_ins_edges(g) == len(g.keys) - 1
    for t, k in zip(g.times, g.keys, strict=True):  # every node's estimate is near the truth at ITS time
        assert np.linalg.norm(g.pose(k)[:3, 3] - truth(t)[:3, 3]) < 0.3


def test_fix_in_the_open_interval_appends_a_node_and_next_keyframe_chains_from_it():
    g, odo = make_graph(2)  # X0 @0, X1 @60
    z, cov = fix_at(75 * S)
    assert g.add_usbl_fix(75 * S, 1, z, cov, now_ns=76 * S, odo=odo, t_oldest_odometry=0).status == "used"
    g.add_keyframe(2, 120 * S, odo)
    assert g.keys == [X(0), X(1), U(0), X(2)] and (U(0), X(2)) in g.edge_index


def test_duplicates_ignored_and_outliers_gated_and_counted():
    g, odo = make_graph(3)
    z, cov = fix_at(90 * S)
    assert g.add_usbl_fix(90 * S, 3, z, cov, 125 * S, odo, 0).status == "used"
    assert g.add_usbl_fix(90 * S, 3, z, cov, 126 * S, odo, 0).status == "duplicate"
    z_bad, _ = fix_at(100 * S, noise=np.array([40.0, -30.0, 0.0]))
    r = g.add_usbl_fix(100 * S, 4, z_bad, cov, 126 * S, odo, 0)
    assert r.status == "gated" and r.mahalanobis > g.cfg.usbl_gate_chi2
    assert len(g.keys) == 4  # no node for the outlier
    assert g.add_usbl_fix(1 * S, 9, *fix_at(1 * S), 500 * S, odo, 0).status == "too_old"


def test_gate_reopens_after_consecutive_rejections():
    g, odo = make_graph(3, cfg=GraphConfig(usbl_gate_reopen=3))
    offset = np.array([25.0, 0.0, 0.0])  # e.g. the graph is wrong, the fixes agree with each other
    statuses = [g.add_usbl_fix(t * S, t, fix_at(t * S, offset)[0], np.eye(3) * 0.01, 125 * S, odo, 0).status
                for t in (100, 105, 110, 115)]
    assert statuses[:2] == ["gated", "gated"] and statuses[2] == "used"


def test_false_loop_closure_is_down_weighted_by_the_robust_kernel():
    def run(kernel: str) -> float:
        g, odo = make_graph(6, cfg=GraphConfig())
        g.reg_cfg = RegistrationConfig(robust_kernel=kernel)
        for t in (30, 90, 150, 210, 270):  # a few good fixes anchor the chain
            g.add_usbl_fix(t * S, t, *fix_at(t * S), 300 * S, odo, 0)
        wrong = np.linalg.inv(truth(60 * S)) @ truth(240 * S) @ pose(so3_exp([0, 0, 0.3]), [15.0, 10.0, 0.0])
        g.add_loop_closure(1, 4, wrong, np.diag([1e4] * 3 + [1e2] * 3))
        return max(np.linalg.norm(g.pose(X(k))[:3, 3] - truth(k * 60 * S)[:3, 3]) for k in range(6))

    robust, plain = run("cauchy"), run("none")
    assert robust < 0.5 < plain


def test_isam_values_are_poses():
    g, _ = make_graph(2)
    assert isinstance(g.estimate.atPose3(X(1)), gtsam.Pose3)


def test_transponder_factor_is_the_lever_arm_model():
    """Error R r + t - z and Jacobian [-R [r]x, R] (rotation first), checked by finite differences."""
    from services.uuv_nav.acoustic_factors import transponder_factor

    z = np.array([10.0, -4.0, 21.0])
    model = gtsam.noiseModel.Isotropic.Sigma(3, 1.0)
    f = transponder_factor(X(0), z, LEVER, model)
    T = pose(so3_exp([0.1, -0.2, 0.7]), [9.0, -3.5, 20.4])

    def error(T_):
        v = gtsam.Values()
        v.insert(X(0), gtsam.Pose3(T_))
        return f.unwhitenedError(v)

    assert np.allclose(error(T), T[:3, :3] @ LEVER + T[:3, 3] - z, atol=1e-12)
    v = gtsam.Values()
    v.insert(X(0), gtsam.Pose3(T))
    A, _ = f.linearize(v).jacobian()
    eps, numeric = 1e-6, np.zeros((3, 6))
    for i in range(6):
        d = np.zeros(6)
        d[i] = eps
        T_plus = gtsam.Pose3(T).retract(d).matrix()
        numeric[:, i] = (error(T_plus) - error(T)) / eps
    assert np.allclose(A, numeric, atol=1e-5)


def test_depth_factor_holds_map_z_and_leaves_xy_free():
    """Odometry whose z drifts 5 cm/s: relative edges alone carry the drift; unary depth factors at the
    keyframes (map z only) remove it without pulling x or y."""

    def sinking_odometry(t1: int, t2: int):
        T = np.linalg.inv(truth(t1)) @ truth(t2)
        T[:3, 3] += T[:3, :3].T @ np.array([0.0, 0.0, 0.05 * (t2 - t1) / S])  # map-z drift
        dt = (t2 - t1) / S
        return T, np.diag([1e-8 * dt] * 3 + [1e-3 * dt] * 3)

    graphs = {}
    for on in (False, True):
        g = PoseGraph(GraphConfig(depth_factor=on), RegistrationConfig(), LEVER)
        g.initialize(0, truth(0), np.diag([1e-8] * 3 + [1e-4] * 3))
        for k in range(1, 4):
            g.add_keyframe(k, k * 60 * S, sinking_odometry, depth=(float(truth(k * 60 * S)[2, 3]), 0.05))
        graphs[on] = g
    err = {on: g.pose(X(3))[:3, 3] - truth(180 * S)[:3, 3] for on, g in graphs.items()}
    assert abs(err[False][2]) > 8.0  # 9 m of accumulated z drift without the factor
    assert abs(err[True][2]) < 0.2  # the 0.05 m factor against 0.24 m edges that pull 3 m each
    np.testing.assert_allclose(err[True][:2], err[False][:2], atol=0.05)  # x, y untouched


def _sqrt_info(diag_and_upper: list[list[float]]) -> np.ndarray:
    R = np.array(diag_and_upper, dtype=float)
    return R.T @ R


# Upper-triangular square-root information of the first INS edges of a real run (paper-high
# on the r0c0 seafloor): the dive without bottom lock (translation std ~120 m and ~14 m), then
# a DVL-aided leg (1-2 cm) with strong rotation-translation coupling.
DIVE_EDGES = [
    ([[7793.5, 0.2965, 1.803, -7.8e-07, -9.5e-07, 0.01094], [0, 7795.6, -0.2203, -6.5e-06, -8.2e-06, 0.09111],
      [0, 0, 1216.2, -5.1e-08, -5.0e-07, 1.3e-06], [0, 0, 0, 0.008416, 2.0e-05, -0.2222],
      [0, 0, 0, 0, 0.008421, -0.2811], [0, 0, 0, 0, 0, 5.108]], (40.77, 40.98, 10.49), 0.9097),
    ([[8606.6, -0.7797, 1.150, 3.8e-06, 3.4e-06, -0.03834], [0, 8610.3, -1.694, -3.6e-05, -3.7e-06, 0.3259],
      [0, 0, 1318.8, -6.7e-06, -1.1e-04, 3.3e-04], [0, 0, 0, 0.06955, 2.2e-06, -0.1985],
      [0, 0, 0, 0, 0.06954, -0.02263], [0, 0, 0, 0, 0, 11.74]], (41.30, -38.16, 11.86), -0.9144),
    ([[8612.3, -3.895, -81.95, 1.7e-04, 2.656, -0.1806], [0, 8782.2, -3.027, -2.618, -8.7e-05, 15.58],
      [0, 0, 2640.2, 0.8708, -62.45, -0.01081], [0, 0, 0, 76.71, 0.7708, 1.516],
      [0, 0, 0, 0, 39.60, -0.01184], [0, 0, 0, 0, 0, 78.32]], (60.05, 0.426, 11.97), -0.00414),
]


def test_ill_conditioned_dive_edges_stay_solvable():
    """Edges whose information spans ~1e8 (no bottom lock, then DVL-aided): iSAM2 with Cholesky
    raised IndeterminateSystem on them in a real run; the default (QR) solves and keeps the chain.
    (With Cholesky the graph now survives the failure but drops that keyframe: its pose is then
    not in the graph, NotInGraph, a RuntimeError; tests/test_nav_graph_recovery.py covers that.)"""
    S0 = np.diag([1.7e-4**2] * 2 + [2.3e-4**2] + [0.047**2] * 2 + [0.2**2])
    results = {}
    for factorization in ("CHOLESKY", "QR"):
        g = PoseGraph(GraphConfig(factorization=factorization), RegistrationConfig(), np.zeros(3))
        g.initialize(0, pose(np.eye(3), [0.0, 0.0, 0.04]), S0)
        try:
            for k, (R, t, yaw) in enumerate(DIVE_EDGES, start=1):
                T_rel = pose(so3_exp([0.0, 0.0, yaw]), t)
                S_rel = np.linalg.inv(_sqrt_info(R))
                g.add_keyframe(k, k * 60 * S, lambda t1, t2, T=T_rel, Sr=S_rel: (T, Sr))
            results[factorization] = g.pose(X(3))
        except RuntimeError as e:
            results[factorization] = e
    qr = results["QR"]
    assert isinstance(qr, np.ndarray) and np.all(np.isfinite(qr))
    expected = np.eye(4)
    for _, t, yaw in DIVE_EDGES:
        expected = expected @ pose(so3_exp([0.0, 0.0, yaw]), t)
    assert np.linalg.norm(qr[:3, 3] - expected[:3, 3] - [0.0, 0.0, 0.04]) < 0.5  # the chain, nothing else pulls
