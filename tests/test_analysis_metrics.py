"""ATE / PE / map consistency against hand-computed values on synthetic trajectories."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopnav.analysis.consistency import consistency_error, terrain_error
from coopnav.analysis.metrics import (
    Trajectory,
    error_series,
    slerp_quats,
    trajectory_metrics,
)
from coopnav.geometry import euler_to_quat, quat_to_euler
from coopnav.schemas import msgs


def _traj(t, p, yaw=None):
    t = np.asarray(t, float)
    yaw = np.zeros(len(t)) if yaw is None else yaw
    return Trajectory(t, np.asarray(p, float), np.array([euler_to_quat(0, 0, y) for y in yaw]))


def _straight_truth():
    """UUV going north at 2 m/s for 10 s, sampled at 10 Hz, at 30 m depth."""
    t = np.arange(0, 10.001, 0.1)
    return _traj(t, np.column_stack([2 * t, 0 * t, 30 + 0 * t]))


def test_ate_pe_final_and_max_match_hand_computation():
    truth = _straight_truth()
    # keyframes at t = 0, 2.55, 5, 10 (2.55 lies between truth samples: truth there is x = 5.1)
    kf_t = [0.0, 2.55, 5.0, 10.0]
    offsets = np.array([[0, 0, 0], [3, 4, 0], [0, 0, 2], [6, 8, 0]], float)  # errors 0, 5, 2, 10 m
    est = _traj(
        kf_t, np.column_stack([2 * np.array(kf_t), 0 * np.array(kf_t), 30 + 0 * np.array(kf_t)]) + offsets
    )
    m, s = trajectory_metrics(est, truth)
    assert s.error_m == pytest.approx([0, 5, 2, 10])
    assert m["ate_rmse_m"] == pytest.approx(math.sqrt((0 + 25 + 4 + 100) / 4))
    assert m["ate_eq5_unnormalised_m"] == pytest.approx(math.sqrt(129))
    # distance traveled 0, 5.1, 10, 20 m; PE skips the origin (d < 1 m)
    assert s.distance_m == pytest.approx([0, 5.1, 10, 20])
    assert m["mean_pe_pct"] == pytest.approx(np.mean([5 / 5.1 * 100, 2 / 10 * 100, 10 / 20 * 100]))
    assert m["final_error_m"] == pytest.approx(10) and m["final_pe_pct"] == pytest.approx(50)
    assert m["max_error_m"] == pytest.approx(10)
    assert m["distance_m"] == pytest.approx(20)
    assert s.cumulative_ate_rmse() == pytest.approx(
        [0, math.sqrt(25 / 2), math.sqrt(29 / 3), math.sqrt(129 / 4)]
    )


def test_distance_follows_the_true_path_not_the_straight_line():
    t = np.arange(0, 4.0001, 1.0)  # north 10 m, east 10 m, back south 10 m, ...
    p = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0], [0, 0, 0]], float)
    truth = _traj(t, p)
    s = error_series(_traj([4.0], [[3.0, 4.0, 0.0]]), truth)
    assert s.distance_m == pytest.approx([40.0])  # back at the start after 40 m
    assert s.pe_pct == pytest.approx([5 / 40 * 100])


def test_keyframes_outside_ground_truth_are_excluded_not_extrapolated():
    truth = _straight_truth()
    est = _traj([-1.0, 5.0, 11.0], [[0, 0, 30], [10, 1, 30], [22, 0, 30]])
    m, s = trajectory_metrics(est, truth)
    assert m["keyframes_evaluated"] == 1 and m["keyframes_outside_truth"] == 2
    assert m["ate_rmse_m"] == pytest.approx(1.0)


def test_slerp_halfway_between_headings():
    truth = _traj([0.0, 1.0], [[0, 0, 0], [1, 0, 0]], yaw=[0.0, math.pi / 2])
    q = slerp_quats(truth, np.array([0.5, 0.25]))
    assert quat_to_euler(q[0])[2] == pytest.approx(math.pi / 4)
    assert quat_to_euler(q[1])[2] == pytest.approx(math.pi / 8)


def _patch(n0, e0, size, depth, step=0.25):
    n, e = np.meshgrid(np.arange(n0, n0 + size, step), np.arange(e0, e0 + size, step), indexing="ij")
    return np.column_stack([n.ravel(), e.ravel(), np.full(n.size, depth)])


def test_consistency_is_the_rms_height_disagreement_where_submaps_overlap():
    a = _patch(0, 0, 10, 50.0)
    b = _patch(5, 0, 10, 50.5)  # overlaps a on north 5..10, 0.5 m deeper
    c = _patch(100, 100, 10, 70.0)  # overlaps nothing
    out = consistency_error([a, b, c], cell_m=1.0)
    assert out["overlap_cells"] == 5 * 10
    assert out["rms_m"] == pytest.approx(0.5) and out["mean_abs_m"] == pytest.approx(0.5)
    # three-way overlap: pair differences 0.5, 1.0, 0.5 -> rms sqrt((0.25 + 1 + 0.25) / 3)
    d = _patch(5, 0, 10, 51.0)
    out3 = consistency_error([a, b, d], cell_m=1.0)
    assert out3["rms_m"] == pytest.approx(math.sqrt(((0.25 + 1 + 0.25) * 50 + 0.25 * 50) / (3 * 50 + 50)))


def test_consistency_without_overlap_reports_no_number():
    out = consistency_error([_patch(0, 0, 5, 50), _patch(20, 0, 5, 50)])
    assert out["overlap_cells"] == 0 and math.isnan(out["rms_m"])


def test_terrain_error_against_the_true_grid():
    g = msgs.TerrainGrid(rows=3, cols=3, cell_size_m=10.0, origin_north_m=0.0, origin_east_m=0.0)
    g.depth_m.extend([40, 40, 40, 50, 50, 50, 60, 60, 60])  # depth grows northwards 1 m per metre
    pts = np.array([[5.0, 5.0, 45.0], [15.0, 12.0, 56.0]])  # on the terrain, and 1 m too deep
    out = terrain_error([pts], g)
    assert out["points"] == 2
    assert out["rms_m"] == pytest.approx(math.sqrt(0.5)) and out["mean_m"] == pytest.approx(0.5)


def test_unique_rows_are_numpys_row_wise_unique():
    from coopnav.unique_rows import unique_rows

    rng = np.random.default_rng(1)
    for n, d, high in ((1, 2, 40), (7, 2, 40), (2500, 2, 40), (2500, 3, 9), (50, 3, 2**40)):  # the last: no packed key
        ij = rng.integers(-high, high, (n, d))
        cells, inverse, counts = unique_rows(ij)
        want_cells, want_inverse, want_counts = np.unique(ij, axis=0, return_inverse=True, return_counts=True)
        assert np.array_equal(cells, want_cells) and np.array_equal(inverse, want_inverse.ravel())
        assert np.array_equal(counts, want_counts)
