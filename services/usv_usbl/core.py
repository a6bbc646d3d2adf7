"""USBL fix core: buffers the USV pose, resolves each ping once the pose at its time is final.

Pure (no zenoh). The shell feeds GNSS antenna positions, AHRS attitudes and raw USBL
measurements with their sample times, and polls for finished fixes.

Which pose a fix uses depends on data times only, never on how the streams interleave on
arrival (they come from separate subscriptions, so their relative order is not kept):
each stream arrives in time order, so once the GNSS and the AHRS stream have each spoken
at or after the ping time (a valid sample or not), the pose at the ping is final. It is
then interpolated if both bracket the ping, else extrapolated by at most
`max_extrapolation_ns` (counted "extrapolated_pose") or the ping is dropped ("no_pose").
A fix's `ready_ns` is the data time from which it was computable: the latest of the
measurement's release and the first sample of each pose stream at or after the ping.

Which moment's pose (`compensation`): "ping", the ping time's (right for the simulator's instant
timing, the paper's), or "reception", the reply's arrival (ping + two-way travel time), when
the transceiver measured the reply's direction: a USBL on a hull that rolls and heaves in waves
must turn its angles into the map with the attitude they were measured in. The fix is then
stamped when the transponder was where it says, the reply's departure: halfway through the
travel time after the turnaround, (ping + arrival + turnaround) / 2.

Only if a pose stream stays silent (no sample at all past the ping) for `max_wait_ns` of
sim time is the ping resolved with what is there ("pose_timeout"); that fallback depends on
the clock, so it is a fault path, not the normal one.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from coopnav import geometry
from coopnav.acoustic import usbl_measurement
from services.usv_usbl.fixmodel import FixNoise, Mounts, fix_covariance, transponder_position
from services.usv_usbl.pose_buffer import SampleBuffer


@dataclass(frozen=True)
class Measurement:
    ping_id: int
    sample_ns: int  # ping time
    slant_range_m: float
    horizontal_angle_rad: float
    vertical_angle_rad: float
    released_ns: int = 0  # when the measurement was published (its stamp), sim ns
    travel_time_s: float = 0.0  # two-way: ping to the reply's arrival, s


@dataclass(frozen=True)
class Fix:
    sample_ns: int
    ping_id: int
    position: np.ndarray  # UUV transponder, map NED, m
    covariance: np.ndarray  # 3x3, m^2
    slant_range_m: float
    transceiver_position: np.ndarray  # map NED, m
    ready_ns: int  # data time from which the fix was computable, sim ns
    transceiver_rotation: np.ndarray | None = None  # the transceiver frame -> map NED, as the fix used it


class UsblCore:
    def __init__(
        self,
        mounts: Mounts,
        noise: FixNoise,
        ahrs_rotation_bs: np.ndarray | None = None,
        max_wait_ns: int = 5_000_000_000,
        max_extrapolation_ns: int = 250_000_000,
        buffer_ns: int = 10_000_000_000,
        compensation: str = "ping",
        turnaround_ns: int = 0,
    ):
        self.compensation = compensation
        self.turnaround_ns = turnaround_ns
        self.mounts = mounts
        self.noise = noise
        self.R_bs = np.eye(3) if ahrs_rotation_bs is None else np.asarray(ahrs_rotation_bs, dtype=float)
        self.max_wait_ns = max_wait_ns
        self.max_extrapolation_ns = max_extrapolation_ns
        self.gnss = SampleBuffer(buffer_ns)
        self.attitude = SampleBuffer(buffer_ns, quaternion=True)  # body -> map
        self.pending: list[Measurement] = []
        self.counters: Counter[str] = Counter()

    # ------------------------------------------------------------------ inputs
    def add_gnss(self, t_ns: int, antenna_map) -> None:
        p = np.asarray(antenna_map, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            self.counters["bad_gnss"] += 1
            self.gnss.see(t_ns)
            return
        self.gnss.add(t_ns, p)

    def gnss_invalid(self, t_ns: int) -> None:
        """A GNSS sample flagged invalid: no position, but the stream has reached t_ns."""
        self.gnss.see(t_ns)

    def add_ahrs(self, t_ns: int, q_sensor_to_map) -> None:
        q = np.asarray(q_sensor_to_map, dtype=float)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 0.5:
            self.counters["bad_ahrs"] += 1
            self.attitude.see(t_ns)
            return
        R_map_body = geometry.quat_to_rot(q / np.linalg.norm(q)) @ self.R_bs.T
        self.attitude.add(t_ns, geometry.rot_to_quat(R_map_body))

    def add_measurement(self, m: Measurement) -> None:
        if not usbl_measurement.usable(True, m.slant_range_m, m.horizontal_angle_rad, m.vertical_angle_rad):
            self.counters["bad_measurement"] += 1
            return
        self.pending.append(m)

    # ------------------------------------------------------------------ output
    def poll(self, now_ns: int | None = None) -> list[Fix]:
        """Fixes whose pose is final; `now_ns` (sim time) only drives the silent-stream fallback."""
        fixes, waiting = [], []
        for m in self.pending:
            t = self.pose_ns(m)
            if self.gnss.reached(t) and self.attitude.reached(t):
                ready = max(
                    m.released_ns, self.gnss.first_spoken_at_or_after(t), self.attitude.first_spoken_at_or_after(t)
                )
                fix = self._resolve(m, ready)
            elif now_ns is not None and now_ns - t >= self.max_wait_ns:
                self.counters["pose_timeout"] += 1
                fix = self._resolve(m, now_ns)
            else:
                waiting.append(m)
                continue
            if fix is not None:
                fixes.append(fix)
        self.pending = waiting
        self.counters["fixes"] += len(fixes)
        return fixes

    def pose_ns(self, m: Measurement) -> int:
        """When the pose the measurement is turned into the map with holds: its ping, or its reply's arrival."""
        return m.sample_ns + (int(round(m.travel_time_s * 1e9)) if self.compensation == "reception" else 0)

    def fix_ns(self, m: Measurement) -> int:
        """When the transponder was where the fix puts it: the ping time, or the reply's departure."""
        if self.compensation != "reception":
            return m.sample_ns
        return (2 * m.sample_ns + int(round(m.travel_time_s * 1e9)) + self.turnaround_ns) // 2

    def _resolve(self, m: Measurement, ready_ns: int) -> Fix | None:
        t = self.pose_ns(m)
        if self.gnss.covers(t) and self.attitude.covers(t):
            return self._fix(m, self.gnss.at(t), self.attitude.at(t), ready_ns)
        p, q = self.gnss.at(t, self.max_extrapolation_ns), self.attitude.at(t, self.max_extrapolation_ns)
        if p is None or q is None:
            self.counters["no_pose"] += 1
            return None
        self.counters["extrapolated_pose"] += 1
        return self._fix(m, p, q, ready_ns)

    def _fix(self, m: Measurement, antenna_map: np.ndarray, q_body: np.ndarray, ready_ns: int) -> Fix:
        rpy = geometry.quat_to_euler(q_body)
        args = (m.slant_range_m, m.horizontal_angle_rad, m.vertical_angle_rad)
        pos, transceiver = transponder_position(*args, antenna_map, rpy, self.mounts)
        cov = fix_covariance(*args, rpy, self.mounts, self.noise)
        R_map_transceiver = geometry.euler_to_rot(*rpy) @ self.mounts.transceiver_rotation_bT
        return Fix(self.fix_ns(m), m.ping_id, pos, cov, m.slant_range_m, transceiver, ready_ns, R_map_transceiver)
