"""Loop closures against the truth (coopnav/analysis/loop_truth.py): the measured relative pose beside the true
one at the keyframes' times, its NEES with its own information, hand-checked on a synthetic pair of visits."""

from __future__ import annotations

import numpy as np
import pytest

from coopnav import geometry, schemas
from coopnav.analysis.loop_truth import CHI2_6DOF_95, closure_error, loop_truth_stats
from coopnav.analysis.metrics import Trajectory


def straight_truth() -> Trajectory:
    """Northward at 1 m/s, 20 m down, heading north then (after 100 s) turned 90 deg: keyframes at 10 s and 150 s."""
    t = np.arange(0.0, 200.0, 0.1)
    p = np.column_stack([t, np.zeros_like(t), np.full_like(t, 20.0)])
    yaw = np.where(t < 100.0, 0.0, np.pi / 2)
    q = np.array([geometry.euler_to_quat(0.0, 0.0, y) for y in yaw])
    return Trajectory(t, p, q)


def event(target: int, source: int, T: np.ndarray, sigma_m: float, sigma_rad: float, accepted: bool = True):
    ev = schemas.msgs.LoopClosureEvent(method="terrain", target_index=target, source_index=source, accepted=accepted)
    geometry.set_vec(ev.correction.position, T[:3, 3])
    geometry.set_quat(ev.correction.orientation, geometry.rot_to_quat(T[:3, :3]))
    ev.information.extend(np.diag([sigma_rad**-2] * 3 + [sigma_m**-2] * 3).ravel().tolist())
    return ev


def submaps(**times_s):
    return [schemas.msgs.SubmapInfo(index=int(k[1:]), keyframe_ns=int(v * 1e9)) for k, v in times_s.items()]


def true_relative() -> np.ndarray:
    """Keyframe 7 (150 s: at 150 m north, facing east) in keyframe 2's frame (10 s: at 10 m, facing north)."""
    T = np.eye(4)
    T[:3, :3] = geometry.euler_to_rot(0.0, 0.0, np.pi / 2)
    T[:3, 3] = [140.0, 0.0, 0.0]
    return T


def test_a_measurement_at_the_true_relative_pose_has_no_error_and_an_offset_one_its_own():
    T_true = true_relative()
    assert closure_error(T_true, T_true) == pytest.approx(np.zeros(6), abs=1e-12)
    off = T_true.copy()
    off[:3, 3] += [0.0, 0.3, 0.0]  # measured 0.3 m east of the truth, in keyframe 2's frame
    # the error is in the measured frame: the source faces east, so the truth 0.3 m west of it is -0.3 m along its x
    e = closure_error(off, T_true)
    assert e[:3] == pytest.approx(np.zeros(3), abs=1e-12)
    assert np.linalg.norm(e[3:]) == pytest.approx(0.3) and e[3] == pytest.approx(-0.3)


def test_stats_take_the_keyframes_true_poses_and_judge_each_information():
    truth, T_true = straight_truth(), true_relative()
    off = T_true.copy()
    off[:3, 3] += [0.2, 0.0, 0.0]
    infos = submaps(k2=10.0, k7=150.0)
    events = [
        event(2, 7, T_true, sigma_m=0.1, sigma_rad=0.01),  # exact: NEES 0
        event(2, 7, off, sigma_m=0.1, sigma_rad=0.01),  # 0.2 m off with a 0.1 m sigma: NEES 4
        event(2, 7, off, sigma_m=0.05, sigma_rad=0.01),  # claims 0.05 m: NEES 16, outside the 95 % bound
        event(2, 7, off, sigma_m=0.1, sigma_rad=0.01, accepted=False),  # rejected: 0.2 m off
        event(2, 7, T_true, sigma_m=0.1, sigma_rad=0.01, accepted=False),  # rejected, never registered
        event(2, 9, T_true, sigma_m=0.1, sigma_rad=0.01),  # keyframe 9 unknown: not evaluated
    ]
    events[3].reason, events[4].reason, events[4].residual_m = "not_converged", "low_overlap", -1.0
    s = loop_truth_stats(events, infos, truth)
    assert (s["evaluated"], s["accepted"], s["rejected"], s["not_registered"]) == (5, 3, 1, 1)
    assert s["rejected_by_reason"] == {"not_converged": {"count": 1, "translation_error_median_m": pytest.approx(0.2),
                                                         "rotation_error_median_deg": pytest.approx(0.0, abs=1e-6)}}
    assert s["translation_error_median_m"] == pytest.approx(0.2, abs=1e-9)
    assert s["rotation_error_median_deg"] == pytest.approx(0.0, abs=1e-6)
    assert s["nees_mean"] == pytest.approx((0 + 4 + 16) / 3, rel=1e-6)
    assert 16 > CHI2_6DOF_95 > 4 and s["within_95_pct"] == pytest.approx(200 / 3)
    assert loop_truth_stats([], infos, truth) == {"evaluated": 0, "accepted": 0, "rejected": 0, "not_registered": 0}
