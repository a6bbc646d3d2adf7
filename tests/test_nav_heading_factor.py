"""AHRS heading factors through the graph's AHRS yaw-offset variable A(0) (services/uuv_nav/heading_factor.py)."""

from __future__ import annotations

import math

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import A, X

from services.uuv_nav.config import GraphConfig, RegistrationConfig
from services.uuv_nav.graph import PoseGraph
from services.uuv_nav.heading_factor import ahrs_heading_factor, wrap, yaw_jacobian, yaw_of
from services.uuv_nav.lie import pose, so3_exp

S = 1_000_000_000
KF_S = 60
DRIFT = -1.5e-4  # rad/s: the low-cost profile's AHRS yaw drift
AHRS_STD = 0.002  # rad


def _rot(roll, pitch, yaw):
    return so3_exp([0, 0, yaw]) @ so3_exp([0, pitch, 0]) @ so3_exp([roll, 0, 0])


@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.3), (0.1, -0.2, 2.5), (-0.3, 0.25, -1.7)])
def test_yaw_jacobian_matches_finite_differences(rpy):
    R = _rot(*rpy)
    J = yaw_jacobian(R)
    h = 1e-6
    num = np.array([(yaw_of(R @ so3_exp(h * e)) - yaw_of(R @ so3_exp(-h * e))) / (2 * h) for e in np.eye(3)])
    np.testing.assert_allclose(J, num, atol=1e-6)


def test_factor_error_and_jacobians_match_numerical_derivatives():
    T = gtsam.Pose3(gtsam.Rot3(_rot(0.05, -0.1, 1.0)), gtsam.Point3(3, 4, 20))
    a = np.array([0.01, 2e-4])
    tau = 300.0
    f = ahrs_heading_factor(X(1), A(0), yaw_meas=1.08, tau_s=tau, offset_ref=0.05, std_rad=AHRS_STD)
    v = gtsam.Values()
    v.insert(X(1), T)
    v.insert(A(0), a)
    e = f.unwhitenedError(v)
    assert e[0] == pytest.approx(1.0 + 0.01 + 2e-4 * tau - 1.08, abs=1e-12)
    Ab = f.linearize(v).jacobian()[0] * AHRS_STD  # whitened -> unwhitened
    num_x = np.array([(f.unwhitenedError(_with(v, X(1), T.retract(1e-6 * d)))[0]
                       - f.unwhitenedError(_with(v, X(1), T.retract(-1e-6 * d)))[0]) / 2e-6 for d in np.eye(6)])
    np.testing.assert_allclose(Ab[0, :6], num_x, atol=1e-5)
    np.testing.assert_allclose(Ab[0, 6:8], [1.0, tau], atol=1e-9)


def test_error_is_continuous_in_the_offset_across_pi():
    """Only the small angle difference is wrapped: the error stays linear in A far from the reference offset."""
    T = gtsam.Pose3(gtsam.Rot3(_rot(0, 0, 0.5)), gtsam.Point3(0, 0, 20))
    f = ahrs_heading_factor(X(1), A(0), yaw_meas=wrap(0.5 + 3.1), tau_s=0.0, offset_ref=3.1, std_rad=AHRS_STD)
    errs = []
    for b in (3.0, 3.1, 3.2, 3.3):
        v = gtsam.Values()
        v.insert(X(1), T)
        v.insert(A(0), np.array([b, 0.0]))
        errs.append(f.unwhitenedError(v)[0])
    np.testing.assert_allclose(errs, [-0.1, 0.0, 0.1, 0.2], atol=1e-9)


def _with(v: gtsam.Values, key: int, T: gtsam.Pose3) -> gtsam.Values:
    w = gtsam.Values(v)
    w.update(key, T)
    return w


def _survey_graph(heading_factor: bool, early_yaw_error: float, rng: np.random.Generator, drift=DRIFT, n=40,
                  segment=10):
    """Keyframes of a straight run north (true yaw 0). The first INS edge carries a heading error (the EKF's
    drift rate still unknown), later edges are accurate; the AHRS yaw (wrapped, as a quaternion's) drifts."""
    cfg = GraphConfig(ahrs_heading_factor=heading_factor, ahrs_offset_segment_keyframes=segment)
    g = PoseGraph(cfg, RegistrationConfig(), np.zeros(3))
    rot_std = 0.02  # rad: the first edge's (loose) rotation 1-sigma
    g.initialize(0, pose(np.eye(3), [0, 0, 20]), np.diag([AHRS_STD**2] * 3 + [1e-4] * 3),
                 ahrs_offset=(0.0, 0.0, AHRS_STD, abs(drift)))

    def odo(t1, t2):
        first = t1 == 0
        R = so3_exp([0, 0, early_yaw_error]) if first else np.eye(3)
        s = rot_std if first else 1e-4
        return pose(R, [(t2 - t1) / S, 0, 0]), np.diag([s**2] * 3 + [1e-4] * 3)

    for k in range(1, n):
        t = k * KF_S * S
        yaw_meas = wrap(drift * k * KF_S + rng.normal(0, AHRS_STD))
        g.add_keyframe(k, t, odo, ahrs_yaw=(yaw_meas, AHRS_STD))
    return g


def test_heading_factors_remove_an_early_heading_error_and_learn_the_drift():
    rng = np.random.default_rng(3)
    err = math.radians(0.8)
    with_f = _survey_graph(True, err, rng)
    without = _survey_graph(False, err, np.random.default_rng(3))
    yaw_with = [yaw_of(with_f.pose(X(k))[:3, :3]) for k in range(1, 40)]
    yaw_without = [yaw_of(without.pose(X(k))[:3, :3]) for k in range(1, 40)]
    assert np.mean(np.abs(yaw_without)) == pytest.approx(err, rel=0.05)  # odometry alone keeps it
    assert np.mean(np.abs(yaw_with)) < 0.15 * err
    d_est = with_f.estimate.atVector(A(0))[1]
    assert d_est == pytest.approx(DRIFT, rel=0.1)


def test_without_ahrs_sample_no_heading_factor_is_added():
    g = PoseGraph(GraphConfig(), RegistrationConfig(), np.zeros(3))
    g.initialize(0, pose(np.eye(3), [0, 0, 20]), np.eye(6) * 1e-4, ahrs_offset=(0.001, 1e-4, AHRS_STD, 1.5e-4))

    def odo(t1, t2):
        return pose(np.eye(3), [(t2 - t1) / S, 0, 0]), np.eye(6) * 1e-4

    n0 = g.isam.getFactorsUnsafe().size()
    g.add_keyframe(1, 100 * S, odo, ahrs_yaw=None)
    g.add_keyframe(2, 200 * S, odo, ahrs_yaw=(0.0, AHRS_STD))
    names = [type(g.isam.getFactorsUnsafe().at(i)).__name__ for i in range(n0, g.isam.getFactorsUnsafe().size())]
    assert names.count("CustomFactor") == 1


def test_offset_passing_pi_keeps_the_heading():
    """A fast-drifting AHRS (offset through +-pi within the run, the measured yaw wrapped): the headings stay at
    the truth (yaw 0) and the drift rate is learnt."""
    drift = 2e-3  # rad/s: the offset passes pi after ~26 keyframes
    g = _survey_graph(True, 0.0, np.random.default_rng(5), drift=drift, n=60)
    yaw = np.array([yaw_of(g.pose(X(k))[:3, :3]) for k in range(1, 60)])
    assert np.max(np.abs(yaw)) < 0.01
    a = g.estimate.atVector(A(0))
    assert a[1] == pytest.approx(drift, rel=0.01)


def test_the_offset_chain_keeps_the_whole_mission_smoothing_of_one_shared_offset():
    """A(j) per 5 keyframes, joined by the drift model, gives the headings one variable for all 40 would."""
    err = math.radians(0.8)
    chain = _survey_graph(True, err, np.random.default_rng(3), segment=5)
    one = _survey_graph(True, err, np.random.default_rng(3), segment=1000)
    assert chain.estimate.exists(A(7)) and not chain.estimate.exists(A(8))  # 39 keyframes: A(0)..A(7)
    assert not one.estimate.exists(A(1))
    yaw_chain = np.array([yaw_of(chain.pose(X(k))[:3, :3]) for k in range(1, 40)])
    yaw_one = np.array([yaw_of(one.pose(X(k))[:3, :3]) for k in range(1, 40)])
    assert np.max(np.abs(yaw_chain - yaw_one)) < 0.05 * err
    assert np.mean(np.abs(yaw_chain)) < 0.15 * err  # the early error is removed through the chain
    a_last = chain.estimate.atVector(A(7))
    assert a_last[1] == pytest.approx(DRIFT, rel=0.1)
    assert a_last[0] == pytest.approx(DRIFT * 36 * KF_S, abs=2 * AHRS_STD)  # offset at its epoch (keyframe 36)
