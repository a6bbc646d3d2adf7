"""Loop closures against the truth: each registration's measured relative pose beside the true one, and whether
the information it came with believes its error (pure numpy, from the recording alone).

A LoopClosureEvent carries T_target_source, the pose of the newer keyframe's frame in the older one's, and its 6x6
information (rotation first, as GTSAM's Pose3 tangent; registration.py: the point-to-plane Hessian). The truth's
body poses at the two keyframes' times give the true T_target_source. The error, in the measured frame and GTSAM's
order, is e = [rotvec(R_m^T R_t), R_m^T (p_t - p_m)], and NEES = e^T I e: 6 on average, and within chi-square's 95 %
bound 95 % of the time, if the information is right. Larger says the graph trusts its loop closures more than
their errors deserve, smaller that it trusts them less. The rejected attempts' errors, by the gate that turned them
away, say whether the gates kept good closures out.
"""

from __future__ import annotations

import numpy as np

from coopnav import geometry
from coopnav.analysis.metrics import Trajectory, interp_positions, slerp_quats
from services.uuv_nav.lie import so3_log

CHI2_6DOF_95 = 12.591587243743977  # 95 % quantile of chi-square, 6 degrees of freedom


def true_poses(truth: Trajectory, t_s: np.ndarray) -> np.ndarray:
    """(N,4,4) true body -> map poses at times t_s (inside the truth's span)."""
    p, q = interp_positions(truth, t_s), slerp_quats(truth, t_s)
    T = np.tile(np.eye(4), (len(t_s), 1, 1))
    for k in range(len(t_s)):
        T[k, :3, :3], T[k, :3, 3] = geometry.quat_to_rot(q[k]), p[k]
    return T


def closure_error(T_measured: np.ndarray, T_true: np.ndarray) -> np.ndarray:
    """[rotation vector (rad), translation (m)] of the true relative pose in the measured one's frame."""
    R_m, R_t = T_measured[:3, :3], T_true[:3, :3]
    rotation = so3_log(R_m.T @ R_t)
    return np.concatenate([rotation, R_m.T @ (T_true[:3, 3] - T_measured[:3, 3])])


def closure_errors(events: list, submap_infos: list, truth: Trajectory) -> list[tuple[object, np.ndarray]]:
    """(event, error) of each loop closure whose two keyframes have a time inside the truth's span."""
    keyframe_s = {s.index: s.keyframe_ns * 1e-9 for s in submap_infos}
    if len(truth) < 2:
        return []
    out = []
    for ev in events:
        times = [keyframe_s.get(ev.target_index), keyframe_s.get(ev.source_index)]
        if None in times or not all(truth.t[0] <= t <= truth.t[-1] for t in times):
            continue
        T_target, T_source = true_poses(truth, np.array(times))
        T_true = np.linalg.inv(T_target) @ T_source
        T_meas = np.eye(4)
        T_meas[:3, :3] = geometry.quat_to_rot(geometry.quat(ev.correction.orientation))
        T_meas[:3, 3] = geometry.vec(ev.correction.position)
        out.append((ev, closure_error(T_meas, T_true)))
    return out


def _nees(ev, error: np.ndarray) -> float:
    info = np.asarray(ev.information, dtype=float)
    return float(error @ info.reshape(6, 6) @ error) if info.size == 36 else float("nan")


def loop_truth_stats(events: list, submap_infos: list, truth: Trajectory) -> dict:
    """The accepted loop closures' errors against the truth (median and p95, m and deg) and their NEES with their own
    information (mean: 6 if believable; share within the 95 % bound); the rejected ones' median errors by reason, those
    never registered (residual_m < 0: no overlap to align) left out, so a gate that turned good ones away shows."""
    errors = closure_errors(events, submap_infos, truth)
    accepted = [(ev, e) for ev, e in errors if ev.accepted]
    rejected = [(ev, e) for ev, e in errors if not ev.accepted and ev.residual_m >= 0]
    out: dict = {"evaluated": len(errors), "accepted": len(accepted), "rejected": len(rejected),
                 "not_registered": sum(1 for ev, _ in errors if not ev.accepted and ev.residual_m < 0)}  # fmt: skip
    if accepted:
        trans, rot_deg = _norms(accepted)
        nees = np.array([_nees(ev, e) for ev, e in accepted])
        known = nees[np.isfinite(nees)]  # events recorded without an information matrix have none
        out.update(
            translation_error_median_m=float(np.median(trans)), translation_error_p95_m=float(np.percentile(trans, 95)),
            rotation_error_median_deg=float(np.median(rot_deg)), rotation_error_p95_deg=float(np.percentile(rot_deg, 95)),
            nees_mean=float(np.mean(known)) if len(known) else float("nan"),
            nees_median=float(np.median(known)) if len(known) else float("nan"),
            within_95_pct=float(100.0 * np.mean(known <= CHI2_6DOF_95)) if len(known) else float("nan"),
        )  # fmt: skip
    reasons: dict[str, dict] = {}
    for reason in sorted({ev.reason for ev, _ in rejected}):
        trans, rot_deg = _norms([(ev, e) for ev, e in rejected if ev.reason == reason])
        reasons[reason] = {"count": len(trans), "translation_error_median_m": float(np.median(trans)),
                           "rotation_error_median_deg": float(np.median(rot_deg))}  # fmt: skip
    if reasons:
        out["rejected_by_reason"] = reasons
    return out


def _norms(pairs: list) -> tuple[np.ndarray, np.ndarray]:
    """Translation error norms (m) and rotation error angles (deg) of (event, error) pairs."""
    return (np.array([np.linalg.norm(e[3:]) for _, e in pairs]),
            np.degrees([np.linalg.norm(e[:3]) for _, e in pairs]))  # fmt: skip
