"""Rotations and frames shared by every service (numpy only, no zenoh).

Conventions (see schemas/common.proto): map = local NED, body = FRD, Hamilton
quaternions (w, x, y, z) rotating body vectors into the parent frame, Euler
angles roll/pitch/yaw in ZYX order.
"""

from __future__ import annotations

import math

import numpy as np

EARTH_RADIUS_M = 6_378_137.0
SCALAR_ROWS = 32  # rotate_by_quats: up to this many rows in plain floats (faster than numpy's calls here)


def quat_to_rot(q) -> np.ndarray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotate_by_quats(quat_wxyz: np.ndarray, v) -> np.ndarray:
    """R(q_i) v for each row q_i of an (n, 4) array of unit quaternions (w, x, y, z): quat_to_rot, vectorised.

    v + w t + u x t with t = 2 u x v, written out per component (np.cross's axis handling cost the
    link ~0.2 ms for each truth series it rotates a lever arm by, 20 a simulated second); a few rows
    in plain floats, where numpy's per-call cost outweighs the work. Both give the same bits."""
    q = np.asarray(quat_wxyz, dtype=float)
    vx, vy, vz = (float(c) for c in v)
    if len(q) <= SCALAR_ROWS:
        out = []
        for w, x, y, z in q.tolist():
            tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
            out.append((vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx)))
        return np.array(out, dtype=float).reshape(-1, 3)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    out = np.empty((len(q), 3))
    out[:, 0] = vx + w * tx + (y * tz - z * ty)
    out[:, 1] = vy + w * ty + (z * tx - x * tz)
    out[:, 2] = vz + w * tz + (x * ty - y * tx)
    return out


def rot_to_quat(R) -> np.ndarray:
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def euler_to_rot(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def rot_to_euler(R) -> tuple[float, float, float]:
    pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    return roll, pitch, yaw


def euler_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    return rot_to_quat(euler_to_rot(roll, pitch, yaw))


def quat_to_euler(q) -> tuple[float, float, float]:
    return rot_to_euler(quat_to_rot(q))


def turn_yaw(q, angle_rad: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of Rz(angle) q: the same attitude with its heading measured angle_rad further clockwise
    (NED: z is down), e.g. from grid north to true north by the meridian convergence."""
    c, s = math.cos(angle_rad / 2), math.sin(angle_rad / 2)
    w, x, y, z = (float(v) for v in q)
    return (c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w)


def skew(v) -> np.ndarray:
    x, y, z = v
    return np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def geodetic_to_ned(lat_deg: float, lon_deg: float, origin: tuple[float, float]) -> tuple[float, float]:
    """Flat-earth (local tangent plane) conversion: fine over a survey area of a few km. Services convert
    through coopnav.geoframe (this, or a survey grid's projected CRS)."""
    lat0, lon0 = origin
    north = math.radians(lat_deg - lat0) * EARTH_RADIUS_M
    east = math.radians(lon_deg - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
    return north, east


def ned_to_geodetic(north: float, east: float, origin: tuple[float, float]) -> tuple[float, float]:
    lat0, lon0 = origin
    lat = lat0 + math.degrees(north / EARTH_RADIUS_M)
    lon = lon0 + math.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    return lat, lon


# --- protobuf <-> numpy helpers (messages from coopnav.schemas) -------------------
def vec(msg) -> np.ndarray:
    return np.array([msg.x, msg.y, msg.z])


def quat(msg) -> np.ndarray:
    return np.array([msg.w, msg.x, msg.y, msg.z])


def set_vec(msg, v) -> None:
    msg.x, msg.y, msg.z = float(v[0]), float(v[1]), float(v[2])


def set_quat(msg, q) -> None:
    msg.w, msg.x, msg.y, msg.z = float(q[0]), float(q[1]), float(q[2]), float(q[3])
