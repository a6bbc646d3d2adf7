"""USBL: the USV transceiver pings the UUV transponder; the reply arrives after the travel time.

Two timings (sensors.usbl_timing). "instant" (the paper's, the default): the measurement uses
the geometry at the ping time, is stamped with it (sample_ns) and is released after the two-way
acoustic travel time (+ transponder turnaround). "acoustic": each leg takes its time while both
vehicles move on: the interrogation reaches the transponder where the UUV is then, the reply
leaves after the turnaround from where the UUV is then, and reaches the transceiver where the
USV is at that later moment, which measures its direction in the attitude it has then (a USV
rolling in waves turns its receiver while the reply is under way); the range is the two-way
time's (the legs' mean). Still stamped with the ping time and carrying the travel time, so a
USBL processing knows when the reply arrived. Each stage is read at the first physics step at
or after its moment and moved back to it along the body's velocity and rotation rate (first
order: the steps are 20 ms). The transceiver's true frame is its mount turned by a mounting error
(sensors.usbl_misalignment_rpy_rad, _std_rad), which the USBL processing does not know. Beyond the maximum range there is no reply: an invalid measurement
is released at the listen timeout.
Through a sound-speed profile the travel time is the straight ray's (coopnav.acoustic.sound_speed),
and the slant range is what the device makes of it with the speed it assumes: the true range
scaled by assumed speed x mean slowness along the path (exact when it assumes the harmonic mean).
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from coopnav.acoustic.sound_speed import SoundSpeedProfile
from coopnav.geometry import euler_to_rot
from coopnav.profiles import UsblNoise
from coopnav.schemas import msgs
from coopnav.vehicles import Mount
from services.sim.sensors.noise import mount_rotation, stream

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
        timing: str = "instant",
        misalignment_rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ):
        self.tx_lever = np.asarray(transceiver.position_m, dtype=float)
        # The transceiver's true frame: the mount turned by its mounting error (which the processing does not know).
        self.R_tb = mount_rotation(transceiver) @ euler_to_rot(*misalignment_rpy_rad)
        self.tp_lever = np.asarray(transponder.position_m, dtype=float)
        self.noise = noise
        self.rng = rng
        self.c = sound_speed_mps
        self.turnaround_s = turnaround_s
        self.water = water  # None: self.c everywhere
        self.assumed_c = assumed_sound_speed_mps  # None: the path's true harmonic mean
        self.timing = timing
        self.ping_id = 0
        self._pending: list[tuple[int, int, object]] = []  # (release_ns, ping_id, msg)
        self._legs: list[tuple[int, int, int, _Leg]] = []  # acoustic timing: (due ns, ping id, stage, the ping's leg)

    def ping(self, usv, uuv, now_ns: int) -> None:
        if self.timing == "acoustic":
            self._interrogate(usv, uuv, now_ns)
            return
        self.ping_id += 1
        R_tm = usv.R @ self.R_tb
        tx, tp = usv.point(self.tx_lever), uuv.point(self.tp_lever)
        rel = R_tm.T @ (tp - tx)
        rng_m, h, v = usbl_geometry(rel)
        slowness = 1.0 / self.c if self.water is None else self.water.mean_slowness(float(tx[2]), float(tp[2]))
        leg = _Leg(self.ping_id, now_ns, self.rng.standard_normal(3))  # drawn every ping: the stream does not depend on range
        if rng_m > self.noise.max_range_m:
            self._release_invalid(leg)
            return
        measured = rng_m if self.assumed_c is None else self.assumed_c * slowness * rng_m
        travel = (2.0 * rng_m / self.c if self.water is None else 2.0 * rng_m * slowness) + self.turnaround_s
        heapq.heappush(self._pending, (now_ns + int(round(travel * 1e9)), self.ping_id, self._reply(leg, measured, h, v, travel)))

    def released(self, now_ns: int, usv=None, uuv=None) -> list:
        """Measurements whose reply has arrived by now_ns (in arrival order). Acoustic timing reads the bodies'
        states (usv, uuv: their .state) at each stage due by now."""
        while self._legs and self._legs[0][0] <= now_ns:
            due_ns, _, stage, leg = heapq.heappop(self._legs)
            if stage == REPLY:
                self._reply_leaves(leg, uuv.state, usv.state, due_ns, now_ns)
            else:
                self._arrive(leg, usv.state, due_ns, now_ns)
        out = []
        while self._pending and self._pending[0][0] <= now_ns:
            out.append(heapq.heappop(self._pending)[2])
        return out

    # ------------------------------------------------------------------ acoustic timing
    def _slowness(self, z0: float, z1: float) -> float:
        return 1.0 / self.c if self.water is None else self.water.mean_slowness(z0, z1)

    def _interrogate(self, usv, uuv, now_ns: int) -> None:
        """The ping leaves the transceiver; it reaches the transponder after its leg's time, once the UUV has
        moved on (one fixed-point step along the UUV's velocity: millimetres at a metre per second)."""
        self.ping_id += 1
        e = self.rng.standard_normal(3)  # drawn every ping, as the instant timing does
        tx0, tp0 = usv.point(self.tx_lever), uuv.point(self.tp_lever)
        slowness = self._slowness(float(tx0[2]), float(tp0[2]))
        out_s = float(np.linalg.norm(tp0 - tx0)) * slowness
        out_s = float(np.linalg.norm(tp0 + uuv.point_velocity(self.tp_lever) * out_s - tx0)) * slowness
        leg = _Leg(self.ping_id, now_ns, e)
        if out_s / slowness > self.noise.max_range_m:  # no reply: the listen timeout
            self._release_invalid(leg)
            return
        reply_ns = now_ns + int(round((out_s + self.turnaround_s) * 1e9))
        heapq.heappush(self._legs, (reply_ns, self.ping_id, REPLY, leg))

    def _reply_leaves(self, leg: _Leg, uuv, usv, reply_ns: int, now_ns: int) -> None:
        """The transponder's reply leaves from where the UUV is at reply_ns; it reaches the transceiver after
        the back leg's time."""
        back = (reply_ns - now_ns) * 1e-9  # <= 0: from this step back to the reply's moment
        leg.transponder = uuv.point(self.tp_lever) + uuv.point_velocity(self.tp_lever) * back
        tx = usv.point(self.tx_lever) + usv.point_velocity(self.tx_lever) * back
        slowness = self._slowness(float(tx[2]), float(leg.transponder[2]))
        back_s = float(np.linalg.norm(leg.transponder - tx)) * slowness
        tx_later = tx + usv.point_velocity(self.tx_lever) * back_s
        back_s = float(np.linalg.norm(leg.transponder - tx_later)) * slowness
        leg.slowness = slowness
        heapq.heappush(self._legs, (reply_ns + int(round(back_s * 1e9)), leg.ping_id, ARRIVAL, leg))

    def _arrive(self, leg: _Leg, usv, arrival_ns: int, now_ns: int) -> None:
        """The reply reaches the transceiver: its direction in the transceiver's attitude at arrival_ns, the
        range from the two-way time with the turnaround taken off."""
        back = (arrival_ns - now_ns) * 1e-9
        tx = usv.point(self.tx_lever) + usv.point_velocity(self.tx_lever) * back
        wx, wy, wz = usv.omega_body * back  # the body's rotation over `back`, first order
        R = usv.R @ np.array([[1.0, -wz, wy], [wz, 1.0, -wx], [-wy, wx, 1.0]])
        _, h, v = usbl_geometry((R @ self.R_tb).T @ (leg.transponder - tx))
        travel_s = (arrival_ns - leg.ping_ns) * 1e-9
        speed = 1.0 / leg.slowness if self.assumed_c is None else self.assumed_c
        measured = speed * (travel_s - self.turnaround_s) / 2.0
        heapq.heappush(self._pending, (arrival_ns, leg.ping_id, self._reply(leg, measured, h, v, travel_s)))

    def _reply(self, leg: _Leg, range_m: float, h: float, v: float, travel_s: float):
        """The measurement of an answered ping: its true range and angles with the ping's noise."""
        n, e = self.noise, leg.noise
        msg = self._message(leg)
        msg.valid = True
        msg.slant_range_m = range_m + e[0] * n.range_std_m
        msg.horizontal_angle_rad = math.remainder(h + e[1] * n.horizontal_angle_std_rad, 2 * math.pi)
        msg.vertical_angle_rad = v + e[2] * n.vertical_angle_std_rad
        msg.travel_time_s = travel_s
        return msg

    def _release_invalid(self, leg: _Leg) -> None:
        msg = self._message(leg)
        msg.valid = False
        msg.slant_range_m = msg.horizontal_angle_rad = msg.vertical_angle_rad = NAN
        msg.travel_time_s = 2.0 * self.noise.max_range_m / self.c + self.turnaround_s
        heapq.heappush(self._pending, (leg.ping_ns + int(round(msg.travel_time_s * 1e9)), leg.ping_id, msg))

    def _message(self, leg: _Leg):
        n = self.noise
        msg = msgs.UsblMeasurement(ping_id=leg.ping_id, range_std_m=n.range_std_m, angle_std_rad=n.horizontal_angle_std_rad)
        msg.header.frame_id = "usv/usbl"
        msg.header.sample_ns = leg.ping_ns
        return msg


REPLY, ARRIVAL = 0, 1  # the stages of a ping under acoustic timing


class _Leg:
    """One ping: its id, time and noise draws (under acoustic timing, also between its stages)."""

    def __init__(self, ping_id: int, ping_ns: int, noise: np.ndarray):
        self.ping_id, self.ping_ns, self.noise = ping_id, ping_ns, noise
        self.transponder = np.zeros(3)  # map, where the reply left from
        self.slowness = 0.0  # s/m along the back leg


def usbl_misalignment(sensors, seed: int) -> tuple[float, float, float]:
    """The USBL transceiver's true mounting error this run (roll, pitch, yaw rad): the configured one plus, with
    usbl_misalignment_std_rad, a draw from its own stream (every other stream unchanged)."""
    fixed = tuple(float(a) for a in sensors.usbl_misalignment_rpy_rad)
    if sensors.usbl_misalignment_std_rad <= 0:
        return fixed
    drawn = stream(seed, "usv/usbl/misalignment").normal(0.0, sensors.usbl_misalignment_std_rad, 3)
    return tuple(float(a + d) for a, d in zip(fixed, drawn, strict=True))
