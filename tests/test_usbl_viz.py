"""The USBL fix as Foxglove draws it (services/usv_usbl/viz.py): the 95 % ellipsoid of its covariance, the ray, the
trail, decoded as a Foxglove viewer decodes the SceneUpdate."""

from __future__ import annotations

import numpy as np
import pytest

from coopnav import geometry, schemas
from services.usv_usbl.viz import CHI2_3DOF_95, ellipsoid_axes, fix_scene


def decoded(update):
    return schemas.decode("foxglove.SceneUpdate", update.encode())


def rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_the_ellipsoid_spans_the_95_percent_bound_along_the_covariances_axes():
    R = rotation_z(0.6) @ np.array([[1.0, 0.0, 0.0], [0.0, np.cos(0.3), -np.sin(0.3)], [0.0, np.sin(0.3), np.cos(0.3)]])
    sigmas = np.array([0.2, 1.5, 0.6])
    cov = R @ np.diag(sigmas**2) @ R.T
    diameters, axes = ellipsoid_axes(cov)
    assert np.linalg.det(axes) == pytest.approx(1.0)
    # each axis is an eigenvector, its diameter 2 sqrt(chi2 * variance along it)
    for d, a in zip(diameters, axes.T, strict=True):
        assert cov @ a == pytest.approx((a @ cov @ a) * a, abs=1e-12)
        assert d == pytest.approx(2 * np.sqrt(CHI2_3DOF_95 * (a @ cov @ a)))
    assert sorted(diameters) == pytest.approx(sorted(2 * np.sqrt(CHI2_3DOF_95) * sigmas))
    # a point on the ellipsoid's surface is exactly at the 95 % Mahalanobis distance
    surface = axes @ (diameters / 2 * np.array([0.0, 1.0, 0.0]))
    assert surface @ np.linalg.solve(cov, surface) == pytest.approx(CHI2_3DOF_95)


def test_a_fix_scene_draws_the_ellipsoid_turned_onto_its_axes_the_ray_and_a_trail_dot():
    cov = rotation_z(0.5) @ np.diag([4.0, 0.25, 1.0]) @ rotation_z(0.5).T  # long along 0.5 rad
    m = decoded(fix_scene(42, 12_500_000_000, (30.0, -5.0, 20.0), cov.ravel(), (1.0, 2.0, 0.3), trail_s=60.0))
    latest, dot = m.entities
    assert (latest.id, latest.frame_id, dot.id) == ("usbl/fix", "map", "usbl/fix/42")
    assert (latest.timestamp.seconds, latest.timestamp.nanos) == (12, 500_000_000)
    assert not latest.HasField("lifetime") or latest.lifetime.ToNanoseconds() == 0  # replaced by the next fix
    assert dot.lifetime.ToNanoseconds() == 60_000_000_000
    sphere = latest.spheres[0]
    assert [sphere.pose.position.x, sphere.pose.position.y, sphere.pose.position.z] == [30.0, -5.0, 20.0]
    q = sphere.pose.orientation
    turned = geometry.quat_to_rot([q.w, q.x, q.y, q.z])
    size = np.array([sphere.size.x, sphere.size.y, sphere.size.z])
    longest = turned[:, int(np.argmax(size))]
    assert abs(longest @ np.array([np.cos(0.5), np.sin(0.5), 0.0])) == pytest.approx(1.0)  # along the long axis
    assert size.max() == pytest.approx(2 * np.sqrt(CHI2_3DOF_95 * 4.0))
    assert [(p.x, p.y, p.z) for p in latest.lines[0].points] == [(1.0, 2.0, 0.3), (30.0, -5.0, 20.0)]  # the ray
    assert {kv.key: kv.value for kv in latest.metadata} == {"ping_id": "42", "sigma_m": f"{np.sqrt(5.25):.3f}"}
    assert len(decoded(fix_scene(43, 0, (0, 0, 0), np.eye(3).ravel(), (0, 0, 0), trail_s=0.0)).entities) == 1
