"""One-way travel time ranges in the pose graph: placed at their arrival times, against a USV transducer
position variable L(j) with its own covariance; they remove the INS drift that ranges from a moving
beacon can observe; gated, deduplicated, and survived through a rebuild."""

from __future__ import annotations

import numpy as np
from gtsam.symbol_shorthand import L, U, X

from services.uuv_nav.config import GraphConfig
from tests.test_nav_graph import LEVER, S, make_graph, truth

C = 1500.0


def usv_at(t_ns: int) -> np.ndarray:
    """The USV circles the survey 60 m from its start, at the surface (transducer 0.6 m down)."""
    a = 2 * np.pi * t_ns / S / 120.0
    return np.array([60.0 + 60.0 * np.cos(a), 60.0 * np.sin(a), 0.6])


def true_range(t_ns: int) -> float:
    T = truth(t_ns)
    return float(np.linalg.norm(T[:3, :3] @ LEVER + T[:3, 3] - usv_at(t_ns)))


def add_ranges(g, odo, times_s, noise_m=0.0, rng=None, usv_std_m=0.05):
    results = []
    for t_s in times_s:
        t = int(t_s * S)
        r = true_range(t) + (rng.normal(0, noise_m) if rng is not None else 0.0)
        results.append(g.add_owtt_range(t, (t,), usv_at(t), np.eye(3) * usv_std_m**2, r, max(noise_m, 0.01),
                                        now_ns=t + S, odo=odo, t_oldest_odometry=0))  # fmt: skip
    return results


def test_ranges_from_a_moving_beacon_remove_the_ins_drift():
    g, odo = make_graph(5)  # X0..X4 every 60 s; the INS overestimates distance by 0.5 %
    before = np.linalg.norm(g.pose(X(4))[:3, 3] - truth(240 * S)[:3, 3])
    rng = np.random.default_rng(2)
    results = add_ranges(g, odo, np.arange(5.0, 240.0, 5.0), noise_m=0.2, rng=rng)
    assert [r.status for r in results].count("used") == len(results)
    after = np.linalg.norm(g.pose(X(4))[:3, 3] - truth(240 * S)[:3, 3])
    assert before > 1.0 and after < 0.3 * before
    assert g.n_ranges == len(results) and g.times == sorted(g.times)
    assert len(g.edge_index) == len(g.keys) - 1  # one chain
    # the range nodes sit at their arrival times, and each USV position variable stays near its prior
    k = g.keys.index(U(0))
    assert g.times[k] == 5 * S
    assert np.linalg.norm(g.isam.calculateEstimatePoint3(L(3)) - usv_at(20 * S)) < 0.1


def test_a_wrong_range_is_gated_and_a_repeated_one_is_a_duplicate():
    g, odo = make_graph(3)
    add_ranges(g, odo, [30.0, 40.0])
    t = 50 * S
    bad = g.add_owtt_range(t, (t,), usv_at(t), np.eye(3) * 0.0025, true_range(t) + 25.0, 0.1, t + S, odo, 0)
    assert bad.status == "gated" and bad.mahalanobis > GraphConfig().owtt_gate_chi2
    again = g.add_owtt_range(40 * S, (40 * S,), usv_at(40 * S), np.eye(3) * 0.0025, true_range(40 * S), 0.1,
                             41 * S, odo, 0)  # fmt: skip
    assert again.status == "duplicate" and g.n_ranges == 2


def test_ranges_and_their_usv_variables_survive_a_rebuild():
    g, odo = make_graph(3)
    add_ranges(g, odo, [20.0, 70.0, 100.0])
    estimate = {k: g.pose(k).copy() for k in g.keys}
    g._rebuild()  # what a failed update triggers: every factor re-enters a fresh iSAM2
    for k in g.keys:  # the rebuild converges in batch what iSAM2 had nearly converged
        assert np.abs(g.pose(k) - estimate[k]).max() < 1e-3
    assert np.linalg.norm(g.isam.calculateEstimatePoint3(L(2)) - usv_at(100 * S)) < 0.1


def test_a_clock_offset_is_estimated_as_a_range_bias_chain():
    """Ranges all 0.6 m long (a 0.4 ms clock offset): with owtt_range_bias the graph learns the bias through
    its chain of B(i) and keeps the trajectory; without, the same ranges pull it off."""
    from gtsam.symbol_shorthand import B

    def run(bias_on):
        cfg = GraphConfig(owtt_range_bias=bias_on, owtt_bias_segment_ranges=10)
        g, odo = make_graph(5, cfg=cfg)
        rng = np.random.default_rng(4)
        statuses = []
        for t_s in np.arange(5.0, 240.0, 5.0):
            t = int(t_s * S)
            r = true_range(t) + 0.6 + rng.normal(0, 0.1)
            statuses.append(g.add_owtt_range(t, (t,), usv_at(t), np.eye(3) * 0.0025, r, 0.1, t + S, odo, 0).status)
        err = max(np.linalg.norm(g.pose(k)[:3, 3] - truth(t)[:3, 3]) for t, k in zip(g.times, g.keys, strict=True))
        return g, err, statuses

    g, err_with, statuses = run(True)
    _, err_without, statuses_without = run(False)
    assert set(statuses) == {"used"} and "gated" in statuses_without  # unmodelled, the bias is 6 sigma
    last = g._bias_i
    assert last == 4  # 47 ranges, 10 per variable: B(0) .. B(4), one chain
    assert abs(g.isam.calculateEstimateDouble(B(last)) - 0.6) < 0.1
    assert err_with < 0.5 * err_without, (err_with, err_without)
    estimate = g.pose(g.keys[-1]).copy()
    g._rebuild()  # B(i) survives a rebuild (a double variable)
    assert np.abs(g.pose(g.keys[-1]) - estimate).max() < 1e-3
    assert abs(g.isam.calculateEstimateDouble(B(last)) - 0.6) < 0.1


def circling_usv(t_ns: int) -> np.ndarray:
    """The USV circles the UUV's true position at 150 m once a minute: the line of sight turns through every
    direction, so a bias common to all ranges is told apart from a horizontal position error, and nearly
    horizontally, so a depth error (no depth sensor in these graphs) hardly mimics one."""
    a = 2 * np.pi * t_ns / S / 60.0
    return truth(t_ns)[:3, 3] * np.array([1.0, 1.0, 0.0]) + np.array([150.0 * np.cos(a), 150.0 * np.sin(a), 0.6])


def test_a_drifting_clock_is_estimated_as_a_bias_and_its_rate():
    """The clocks drift 2.7 ppm (4 mm/s of range, from 0.2 m at 0 s to 1.16 m at 240 s): the C(i) = [bias, rate]
    chain follows it and keeps the trajectory; the bias-only chain B(i) (its 1 mm/sqrt(s) walk) cannot."""
    from gtsam.symbol_shorthand import C as Clock

    def run(drift_on):
        cfg = GraphConfig(owtt_range_bias=True, owtt_clock_drift=drift_on, owtt_bias_segment_ranges=10)
        g, odo = make_graph(5, cfg=cfg)
        rng = np.random.default_rng(4)
        statuses = []
        for t_s in np.arange(5.0, 240.0, 5.0):
            t = int(t_s * S)
            T = truth(t)
            r = np.linalg.norm(T[:3, :3] @ LEVER + T[:3, 3] - circling_usv(t)) + 0.2 + 0.004 * t_s + rng.normal(0, 0.1)
            statuses.append(g.add_owtt_range(t, (t,), circling_usv(t), np.eye(3) * 0.0025, r, 0.1, t + S, odo,
                                             0).status)  # fmt: skip
        err = max(np.linalg.norm(g.pose(k)[:3, 3] - truth(t)[:3, 3]) for t, k in zip(g.times, g.keys, strict=True))
        return g, err, statuses

    g, err_drift, statuses = run(True)
    _, err_bias_only, _ = run(False)
    assert set(statuses) == {"used"}
    last = g._bias_i
    assert last == 4  # C(0) .. C(4), one chain
    bias, rate = g.isam.calculateEstimateVector(Clock(last))
    epoch_s = g._bias_epoch_ns / S  # C(4) starts at its first range
    assert abs(bias - (0.2 + 0.004 * epoch_s)) < 0.1 and abs(rate - 0.004) < 1e-3, (bias, rate)
    assert err_drift < 0.6 * err_bias_only, (err_drift, err_bias_only)
    estimate = g.pose(g.keys[-1]).copy()
    g._rebuild()  # C(i) survives a rebuild (a 2-vector)
    assert np.abs(g.pose(g.keys[-1]) - estimate).max() < 1e-3
    assert abs(g.isam.calculateEstimateVector(Clock(last))[1] - rate) < 1e-4


def test_the_clock_range_factor_jacobians_match_finite_differences():
    import gtsam
    from gtsam.symbol_shorthand import C as Clock

    from services.uuv_nav.range_clock import clock_range_factor

    pose = gtsam.Pose3(gtsam.Rot3.RzRyRx(0.1, -0.2, 0.7), gtsam.Point3(3.0, -4.0, 30.0))
    values = gtsam.Values()
    values.insert(X(0), pose)
    values.insert(L(0), np.array([40.0, 10.0, 0.6]))
    values.insert(Clock(0), np.array([0.3, 0.002]))
    factor = clock_range_factor(X(0), L(0), Clock(0), 55.0, 12.0, LEVER, gtsam.noiseModel.Isotropic.Sigma(1, 1.0))
    A = factor.linearize(values).jacobian()[0]  # [H_x | H_L | H_C], whitened by sigma 1
    analytic = dict(zip((X(0), L(0), Clock(0)), np.split(A, [6, 9], axis=1), strict=True))
    e0 = factor.unwhitenedError(values)[0]
    eps = 1e-6
    for key, dim in ((X(0), 6), (L(0), 3), (Clock(0), 2)):
        numeric = np.zeros((1, dim))
        for j in range(dim):
            step = np.zeros(dim)
            step[j] = eps
            moved = gtsam.Values(values)
            moved.update(key, pose.retract(step) if key == X(0) else values.atVector(key) + step)
            numeric[0, j] = (factor.unwhitenedError(moved)[0] - e0) / eps
        assert np.allclose(analytic[key], numeric, atol=1e-5), (key, analytic[key], numeric)


def test_a_robust_kernel_keeps_late_arrivals_from_pulling_the_trajectory():
    """One range in six locked onto a reflection, 0.5-1.2 m long (5-12 sigma): the gate takes most, and of
    those that pass a Huber or Cauchy kernel weighs the residual down where Gaussian ranges drag the trajectory."""

    def run(kernel):
        g, odo = make_graph(5, cfg=GraphConfig(owtt_robust_kernel=kernel))
        rng = np.random.default_rng(8)
        statuses = []
        for n, t_s in enumerate(np.arange(2.0, 240.0, 2.0)):
            t = int(t_s * S)
            late = rng.uniform(0.5, 1.2) if n % 6 == 0 else 0.0
            r = true_range(t) + rng.normal(0, 0.1) + late
            statuses.append(g.add_owtt_range(t, (t,), usv_at(t), np.eye(3) * 0.0025, r, 0.1, t + S, odo, 0).status)
        err = np.sqrt(np.mean([np.sum((g.pose(k)[:3, 3] - truth(t)[:3, 3]) ** 2)
                               for t, k in zip(g.times, g.keys, strict=True)]))  # fmt: skip
        return err, statuses

    gaussian, statuses = run("none")
    huber, _ = run("huber")
    cauchy, _ = run("cauchy")
    assert statuses.count("used") > 0.8 * len(statuses)  # the gate takes most outliers, not all
    assert huber < 0.9 * gaussian and cauchy < 0.8 * gaussian, (gaussian, huber, cauchy)
