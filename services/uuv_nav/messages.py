"""Core results -> coopnav.v1 / foxglove messages (the forms published by uuv_nav)."""

from __future__ import annotations

import math

import foxglove.messages as fm
import numpy as np

from coopnav.foxglove_parts import color, point, stamp
from coopnav.schemas import msgs

# The keys uuv_nav subscribes and the NavCore.handle kind each one feeds (the service, the
# replay/tuning tools and the benchmarks all feed the core through this one table).
INPUTS = {
    "uuv/sensors/ahrs": "ahrs",
    "uuv/sensors/dvl": "dvl",
    "uuv/sensors/depth": "depth",
    "uuv/sensors/gnss": "gnss",
    "uuv/sensors/mbes": "mbes",
    "uuv/link/rx": "link",
    "uuv/link/horizon": "link_horizon",  # deliveries complete up to through_ns (ordered_inputs = "all")
}
LINK_INPUTS = ("uuv/link/rx", "uuv/link/horizon")
# What it publishes ({instance}: the method's instance name); the table is in services/uuv_nav/README.md.
POSE, KEYFRAMES, LOOPS, USBL, RANGES, SUBMAPS, VIZ_POSE, VIZ_SUBMAP, VIZ_LOOPS = (
    "uuv/nav/{instance}/pose", "uuv/nav/{instance}/keyframes", "uuv/nav/{instance}/loop_closures",
    "uuv/nav/{instance}/usbl_factors", "uuv/nav/{instance}/range_factors", "uuv/nav/{instance}/submaps",
    "uuv/nav/{instance}/viz/pose", "uuv/nav/{instance}/viz/submap", "uuv/nav/{instance}/viz/loops",
)
LOOP_ACCEPTED_COLOR = (0.2, 0.85, 0.3, 1.0)  # (r, g, b, a)
LOOP_REJECTED_COLOR = (0.95, 0.2, 0.15, 0.6)
LOOP_REJECTED_SHOWN_S = 30.0  # an accepted closure's line stays; a rejected one's this long


def inputs_for(method: str) -> dict[str, str]:
    """The INPUTS a method uses: only coop takes USBL fixes (the others would only count them)."""
    return {k: v for k, v in INPUTS.items() if method == "coop" or k not in LINK_INPUTS}


def _rot_to_quat(R) -> tuple[float, float, float, float]:
    """coopnav.geometry.rot_to_quat on Python floats (it runs for every published pose)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    tr = r00 + r11 + r22
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = (0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s)
    elif r00 > r11 and r00 > r22:
        s = math.sqrt(1.0 + r00 - r11 - r22) * 2
        q = ((r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s)
    elif r11 > r22:
        s = math.sqrt(1.0 + r11 - r00 - r22) * 2
        q = ((r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s)
    else:
        s = math.sqrt(1.0 + r22 - r00 - r11) * 2
        q = ((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0:
        n = -n
    return q[0] / n, q[1] / n, q[2] / n, q[3] / n


def set_pose(msg, T: np.ndarray) -> None:
    p = msg.position
    p.x, p.y, p.z = T[:3, 3].tolist()
    o = msg.orientation
    o.w, o.x, o.y, o.z = _rot_to_quat(T[:3, :3])


_J_NAVPOSE = np.zeros((6, 6))
_J_NAVPOSE[3:6, 0:3] = np.eye(3)


def xi_to_navpose_cov(T: np.ndarray, S_xi: np.ndarray) -> np.ndarray:
    """[phi, rho(body)] covariance -> NavPose order [x, y, z (map), roll, pitch, yaw (body)]."""
    J = _J_NAVPOSE.copy()
    J[0:3, 3:6] = T[:3, :3]
    return J @ S_xi @ J.T


def nav_pose(method: str, t_ns: int, T: np.ndarray, cov_navpose: np.ndarray, v_body, w_body, lock: bool,
             current: tuple[np.ndarray, np.ndarray] | None = None):
    """current: (north, east m/s; its 2x2 covariance) of a filter with the current states (InsEkf.current())."""
    m = msgs.NavPose(method=method, bottom_lock=lock)
    m.header.sample_ns = t_ns
    m.header.frame_id = "map"
    set_pose(m.pose, T)
    vb, wb = m.velocity_body, m.angular_velocity_body
    vb.x, vb.y, vb.z = np.asarray(v_body, dtype=float).tolist()
    wb.x, wb.y, wb.z = np.asarray(w_body, dtype=float).tolist()
    m.covariance.extend(np.asarray(cov_navpose, dtype=float).reshape(-1).tolist())
    if current is not None:
        c, S = current
        m.current.x, m.current.y = float(c[0]), float(c[1])
        m.current_covariance.extend(S.reshape(-1).tolist())
    return m


def _fx_pose(T: np.ndarray) -> fm.Pose:
    q = _rot_to_quat(T[:3, :3])
    p = T[:3, 3].tolist()
    return fm.Pose(
        position=fm.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=fm.Quaternion(x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0])),
    )


def viz_pose(t_ns: int, T: np.ndarray) -> fm.PoseInFrame:
    return fm.PoseInFrame(timestamp=stamp(t_ns), frame_id="map", pose=_fx_pose(T))


def viz_cloud(t_ns: int, T_keyframe: np.ndarray, points_local: np.ndarray) -> fm.PointCloud:
    """Submap points in its keyframe frame, placed by the keyframe's (optimised) pose."""
    pts = np.ascontiguousarray(points_local, dtype="<f4")
    fields = [fm.PackedElementField(name=n, offset=4 * i, type=fm.PackedElementFieldNumericType.Float32)
              for i, n in enumerate("xyz")]
    return fm.PointCloud(timestamp=stamp(t_ns), frame_id="map", pose=_fx_pose(T_keyframe), point_stride=12,
                         fields=fields, data=pts.tobytes())


def viz_loops(t_ns: int, drawn: list[tuple[object, np.ndarray, np.ndarray]], index_offset: int = 0) -> fm.SceneUpdate:
    """The registrations tried for one keyframe as lines between the two keyframes' positions as the graph had them
    then, (attempt, T_target, T_source) each: entity "loop/<target>/<source>", green accepted (kept), red rejected
    (shown LOOP_REJECTED_SHOWN_S)."""
    entities = []
    for a, T_target, T_source in drawn:
        ends = [point(T[:3, 3]) for T in (T_target, T_source)]
        entities.append(fm.SceneEntity(
            timestamp=stamp(t_ns), frame_id="map", id=f"loop/{a.target + index_offset}/{a.source + index_offset}",
            lifetime=fm.Duration.from_secs(0.0 if a.accepted else LOOP_REJECTED_SHOWN_S), frame_locked=False,
            metadata=[fm.KeyValuePair(key="reason", value=a.reason)],
            lines=[fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=3.0 if a.accepted else 1.5,
                                    scale_invariant=True, points=ends,
                                    color=color(LOOP_ACCEPTED_COLOR if a.accepted else LOOP_REJECTED_COLOR))],
        ))  # fmt: skip
    return fm.SceneUpdate(entities=entities)


def loop_event(method: str, a, backend: str, index_offset: int = 0):
    """index_offset: added to the submap numbers (NavCore.index_offset)."""
    m = msgs.LoopClosureEvent(
        method=method, source_index=a.source + index_offset, target_index=a.target + index_offset,
        accepted=a.accepted, reason=a.reason,
        backend=backend, overlap=a.overlap, residual_m=a.residual_m if np.isfinite(a.residual_m) else -1.0,
        prior_mahalanobis=a.mahalanobis if np.isfinite(a.mahalanobis) else -1.0, time_ms=a.time_ms,
    )
    set_pose(m.correction, a.T)
    m.information.extend(np.asarray(a.information, dtype=float).reshape(-1).tolist())
    return m
