"""USBL: the USV transceiver pings the UUV transponder; the reply arrives after the travel time.

The measurement uses the geometry at the ping time, is stamped with it (sample_ns) and is
released after the two-way acoustic travel time (+ transponder turnaround). Beyond the
maximum range there is no reply: an invalid measurement is released at the listen timeout.
Through a sound-speed profile the travel time is the straight ray's (coopnav.acoustic.sound_speed),
and the slant range is what the device makes of it with the speed it assumes: the true range
scaled by assumed speed x mean slowness along the path (exact when it assumes the harmonic mean).
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from coopnav.acoustic.sound_speed import SoundSpeedProfile
from coopnav.profiles import UsblNoise
from coopnav.schemas import msgs
from coopnav.vehicles import Mount
from services.sim.sensors.noise import mount_rotation

NAN = float("nan")


def usbl_geometry(vector_transceiver) -> tuple[float, float, float]:
    """(slant range, horizontal angle, vertical angle) of a vector in the transceiver frame."""
    x, y, z = vector_transceiver
    return math.sqrt(x * x + y * y + z * z), math.atan2(y, x), math.atan2(z, math.hypot(x, y))


class UsblModel:
    def __init__(
        self,
        transceiver: Mount,
        transponder: Mount,
        noise: UsblNoise,
        rng,
        sound_speed_mps: float,
        turnaround_s: float,
        water: SoundSpeedProfile | None = None,
        assumed_sound_speed_mps: float | None = None,
    ):
        self.tx_lever = np.asarray(transceiver.position_m, dtype=float)
        self.R_tb = mount_rotation(transceiver)
        self.tp_lever = np.asarray(transponder.position_m, dtype=float)
        self.noise = noise
        self.rng = rng
        self.c = sound_speed_mps
        self.turnaround_s = turnaround_s
        self.water = water  # None: self.c everywhere
        self.assumed_c = assumed_sound_speed_mps  # None: the path's true harmonic mean
        self.ping_id = 0
        self._pending: list[tuple[int, int, object]] = []  # (release_ns, ping_id, msg)

    def ping(self, usv, uuv, now_ns: int) -> None:
        self.ping_id += 1
        R_tm = usv.R @ self.R_tb
        tx, tp = usv.point(self.tx_lever), uuv.point(self.tp_lever)
        rel = R_tm.T @ (tp - tx)
        rng_m, h, v = usbl_geometry(rel)
        slowness = 1.0 / self.c if self.water is None else self.water.mean_slowness(float(tx[2]), float(tp[2]))
        e = self.rng.standard_normal(3)  # drawn every ping: the stream does not depend on range
        n = self.noise
        msg = msgs.UsblMeasurement(
            ping_id=self.ping_id, range_std_m=n.range_std_m, angle_std_rad=n.horizontal_angle_std_rad
        )
        msg.header.frame_id = "usv/usbl"
        msg.header.sample_ns = now_ns
        if rng_m <= n.max_range_m:
            msg.valid = True
            measured = rng_m if self.assumed_c is None else self.assumed_c * slowness * rng_m
            msg.slant_range_m = measured + e[0] * n.range_std_m
            msg.horizontal_angle_rad = math.remainder(h + e[1] * n.horizontal_angle_std_rad, 2 * math.pi)
            msg.vertical_angle_rad = v + e[2] * n.vertical_angle_std_rad
            travel = (2.0 * rng_m / self.c if self.water is None else 2.0 * rng_m * slowness) + self.turnaround_s
        else:
            msg.valid = False
            msg.slant_range_m = msg.horizontal_angle_rad = msg.vertical_angle_rad = NAN
            travel = 2.0 * n.max_range_m / self.c + self.turnaround_s
        msg.travel_time_s = travel
        heapq.heappush(self._pending, (now_ns + int(round(travel * 1e9)), self.ping_id, msg))

    def released(self, now_ns: int) -> list:
        """Measurements whose reply has arrived by now_ns (in arrival order)."""
        out = []
        while self._pending and self._pending[0][0] <= now_ns:
            out.append(heapq.heappop(self._pending)[2])
        return out
