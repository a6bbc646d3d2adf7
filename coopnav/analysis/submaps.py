"""Optimised submaps: recorded submap clouds re-anchored on the final keyframe poses.

A submap moves rigidly with its keyframe. uuv_nav publishes each submap as a
foxglove.PointCloud in frame "map" whose pose is the keyframe's pose and whose
points are in the keyframe frame; a cloud with an identity pose is taken to hold
map-frame points, brought into the keyframe frame with the SubmapInfo's keyframe
pose. Either way the points leave through the keyframe's FINAL optimised pose,
giving the map the graph ends with. A cloud is matched to its submap by the
SubmapInfo published with it, else by the keyframe nearest its timestamp.
"""

from __future__ import annotations

import numpy as np

from coopnav.analysis.consistency import inverse_transform, transform
from coopnav.analysis.run_data import MethodData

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
        if dt < best_dt or (
            dt == best_dt and best is not None and _pose_gap(cloud, info) < _pose_gap(cloud, best)
        ):
            best, best_dt = info, dt
    return best if best_dt <= PAIR_TOLERANCE_NS else None


def _pose_gap(cloud, info) -> float:
    return float(np.linalg.norm(_pose(info.keyframe_pose)[0] - cloud.position))


def _has_pose(cloud) -> bool:
    return bool(np.any(np.abs(cloud.position) > 1e-9) or abs(abs(cloud.orientation[0]) - 1.0) > 1e-12)


def _nearest_keyframe(m: MethodData, stamp_ns: int) -> int | None:
    if not len(m.keyframes):
        return None
    k = int(np.argmin(np.abs(m.keyframes.t - stamp_ns * 1e-9)))
    return (
        int(m.keyframe_index[k])
        if abs(m.keyframes.t[k] - stamp_ns * 1e-9) * 1e9 <= PAIR_TOLERANCE_NS
        else None
    )


def optimized_submaps(m: MethodData) -> dict[int, np.ndarray]:
    """Submap index -> its points in the map frame at the final optimised keyframe pose."""
    final = {int(i): (m.keyframes.p[k], m.keyframes.q[k]) for k, i in enumerate(m.keyframe_index)}
    out: dict[int, np.ndarray] = {}
    for cloud in m.clouds:
        if len(cloud.points) == 0:
            continue
        info = _pair(cloud, m.submap_infos)
        index = int(info.index) if info is not None else _nearest_keyframe(m, cloud.stamp_ns)
        if index is None:
            continue
        if _has_pose(cloud):  # points in the keyframe frame, placed by the keyframe pose (uuv_nav)
            pts_kf, anchor = cloud.points, (cloud.position, cloud.orientation)
        elif info is not None:  # map-frame points: take them into the keyframe frame
            anchor = _pose(info.keyframe_pose)
            pts_kf = inverse_transform(cloud.points, *anchor)
        else:
            continue
        pos, q = final.get(index, anchor)
        out[index] = transform(pts_kf, pos, q)  # the latest cloud of a submap wins
    return out
