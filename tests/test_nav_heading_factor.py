"""AHRS heading factors through the graph's AHRS yaw-offset chain A(k) (services/uuv_nav/heading_factor.py)."""

from __future__ import annotations

import math

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import A, X

from services.uuv_nav.config import GraphConfig, RegistrationConfig
from services.uuv_nav.graph import PoseGraph
from services.uuv_nav.heading_factor import ahrs_heading_factor, yaw_jacobian, yaw_of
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


def test_factor_error_and_jacobians_match_gtsam_numerical_derivative():
    T = gtsam.Pose3(gtsam.Rot3(_rot(0.05, -0.1, 1.0)), gtsam.Point3(3, 4, 20))
    a = np.array([0.01, 2e-4])
    f = ahrs_heading_factor(X(1), A(1), yaw_meas=1.02, std_rad=AHRS_STD)
    v = gtsam.Values()
    v.insert(X(1), T)
    v.insert(A(1), a)
    e = f.unwhitenedError(v)
    assert e[0] == pytest.approx(1.0 + 0.01 - 1.02, abs=1e-12)
    lin = f.linearize(v)
    Ab = lin.jacobian()[0] * AHRS_STD  # whitened -> unwhitened
    num_x = np.array([(f.unwhitenedError(_with(v, X(1), T.retract(1e-6 * d)))[0]
                       - f.unwhitenedError(_with(v, X(1), T.retract(-1e-6 * d)))[0]) / 2e-6 for d in np.eye(6)])
    np.testing.assert_allclose(Ab[0, :6], num_x, atol=1e-5)
    np.testing.assert_allclose(Ab[0, 6:8], [1.0, 0.0], atol=1e-9)


def _with(v: gtsam.Values, key: int, T: gtsam.Pose3) -> gtsam.Values:
    w = gtsam.Values(v)
    w.update(key, T)
    return w


def _survey_graph(heading_factor: bool, early_yaw_error: float, rng: np.random.Generator):
    """Keyframes of a straight run north (true yaw 0). The first INS edge carries a heading error (the EKF's
    drift rate still unknown), later edges are accurate; the AHRS yaw drifts at DRIFT."""
    g = PoseGraph(GraphConfig(ahrs_heading_factor=heading_factor), RegistrationConfig(), np.zeros(3))
    rot_std = 0.02  # rad: the first edge's (loose) rotation 1-sigma
    g.initialize(0, pose(np.eye(3), [0, 0, 20]), np.diag([AHRS_STD**2] * 3 + [1e-4] * 3),
                 ahrs_offset=(0.0, 0.0, AHRS_STD, 1.5e-4))

    def odo(t1, t2):
        first = t1 == 0
        R = so3_exp([0, 0, early_yaw_error]) if first else np.eye(3)
        s = rot_std if first else 1e-4
        return pose(R, [(t2 - t1) / S, 0, 0]), np.diag([s**2] * 3 + [1e-4] * 3)

    for k in range(1, 40):
        t = k * KF_S * S
        yaw_meas = DRIFT * k * KF_S + rng.normal(0, AHRS_STD)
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
    d_est = with_f.estimate.atVector(A(39))[1]
    assert d_est == pytest.approx(DRIFT, rel=0.1)


def test_without_ahrs_sample_the_offset_chain_still_advances():
    g = PoseGraph(GraphConfig(), RegistrationConfig(), np.zeros(3))
    g.initialize(0, pose(np.eye(3), [0, 0, 20]), np.eye(6) * 1e-4, ahrs_offset=(0.001, 1e-4, AHRS_STD, 1.5e-4))

    def odo(t1, t2):
        return pose(np.eye(3), [(t2 - t1) / S, 0, 0]), np.eye(6) * 1e-4

    g.add_keyframe(1, 100 * S, odo, ahrs_yaw=None)
    a = g.estimate.atVector(A(1))
    assert a[0] == pytest.approx(0.001 + 1e-4 * 100, abs=1e-9)
    assert a[1] == pytest.approx(1e-4, abs=1e-12)
