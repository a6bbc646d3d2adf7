"""Optimised submaps: recorded submap clouds re-anchored on the final keyframe poses.

A submap moves rigidly with its keyframe. Each recorded foxglove.PointCloud is
paired with the SubmapInfo published with it (index and the keyframe pose at that
moment); its points are taken into the keyframe frame with that pose and back out
with the keyframe's final optimised pose, giving the map the graph ends with.
"""

from __future__ import annotations

import numpy as np

from coopnav.analysis.consistency import inverse_transform, transform
from coopnav.analysis.reader import MethodData

PAIR_TOLERANCE_NS = 1_000_000_000  # a cloud and its SubmapInfo are published within 1 s


def _pose(p) -> tuple[np.ndarray, np.ndarray]:
    return (
        np.array([p.position.x, p.position.y, p.position.z]),
        np.array([p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z]),
    )


def _pair(cloud, infos: list) -> object | None:
    best, best_dt = None, PAIR_TOLERANCE_NS + 1
    for info in infos:
        dt = min(abs(int(info.header.stamp_ns) - cloud.stamp_ns), abs(int(info.keyframe_ns) - cloud.stamp_ns))
        if dt < best_dt:
            best, best_dt = info, dt
    return best if best_dt <= PAIR_TOLERANCE_NS else None


def optimized_submaps(m: MethodData) -> dict[int, np.ndarray]:
    """Submap index -> its points in the map frame at the final optimised keyframe pose."""
    final = {int(i): (m.keyframes.p[k], m.keyframes.q[k]) for k, i in enumerate(m.keyframe_index)}
    infos = m.submap_infos
    out: dict[int, np.ndarray] = {}
    for cloud in m.clouds:
        info = _pair(cloud, infos)
        if info is None or len(cloud.points) == 0:
            continue
        kf_pos, kf_q = _pose(info.keyframe_pose)
        if cloud.frame_id == "map":  # points in map at publish time -> keyframe frame
            pts_kf = inverse_transform(cloud.in_parent(), kf_pos, kf_q)
        else:  # already in the keyframe's own frame
            pts_kf = cloud.in_parent()
        pos, q = final.get(int(info.index), (kf_pos, kf_q))
        out[int(info.index)] = transform(pts_kf, pos, q)  # the latest cloud of a submap wins
    return out
