"""Ground-truth samples from a recording or the bus, whatever the message form.

The simulator publishes `coopnav.v1.GroundTruthSeries` (every physics step of one clock
period, packed); recordings made before it hold one `coopnav.v1.GroundTruth` per step.
`truth_samples` turns either into arrays, so readers (analysis, the link emulator, tools)
never care which; `TruthColumns` gathers a whole recording's messages into one set of arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SERIES_TYPE = "coopnav.v1.GroundTruthSeries"


@dataclass(frozen=True)
class TruthSamples:
    vehicle: str
    t_ns: np.ndarray  # (n,) sim time, ns
    position: np.ndarray  # (n, 3) map NED, m
    quat_wxyz: np.ndarray  # (n, 4) body -> map
    velocity_map: np.ndarray  # (n, 3) m/s
    current_map: np.ndarray  # (n, 3) m/s, the ocean current at the vehicle (NaN where the message has none)

    def __len__(self) -> int:
        return len(self.t_ns)


def _rows(values, width: int, n: int) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    if a.size != width * n:
        raise ValueError(f"ground truth series: {a.size} values for {n} samples of width {width}")
    return a.reshape(n, width)


def truth_samples(msg, log_time_ns: int = 0) -> TruthSamples:
    """Samples of a GroundTruthSeries or of a single GroundTruth message (older recordings)."""
    if msg.DESCRIPTOR.full_name == SERIES_TYPE:
        n = len(msg.sample_ns)
        return TruthSamples(
            msg.vehicle,
            np.asarray(msg.sample_ns, dtype=np.int64),
            _rows(msg.position_m, 3, n),
            _rows(msg.orientation_wxyz, 4, n),
            _rows(msg.velocity_map_mps, 3, n),
            _rows(msg.current_map_mps, 3, n) if len(msg.current_map_mps) else np.full((n, 3), np.nan),
        )
    p, q, v, c = msg.pose.position, msg.pose.orientation, msg.velocity_map, msg.current_map
    t = msg.header.sample_ns or msg.header.stamp_ns or log_time_ns
    return TruthSamples(
        msg.vehicle,
        np.array([t], dtype=np.int64),
        np.array([[p.x, p.y, p.z]]),
        np.array([[q.w, q.x, q.y, q.z]]),
        np.array([[v.x, v.y, v.z]]),
        np.array([[c.x, c.y, c.z]]),
    )


class TruthColumns:
    """The samples of many truth messages (one vehicle's, in order), gathered into flat lists and turned into
    arrays once. A recording holds ~55 000 series (two vehicles, 0.1 s each): truth_samples per message builds
    five small arrays each (~45 us), a list extend per field is a C loop over the repeated field."""

    def __init__(self):
        self.t_ns: list[int] = []
        self.position: list[float] = []
        self.quat_wxyz: list[float] = []
        self.velocity_map: list[float] = []
        self.current_map: list[float] = []

    def add(self, msg, log_time_ns: int = 0) -> None:
        """One GroundTruthSeries or GroundTruth; a series whose fields disagree in length raises ValueError and
        adds nothing."""
        if msg.DESCRIPTOR.full_name != SERIES_TYPE:
            s = truth_samples(msg, log_time_ns)
            self.t_ns += s.t_ns.tolist()
            self.position += s.position.ravel().tolist()
            self.quat_wxyz += s.quat_wxyz.ravel().tolist()
            self.velocity_map += s.velocity_map.ravel().tolist()
            self.current_map += s.current_map.ravel().tolist()
            return
        n = len(msg.sample_ns)
        for values, width in ((msg.position_m, 3), (msg.orientation_wxyz, 4), (msg.velocity_map_mps, 3)):
            if len(values) != width * n:
                raise ValueError(f"ground truth series: {len(values)} values for {n} samples of width {width}")
        current = msg.current_map_mps
        if len(current) not in (0, 3 * n):
            raise ValueError(f"ground truth series: {len(current)} values for {n} samples of width 3")
        self.t_ns.extend(msg.sample_ns)
        self.position.extend(msg.position_m)
        self.quat_wxyz.extend(msg.orientation_wxyz)
        self.velocity_map.extend(msg.velocity_map_mps)
        self.current_map.extend(current if len(current) else (np.nan,) * (3 * n))

    def __len__(self) -> int:
        return len(self.t_ns)

    def samples(self, vehicle: str = "") -> TruthSamples:
        return TruthSamples(
            vehicle,
            np.array(self.t_ns, dtype=np.int64),
            np.array(self.position, dtype=float).reshape(-1, 3),
            np.array(self.quat_wxyz, dtype=float).reshape(-1, 4),
            np.array(self.velocity_map, dtype=float).reshape(-1, 3),
            np.array(self.current_map, dtype=float).reshape(-1, 3),
        )
