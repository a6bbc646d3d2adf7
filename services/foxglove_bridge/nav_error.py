"""Each navigation estimate's error against ground truth, live (pure: a part of the bridge's view, no I/O).

The simulator's truth for the UUV (sim/truth/uuv, every physics step in a series per clock period) and each
method's pose (uuv/nav/<method>/pose) come in any order: a pose waits until truth covers its sample time, then
its error is the estimate minus truth interpolated there (position linearly, heading along the shorter way). A
pose older than the truth kept (`keep_s`) or of a time truth skipped is counted (`no_truth`), not shown.
"""

from __future__ import annotations

import bisect
import math
from collections import deque

import numpy as np

from coopnav import schemas
from coopnav.geometry import quat, quat_to_euler, wrap_angle
from coopnav.truth import TruthSamples

POSE_PREFIX, POSE_SUFFIX = "uuv/nav/", "/pose"
TRUTH_KEY = "sim/truth/uuv"
ERROR_TYPE = "coopnav.v1.NavError"


def _sample_ns(pose) -> int:
    return pose.header.sample_ns or pose.header.stamp_ns


def error_key(method: str) -> str:
    return f"live/uuv/nav/{method}/error"


class LiveErrors:
    def __init__(self, keep_s: float = 10.0):
        self.keep_ns = round(keep_s * 1e9)
        self._t: deque[int] = deque()  # truth sample times, increasing
        self._ned: deque[np.ndarray] = deque()
        self._yaw: deque[float] = deque()
        self._waiting: list = []  # NavPoses truth does not cover yet, in arrival order
        self.no_truth = 0

    @staticmethod
    def wants(key: str) -> bool:
        return key == TRUTH_KEY or (key.startswith(POSE_PREFIX) and key.endswith(POSE_SUFFIX))

    def on_truth(self, samples: TruthSamples) -> list[tuple[str, object]]:
        """New truth: the errors of the poses it covers, as (key, NavError)."""
        for t, ned, q in zip(samples.t_ns.tolist(), samples.position, samples.quat_wxyz, strict=True):
            if not self._t or t > self._t[-1]:
                self._t.append(t)
                self._ned.append(ned)
                self._yaw.append(quat_to_euler(q)[2])
        while self._t and self._t[0] < self._t[-1] - self.keep_ns:
            self._t.popleft()
            self._ned.popleft()
            self._yaw.popleft()
        if not self._t:
            return []
        end = self._t[-1]
        covered = [p for p in self._waiting if _sample_ns(p) <= end]
        self._waiting = [p for p in self._waiting if _sample_ns(p) > end]
        return [e for e in map(self._error, covered) if e is not None]

    def on_pose(self, pose) -> list[tuple[str, object]]:
        """A method's NavPose: its error now if truth covers it, else later."""
        if self._t and _sample_ns(pose) <= self._t[-1]:
            error = self._error(pose)
            return [error] if error is not None else []
        self._waiting.append(pose)
        if len(self._waiting) > 200:  # no truth comes (a replay without it): keep the newest
            self._waiting.pop(0)
            self.no_truth += 1
        return []

    def _truth_at(self, t_ns: int) -> tuple[np.ndarray, float] | None:
        i = bisect.bisect_left(self._t, t_ns)
        if i == len(self._t) or (i == 0 and self._t[0] != t_ns):
            return None  # older than the truth kept
        if self._t[i] == t_ns:
            return self._ned[i], self._yaw[i]
        t0, t1 = self._t[i - 1], self._t[i]
        f = (t_ns - t0) / (t1 - t0)
        yaw = self._yaw[i - 1] + f * wrap_angle(self._yaw[i] - self._yaw[i - 1])
        return self._ned[i - 1] + f * (self._ned[i] - self._ned[i - 1]), yaw

    def _error(self, pose) -> tuple[str, object] | None:
        t = _sample_ns(pose)
        truth = self._truth_at(t)
        if truth is None:
            self.no_truth += 1
            return None
        ned, yaw = truth
        p = pose.pose.position
        d = np.array([p.x, p.y, p.z]) - ned
        msg = schemas.msgs.NavError(method=pose.method, horizontal_m=math.hypot(d[0], d[1]))
        msg.header.stamp_ns = msg.header.sample_ns = t
        msg.header.frame_id = "map"
        msg.position_error.x, msg.position_error.y, msg.position_error.z = (float(v) for v in d)
        msg.yaw_error_rad = wrap_angle(quat_to_euler(quat(pose.pose.orientation))[2] - yaw)
        if len(pose.covariance) == 36:
            cov = np.array(pose.covariance).reshape(6, 6)[:2, :2]
            if np.all(np.isfinite(cov)) and np.linalg.det(cov) > 0:
                msg.horizontal_sigma_m = math.sqrt(cov[0, 0] + cov[1, 1])
                msg.horizontal_nees = float(d[:2] @ np.linalg.solve(cov, d[:2]))
        return error_key(pose.method), msg
