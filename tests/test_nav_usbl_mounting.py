"""The USBL transceiver's mounting error in the pose graph: fixes that carry their line of sight and the
transceiver's attitude let the graph learn the head's misalignment (M(j)) and keep the trajectory that
the same fixes, taken as they are, pull sideways as the USV turns (services/uuv_nav/usbl_mounting.py)."""

from __future__ import annotations

import gtsam
import numpy as np
from gtsam.symbol_shorthand import M as Mount
from gtsam.symbol_shorthand import S as Scale
from gtsam.symbol_shorthand import X

from coopnav import geometry
from services.uuv_nav.config import GraphConfig, RegistrationConfig
from services.uuv_nav.graph import PoseGraph
from services.uuv_nav.usbl_mounting import UNITS_PER_RAD, MountedFix, mounted_fix_factor
from tests.test_nav_graph import LEVER, S, fixes_every_2_s, truth

M_TRUE = np.array([0.006, -0.005, 0.008])  # rad: 0.34, -0.29, 0.46 deg, an install a calibration never saw


def usv_at(t_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """(transceiver position, its frame -> map): the USV circles 15 m from above the UUV once every two minutes,
    heading along the circle, the head level (as the paper's follower keeps it nearly overhead)."""
    a = 2 * np.pi * t_ns / S / 120.0
    p = truth(t_ns)[:3, 3] * np.array([1.0, 1.0, 0.0]) + np.array([15.0 * np.cos(a), 15.0 * np.sin(a), 0.6])
    return p, geometry.euler_to_rot(0.0, 0.0, a + np.pi / 2)


def misaligned_fix(t_ns: int, rng, noise_m: float = 0.02, scale: float = 1.0):
    """What the USV sends through a head turned by M_TRUE (ranging `scale` x the true range): the fix, its line
    of sight, the head's attitude."""
    T = truth(t_ns)
    p = T[:3, :3] @ LEVER + T[:3, 3]
    c, R = usv_at(t_ns)
    d = scale * R @ geometry.euler_to_rot(*M_TRUE).T @ R.T @ (p - c) + rng.normal(0, noise_m, 3)
    return c + d, d, np.array(geometry.rot_to_euler(R)), np.eye(3) * noise_m**2


def odo(t1: int, t2: int):
    """A DVL-aided INS over the seafloor: 0.1 % of distance travelled over the survey (as paper-high's)."""
    T = np.linalg.inv(truth(t1)) @ truth(t2)
    T[:3, 3] *= 1.001
    dt = (t2 - t1) / S
    return T, np.diag([1e-8 * dt] * 3 + [1e-5 * dt] * 3)


def run(estimate: bool, send_attitude: bool = True, scale: float = 1.0):
    cfg = GraphConfig(usbl_mounting_error=estimate, usbl_range_scale=scale != 1.0)
    g = PoseGraph(cfg, RegistrationConfig(), LEVER)
    g.initialize(0, truth(0), np.diag([1e-8] * 3 + [1e-4] * 3))
    for k in range(1, 5):
        g.add_keyframe(k, k * 60 * S, odo)  # X0..X4 every 60 s

    def fix(t, rng):
        z, los, rpy, cov = misaligned_fix(t, rng, scale=scale)
        return z, cov, los, rpy if send_attitude else None

    err, results = fixes_every_2_s(g, odo, fix)
    return g, err, results


def test_a_mounting_error_is_estimated_as_a_chain():
    g, err_with, results = run(True)
    _, err_without, results_without = run(False)
    assert {r.status for r in results} == {"used"}
    # 20 m down, 0.3-0.5 deg is 0.1-0.2 m: taken as they are, most fixes are gated (5-12 sigma).
    assert [r.status for r in results_without].count("gated") > 60
    last = g._mountings.i
    assert last == 5  # 119 fixes, 20 per variable: M(0) .. M(5), one chain
    m = g.isam.calculateEstimateVector(Mount(last)) / UNITS_PER_RAD
    m_std = np.sqrt(np.diag(g.isam.marginalCovariance(Mount(last)))) / UNITS_PER_RAD
    # The head's roll turns the steep line of sight across the circle: 0.01 deg. Its pitch and yaw both move
    # the fix along the circle (20 m x pitch - 15 m x yaw), so only that much is known; each within its sigma.
    assert abs(m[0] - M_TRUE[0]) < 3e-4 and m_std[0] < 5e-4, (m, m_std)
    assert np.all(np.abs(m - M_TRUE) < 3 * m_std), (m, m_std)
    assert abs(20 * (m[1] - M_TRUE[1]) - 15 * (m[2] - M_TRUE[2])) < 0.005  # m along the circle
    assert err_with < 0.03 and err_with < 0.1 * err_without, (err_with, err_without)
    # Each fix reports the mounting error it was gated with: from the prior (0 +- 0.02 rad) to the estimate.
    assert results[0].mounting_rad == (0.0, 0.0, 0.0) and np.allclose(results[0].mounting_std_rad, 0.02)
    assert abs(results[-1].mounting_rad[0] - M_TRUE[0]) < 5e-4 and results[-1].mounting_std_rad[0] < 5e-4
    assert np.isnan(results_without[0].mounting_rad).all()
    estimate = g.pose(g.keys[-1]).copy()
    g._rebuild()  # M(j) survives a rebuild (a 3-vector)
    assert np.abs(g.pose(g.keys[-1]) - estimate).max() < 5e-3
    assert abs(g.isam.calculateEstimateVector(Mount(last))[0] / UNITS_PER_RAD - M_TRUE[0]) < 3e-4


def test_the_mounting_error_and_the_range_scale_are_estimated_together():
    g, err, results = run(True, scale=0.99)  # a USBL ranging 1 % short through a turned head
    assert {r.status for r in results} == {"used"} and err < 0.03
    assert abs(results[-1].range_scale - 0.99) < 3e-4 and results[-1].range_scale_std < 1e-3
    assert abs(results[-1].mounting_rad[0] - M_TRUE[0]) < 5e-4 and results[-1].mounting_std_rad[0] < 5e-4
    assert (g._scales.i, g._mountings.i) == (11, 5)  # both chains (10 and 20 fixes per variable), the same fixes


def test_fixes_without_the_transceiver_attitude_enter_without_the_mounting_error():
    g, _, results = run(True, send_attitude=False)
    assert g._mountings.i is None and not g.isam.valueExists(Mount(0))
    assert "gated" in [r.status for r in results] and np.isnan(results[0].mounting_rad).all()


def test_the_mounted_fix_is_exact_at_the_truth_and_its_jacobians_match_finite_differences():
    pose = gtsam.Pose3(gtsam.Rot3.RzRyRx(0.1, -0.2, 0.7), gtsam.Point3(3.0, -4.0, 30.0))
    T = pose.matrix()
    p = T[:3, :3] @ LEVER + T[:3, 3]
    c, R = np.array([-12.0, 9.0, 0.6]), geometry.euler_to_rot(0.04, -0.03, 2.2)  # a rolling, pitching USV
    m_units, s = np.array([0.7, -0.4, 0.9]), np.array([-8.0, 0.3])  # 7, -4, 9 mrad
    k = 1 + (s[0] + s[1] * (p[2] - 25.0)) / 1e3
    d = k * R @ geometry.euler_to_rot(*(m_units / UNITS_PER_RAD)).T @ R.T @ (p - c)  # the head turned as the simulator turns it
    fix = MountedFix(c + d, d, R, LEVER)
    assert np.allclose(fix.residual(T, m_units, (s, 25.0))[0], 0.0, atol=1e-12)
    small = R @ (np.eye(3) - geometry.skew(m_units / UNITS_PER_RAD)) @ R.T @ (p - c) * k  # first order: d - l = (R m) x l
    assert 1e-5 < np.linalg.norm(d - small) < 0.01 * np.linalg.norm(d - k * (p - c))
    for scale in (None, (Scale(0), 25.0)):
        values = gtsam.Values()
        values.insert(X(0), pose)
        values.insert(Mount(0), m_units + 0.1)  # off the truth: the Jacobians where the error is not zero
        if scale is not None:
            values.insert(Scale(0), s)
        factor = mounted_fix_factor(X(0), Mount(0), fix, gtsam.noiseModel.Isotropic.Sigma(3, 1.0), scale)
        A = factor.linearize(values).jacobian()[0]  # [H_x | H_m (| H_s)], whitened by sigma 1
        e0 = factor.unwhitenedError(values)
        eps = 1e-6
        for j in range(6):
            moved = gtsam.Values(values)
            moved.update(X(0), pose.retract(eps * np.eye(6)[j]))
            assert np.allclose(A[:, j], (factor.unwhitenedError(moved) - e0) / eps, atol=1e-5)
        for key, base, cols in ((Mount(0), m_units + 0.1, range(6, 9)), (Scale(0), s, range(9, 11))):
            if key == Scale(0) and scale is None:
                continue
            for j, col in enumerate(cols):
                moved = gtsam.Values(values)
                moved.update(key, base + eps * np.eye(len(base))[j])
                numeric = (factor.unwhitenedError(moved) - e0) / eps
                assert np.allclose(A[:, col], numeric, atol=1e-5), (A[:, col], numeric)
