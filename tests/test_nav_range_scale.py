"""The USBL's range scale in the pose graph: fixes that carry their line of sight let the graph learn a
sound-speed error (S(i), per mille) and keep the trajectory that the same fixes, taken as they are, pull off."""

from __future__ import annotations

import gtsam
import numpy as np
from gtsam.symbol_shorthand import S as Scale
from gtsam.symbol_shorthand import X

from services.uuv_nav.config import GraphConfig, RegistrationConfig
from services.uuv_nav.graph import PoseGraph
from services.uuv_nav.lie import pose, so3_exp
from services.uuv_nav.range_scale import scaled_fix_factor
from tests.test_nav_graph import LEVER, S, fixes_every_2_s, make_graph, truth

K_TRUE = 0.989  # a USBL ranging at 1500 m/s in water whose mean speed is 1517 m/s: 1.1 % short


def transceiver_at(t_ns: int) -> np.ndarray:
    """The USV circles the UUV 50 m out once every two minutes (transceiver 0.6 m down): the line of sight
    turns through every direction, so a scale error is told apart from a position error."""
    a = 2 * np.pi * t_ns / S / 120.0
    return truth(t_ns)[:3, 3] * np.array([1.0, 1.0, 0.0]) + np.array([50.0 * np.cos(a), 50.0 * np.sin(a), 0.6])


def scaled_fix(t_ns: int, rng, noise_m=0.02):
    """What the USV sends: transceiver + k x the true line of sight (+ noise), and the line of sight it measured."""
    T = truth(t_ns)
    p = T[:3, :3] @ LEVER + T[:3, 3]
    c = transceiver_at(t_ns)
    z = c + K_TRUE * (p - c) + rng.normal(0, noise_m, 3)
    return z, z - c, np.eye(3) * noise_m**2


def run(estimate_scale: bool, send_line_of_sight: bool = True):
    cfg = GraphConfig(usbl_range_scale=estimate_scale, usbl_range_scale_segment_fixes=20)
    g, odo = make_graph(5, cfg=cfg)  # X0..X4 every 60 s; the INS overestimates distance by 0.5 %

    def fix(t, rng):
        z, los, cov = scaled_fix(t, rng)
        return z, cov, los if send_line_of_sight else None

    err, results = fixes_every_2_s(g, odo, fix)
    return g, err, results


def test_a_sound_speed_error_is_estimated_as_a_range_scale_chain():
    g, err_with, results = run(True)
    _, err_without, results_without = run(False)
    assert {r.status for r in results} == {"used"}
    assert "gated" in [r.status for r in results_without]  # unmodelled, 0.5 m along the line of sight is 25 sigma
    last = g._scales.i
    assert last == 5  # 119 fixes, 20 per variable: S(0) .. S(5), one chain
    k = 1 + g.isam.calculateEstimateVector(Scale(last))[0] / 1e3
    assert abs(k - K_TRUE) < 5e-4, k
    assert err_with < 0.1 and err_with < 0.2 * err_without, (err_with, err_without)
    # Each fix reports the scale it was gated with; it converges from the prior (1 +- 0.02).
    assert results[0].range_scale == 1.0 and abs(results[0].range_scale_std - 0.02) < 1e-12
    assert abs(results[-1].range_scale - K_TRUE) < 1e-3 and results[-1].range_scale_std < 1e-3
    assert np.isnan(results_without[0].range_scale)
    estimate = g.pose(g.keys[-1]).copy()
    g._rebuild()  # S(i) survives a rebuild (a 2-vector); the batch solve converges a little further
    assert np.abs(g.pose(g.keys[-1]) - estimate).max() < 5e-3
    assert abs(1 + g.isam.calculateEstimateVector(Scale(last))[0] / 1e3 - K_TRUE) < 5e-4


def test_fixes_without_their_line_of_sight_enter_unscaled():
    g, _, results = run(True, send_line_of_sight=False)
    assert g._scales.i is None and not g.isam.valueExists(Scale(0))
    assert "gated" in [r.status for r in results] and np.isnan(results[0].range_scale)


def test_the_scaled_fix_factor_jacobians_match_finite_differences():
    pose = gtsam.Pose3(gtsam.Rot3.RzRyRx(0.1, -0.2, 0.7), gtsam.Point3(3.0, -4.0, 30.0))
    s = np.array([-8.0, 0.3])  # -8 per mille at 25 m deep, +0.3 per mille per metre deeper
    values = gtsam.Values()
    values.insert(X(0), pose)
    values.insert(Scale(0), s)
    z, los = np.array([5.0, -3.0, 29.0]), np.array([-35.0, 20.0, 28.4])
    factor = scaled_fix_factor(X(0), Scale(0), 25.0, z, los, LEVER, gtsam.noiseModel.Isotropic.Sigma(3, 1.0))
    A = factor.linearize(values).jacobian()[0]  # [H_x | H_s], whitened by sigma 1
    H_x, H_s = A[:, :6], A[:, 6:]
    e0 = factor.unwhitenedError(values)
    # The error is transceiver + k (p - transceiver) - z, with k at the transponder's depth.
    T = pose.matrix()
    p = T[:3, :3] @ LEVER + T[:3, 3]
    k = 1 + (s[0] + s[1] * (p[2] - 25.0)) / 1e3
    assert np.allclose(e0, (z - los) + k * (p - (z - los)) - z)
    eps = 1e-6
    numeric = np.zeros((3, 6))
    for j in range(6):
        step = np.zeros(6)
        step[j] = eps
        moved = gtsam.Values(values)
        moved.update(X(0), pose.retract(step))
        numeric[:, j] = (factor.unwhitenedError(moved) - e0) / eps
    assert np.allclose(H_x, numeric, atol=1e-5)
    for j in range(2):
        moved = gtsam.Values(values)
        moved.update(Scale(0), s + eps * np.eye(2)[j])
        assert np.allclose(H_s[:, j], (factor.unwhitenedError(moved) - e0) / eps, atol=1e-5)


def diving(t_ns: int) -> np.ndarray:
    """North at 1 m/s, descending from 20 m at 0.1 m/s through a thermocline."""
    t = t_ns / S
    return pose(so3_exp([0, 0, 0.0]), [t, 0.0, 20.0 + 0.1 * t])


def k_at(depth_m: float) -> float:
    return 0.985 + 2e-4 * (depth_m - 20.0)  # the USBL's scale grows 2e-4 per metre deeper


def test_the_scale_follows_the_depth_through_its_gradient():
    """Descending 24 m the scale moves from 0.985 to 0.9898: S(i) = [scale, gradient with depth] learns the
    gradient and carries it between its variables; with the gradient held at 0 the fixes pull the trajectory."""

    def odo(t1: int, t2: int):
        T = np.linalg.inv(diving(t1)) @ diving(t2)
        T[:3, 3] *= 1.005
        dt = (t2 - t1) / S
        return T, np.diag([1e-8 * dt] * 3 + [2e-3 * dt] * 3)

    def run(gradient_prior_std):
        cfg = GraphConfig(usbl_range_scale=True, usbl_range_scale_segment_fixes=10, usbl_range_scale_walk=0.0,
                          usbl_range_scale_gradient_prior_std=gradient_prior_std)  # fmt: skip
        g = PoseGraph(cfg, RegistrationConfig(), LEVER)
        g.initialize(0, diving(0), np.diag([1e-8] * 3 + [1e-4] * 3))
        for k in range(1, 5):
            g.add_keyframe(k, k * 60 * S, odo)
        rng = np.random.default_rng(6)
        for t_s in np.arange(2.0, 240.0, 2.0):
            t = int(t_s * S)
            T = diving(t)
            p = T[:3, :3] @ LEVER + T[:3, 3]
            a = 2 * np.pi * t_s / 120.0
            c = np.array([p[0] + 50.0 * np.cos(a), 50.0 * np.sin(a), 0.6])
            z = c + k_at(p[2]) * (p - c) + rng.normal(0, 0.02, 3)
            r = g.add_usbl_fix(t, int(t_s), z, np.eye(3) * 0.02**2, t + S, odo, 0, z - c)
        err = max(np.linalg.norm(g.pose(k)[:3, 3] - diving(t)[:3, 3]) for t, k in zip(g.times, g.keys, strict=True))
        return g, err, r

    g, err, last = run(5e-4)
    _, err_flat, _ = run(1e-9)
    s, grad = g.isam.calculateEstimateVector(Scale(g._scales.i))
    # No depth sensor in these graphs, so a scale is partly told from a depth error by the INS alone.
    assert abs(grad / 1e3 - 2e-4) < 6e-5, grad
    depth = diving(238 * S)[2, 3] + LEVER[2]
    assert abs(last.range_scale - k_at(depth)) < 1e-3, (last.range_scale, k_at(depth))
    assert err < 0.1 and err < 0.5 * err_flat, (err, err_flat)


def test_the_scaled_range_factor_jacobians_match_finite_differences():
    from gtsam.symbol_shorthand import B, C, L
    from gtsam.symbol_shorthand import R as RangeScale

    from services.uuv_nav.range_scale import scaled_range_factor

    pose = gtsam.Pose3(gtsam.Rot3.RzRyRx(0.1, -0.2, 0.7), gtsam.Point3(3.0, -4.0, 30.0))
    base = gtsam.Values()
    base.insert(X(0), pose)
    base.insert(L(0), np.array([40.0, 10.0, 0.6]))
    base.insert(RangeScale(0), np.array([-9.0, 0.2]))
    base.insert(B(0), 0.4)
    base.insert(C(0), np.array([0.3, 0.002]))
    for bias in (None, (B(0), None), (C(0), 12.0)):
        factor = scaled_range_factor(X(0), L(0), RangeScale(0), 25.0, 55.0, LEVER, gtsam.noiseModel.Isotropic.Sigma(1, 1.0),
                                     bias)  # fmt: skip
        keys = [X(0), L(0), RangeScale(0)] + ([bias[0]] if bias else [])
        dims = [6, 3, 2] + ([1 if bias[1] is None else 2] if bias else [])
        A = factor.linearize(base).jacobian()[0]
        blocks = np.split(A, np.cumsum(dims)[:-1], axis=1)
        e0 = factor.unwhitenedError(base)[0]
        eps = 1e-6
        for key, dim, analytic in zip(keys, dims, blocks, strict=True):
            numeric = np.zeros((1, dim))
            for j in range(dim):
                moved = gtsam.Values(base)
                if key == X(0):
                    step = np.zeros(6)
                    step[j] = eps
                    moved.update(key, pose.retract(step))
                elif key == B(0):
                    moved.update(key, 0.4 + eps)
                else:
                    step = np.zeros(dim)
                    step[j] = eps
                    moved.update(key, base.atVector(key) + step)
                numeric[0, j] = (factor.unwhitenedError(moved)[0] - e0) / eps
            assert np.allclose(analytic, numeric, atol=1e-5), (bias, key, analytic, numeric)


def test_owtt_ranges_short_by_a_sound_speed_error_are_rescaled():
    """Ranges from a USV circling the UUV 50 m out, 1.1 % short (the UUV believes 1500 m/s in 1517 m/s water):
    with graph.owtt_range_scale the graph learns the scale and keeps the trajectory the same ranges pull off."""
    from gtsam.symbol_shorthand import R as RangeScale

    def run(scale_on):
        g, odo = make_graph(5, cfg=GraphConfig(owtt_range_scale=scale_on, usbl_range_scale_segment_fixes=10))
        rng = np.random.default_rng(8)
        for t_s in np.arange(2.0, 240.0, 2.0):
            t = int(t_s * S)
            T = truth(t)
            c = transceiver_at(t)
            r = K_TRUE * np.linalg.norm(T[:3, :3] @ LEVER + T[:3, 3] - c) + rng.normal(0, 0.05)
            last = g.add_owtt_range(t, (t,), c, np.eye(3) * 0.0025, r, 0.05, t + S, odo, 0)
        err = max(np.linalg.norm(g.pose(k)[:3, 3] - truth(t)[:3, 3]) for t, k in zip(g.times, g.keys, strict=True))
        return g, err, last

    g, err_with, last = run(True)
    _, err_without, last_without = run(False)
    k = 1 + g.isam.calculateEstimateVector(RangeScale(g._range_scales.i))[0] / 1e3
    assert abs(k - K_TRUE) < 2e-3 and abs(last.range_scale - K_TRUE) < 2e-3, (k, last.range_scale)
    assert np.isnan(last_without.range_scale)
    assert err_with < 0.5 * err_without, (err_with, err_without)
