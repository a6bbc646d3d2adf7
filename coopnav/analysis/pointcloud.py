"""foxglove.PointCloud (as recorded) -> numpy points, and back for tests/tools."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopnav.geometry import quat_to_rot

# foxglove PackedElementField numeric types -> numpy dtypes (little endian)
_NUMERIC = {1: "<u1", 2: "<i1", 3: "<u2", 4: "<i2", 5: "<u4", 6: "<i4", 7: "<f4", 8: "<f8"}


@dataclass
class Cloud:
    stamp_ns: int  # the cloud's own timestamp (sim time), else its log time
    frame_id: str
    position: np.ndarray  # (3,) pose of the cloud frame in frame_id
    orientation: np.ndarray  # (4,) w,x,y,z
    points: np.ndarray  # (N,3) in the cloud's own frame

    def in_parent(self) -> np.ndarray:
        """Points in frame_id (the cloud's pose applied)."""
        return self.points @ quat_to_rot(self.orientation).T + self.position


def decode_cloud(msg, log_time_ns: int) -> Cloud:
    """x, y, z of every point of a decoded foxglove.PointCloud protobuf."""
    offsets = {f.name: (f.offset, _NUMERIC.get(int(f.type))) for f in msg.fields}
    stride = msg.point_stride
    n = len(msg.data) // stride if stride else 0
    buf = np.frombuffer(msg.data, dtype=np.uint8, count=n * stride).reshape(n, stride) if n else None
    cols = []
    for axis in ("x", "y", "z"):
        off, dt = offsets.get(axis, (None, None))
        if buf is None or dt is None:
            cols.append(np.zeros(n))
            continue
        width = np.dtype(dt).itemsize
        cols.append(np.ascontiguousarray(buf[:, off : off + width]).view(dt).reshape(n).astype(float))
    pts = np.column_stack(cols) if n else np.zeros((0, 3))
    pose = msg.pose
    has_pose = msg.HasField("pose")
    pos = np.array([pose.position.x, pose.position.y, pose.position.z]) if has_pose else np.zeros(3)
    q = np.array([pose.orientation.w, pose.orientation.x, pose.orientation.y, pose.orientation.z])
    if not has_pose or not np.any(q):
        q = np.array([1.0, 0.0, 0.0, 0.0])
    ts = msg.timestamp.seconds * 1_000_000_000 + msg.timestamp.nanos if msg.HasField("timestamp") else 0
    return Cloud(
        ts or log_time_ns, msg.frame_id, pos, q / np.linalg.norm(q), pts[np.all(np.isfinite(pts), axis=1)]
    )


def encode_cloud(
    points: np.ndarray, frame_id: str, stamp_ns: int, position=(0, 0, 0), orientation=(1, 0, 0, 0)
):
    """A foxglove.PointCloud (float32 x, y, z) with the given pose (for tests and tools)."""
    import foxglove.messages as fm

    from coopnav.foxglove_parts import stamp

    pts = np.asarray(points, dtype="<f4").reshape(-1, 3)
    fields = [
        fm.PackedElementField(name=a, offset=4 * i, type=fm.PackedElementFieldNumericType.Float32)
        for i, a in enumerate("xyz")
    ]
    w, x, y, z = orientation
    return fm.PointCloud(
        timestamp=stamp(stamp_ns),
        frame_id=frame_id,
        pose=fm.Pose(
            position=fm.Vector3(x=position[0], y=position[1], z=position[2]),
            orientation=fm.Quaternion(x=x, y=y, z=z, w=w),
        ),
        point_stride=12,
        fields=fields,
        data=pts.tobytes(),
    )
