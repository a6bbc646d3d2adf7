"""The USV's range beacons: where its modem transducer is, every period of data time (pure).

A beacon for time t_k = k * period is made once the GNSS and the AHRS stream have both spoken at
or after t_k (the same rule as a fix, so its content and its ready time are functions of the data,
whatever the arrival order): the transceiver position from the antenna and the attitude
interpolated at t_k, the velocity from the antenna positions over the baseline before t_k.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coopnav import geometry
from services.usv_usbl.fixmodel import Mounts, transceiver_position
from services.usv_usbl.pose_buffer import SampleBuffer


@dataclass(frozen=True)
class Beacon:
    sample_ns: int
    transceiver: np.ndarray  # map NED, m
    velocity: np.ndarray  # map north, east, m/s
    horizontal_std_m: float
    vertical_std_m: float
    ready_ns: int  # data time from which it was computable, sim ns


class BeaconSchedule:
    def __init__(self, period_ns: int, baseline_ns: int, mounts: Mounts, gnss_std_m: float,
                 gnss_vertical_std_m: float, attitude_std_rad: float):  # fmt: skip
        self.period_ns = period_ns
        self.baseline_ns = baseline_ns
        self.mounts = mounts
        lever = float(np.linalg.norm(mounts.transceiver_position_b - mounts.gnss_position_b))
        # the attitude error moves the transceiver by up to lever * sigma_attitude on each axis
        self.horizontal_std_m = math.hypot(gnss_std_m, lever * attitude_std_rad)
        self.vertical_std_m = math.hypot(gnss_vertical_std_m, lever * attitude_std_rad)
        self.next_ns = period_ns
        self.skipped = 0  # beacon times without a pose there

    def poll(self, gnss: SampleBuffer, attitude: SampleBuffer) -> list[Beacon]:
        out = []
        while gnss.reached(self.next_ns) and attitude.reached(self.next_ns):
            t = self.next_ns
            self.next_ns += self.period_ns
            p, p_before, q = gnss.at(t), gnss.at(t - self.baseline_ns), attitude.at(t)
            if p is None or p_before is None or q is None:
                self.skipped += 1
                continue
            transceiver = transceiver_position(p, geometry.quat_to_rot(q), self.mounts)
            velocity = (p[:2] - p_before[:2]) / (self.baseline_ns * 1e-9)
            ready = max(gnss.first_spoken_at_or_after(t), attitude.first_spoken_at_or_after(t))
            out.append(Beacon(t, transceiver, velocity, self.horizontal_std_m, self.vertical_std_m, ready))
        return out
