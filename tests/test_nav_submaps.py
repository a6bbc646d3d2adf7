"""MBES pings -> submaps: geometry, edge trimming, keyframe frame, pose interpolation."""

from __future__ import annotations

import math

import numpy as np

from coopnav.vehicles import Mount, UuvGeometry
from services.uuv_nav.config import SubmapConfig
from services.uuv_nav.history import PoseHistory
from services.uuv_nav.lie import inv, pose, so3_exp
from services.uuv_nav.submaps import PingProjector, SubmapBuilder, voxel_filter

GEO = UuvGeometry(mbes=Mount(position_m=(0.45, 0.0, 0.1)))


def flat_ping(T_map_body, seafloor_z=50.0, n=101, half=math.pi / 3):
    """Exact ranges of a fan onto a flat seafloor at depth seafloor_z."""
    a = np.linspace(-half, half, n)
    o = T_map_body[:3, :3] @ np.array(GEO.mbes.position_m) + T_map_body[:3, 3]
    d = np.stack([np.zeros(n), np.sin(a), np.cos(a)], 1) @ T_map_body[:3, :3].T
    return a, (seafloor_z - o[2]) / d[:, 2]


def test_ping_points_lie_on_the_seafloor_and_edges_are_trimmed():
    cfg = SubmapConfig(trim_edge_fraction=0.1, voxel_size_m=0.01)
    T = pose(so3_exp([0.05, -0.03, 0.7]), [10.0, -5.0, 20.0])
    a, r = flat_ping(T)
    r[50] = math.nan
    proj = PingProjector(cfg, GEO)
    p_b = proj.body_points(a, r, 200.0)
    assert len(p_b) == 101 - 2 * 10 - 1  # 10 beams trimmed per edge, one NaN
    assert proj.rejected_beams == 1
    p_m = p_b @ T[:3, :3].T + T[:3, 3]
    assert np.allclose(p_m[:, 2], 50.0, atol=1e-9)
    angle_limit = PingProjector(SubmapConfig(trim_edge_fraction=0.0, max_beam_angle_deg=30.0), GEO)
    kept = angle_limit.body_points(a, r, 200.0)
    assert len(kept) == int(np.sum(np.abs(a) <= math.radians(30.0))) - 1


def test_submap_in_keyframe_frame_moves_rigidly_with_its_keyframe():
    b = SubmapBuilder(SubmapConfig(trim_edge_fraction=0.0, voxel_size_m=0.05), GEO)
    b.start(0)
    poses = [pose(so3_exp([0, 0, 0.01 * k]), [k * 0.2, 0.01 * k, 20.0]) for k in range(100)]
    for T in poses:
        b.add_ping(T, *flat_ping(T), 200.0)
    T_kf = poses[-1]
    sm = b.close(1, 20_000_000_000, T_kf)
    assert sm.num_pings == 100 and sm.points.dtype == np.float32
    world = sm.points @ T_kf[:3, :3].T + T_kf[:3, 3]
    assert np.allclose(world[:, 2], 50.0, atol=1e-3)
    # Move the keyframe (graph correction): the whole submap follows rigidly.
    corr = pose(so3_exp([0, 0, 0.2]), [3.0, -2.0, 0.5])
    T_new = corr @ T_kf
    moved = sm.points @ T_new[:3, :3].T + T_new[:3, 3]
    assert np.allclose(moved, world @ corr[:3, :3].T + corr[:3, 3], atol=1e-3)
    assert np.allclose(sm.centroid_map(T_new), moved.mean(0), atol=1e-3)
    assert b.num_pings == 0 and b.t_start_ns == 20_000_000_000  # the next submap starts at the keyframe


def test_ping_pose_is_interpolated_at_the_ping_time():
    h = PoseHistory()
    T0, T1 = pose(np.eye(3), [0, 0, 20]), pose(so3_exp([0, 0, 0.1]), [1.0, 0, 20])
    h.start_epoch(0, T0)
    h.record(0, T0, np.zeros((6, 6)))
    h.record(50_000_000, T1, np.eye(6) * 1e-4)
    mid = h.pose_at(25_000_000)
    assert np.allclose(mid[:3, 3], [0.5, 0, 20]) and np.allclose(mid[:3, :3], so3_exp([0, 0, 0.05]))
    T12, S12 = h.relative(25_000_000, 50_000_000)
    assert np.allclose(T12, inv(mid) @ T1) and np.all(np.linalg.eigvalsh(S12) > 0)


def test_voxel_filter_bounds_points():
    pts = np.random.default_rng(0).uniform(0, 10, (20000, 3))
    out = voxel_filter(pts, 1.0)
    assert len(out) <= 1000 and np.all(out >= 0) and np.all(out <= 10)


def test_voxel_filter_equals_row_unique_grouping():
    """The packed-key grouping gives exactly the voxel means of np.unique(axis=0), in the same order."""
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(5000, 3)) * [40.0, 40.0, 3.0] + [-1200.0, 300.0, 45.0]
    pts = np.concatenate([pts, pts[:500] + 1e-3])  # several points per voxel
    ijk = np.floor(pts / 0.5).astype(np.int64)
    _, inverse, counts = np.unique(ijk, axis=0, return_inverse=True, return_counts=True)
    expected = np.stack([np.bincount(inverse.reshape(-1), weights=pts[:, k]) for k in range(3)], 1) / counts[:, None]
    assert np.array_equal(voxel_filter(pts, 0.5), expected)
