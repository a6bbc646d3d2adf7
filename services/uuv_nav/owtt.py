"""One-way travel time (OWTT) ranges from the USV's beacon packets (coopnav.acoustic.usv_beacon).

The UUV's modem and the USV's share a synchronized clock: a delivered packet carries when its
signal left the USV's transducer (`emitted_ns`) and when it first reached the UUV's modem
(`arrival_ns`). The range is sound_speed * (arrival - emitted) (with a sound-speed profile, its harmonic
mean between the two depths), measured at the arrival time,
from the USV transducer where the beacon puts it at the emission (its reported position carried on
by its reported velocity) to the UUV's transponder (the modem's transducer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coopnav.acoustic import usv_beacon

from .config import OwttConfig


@dataclass(frozen=True)
class OwttRange:
    arrival_ns: int  # when the range holds (the UUV end), sim ns
    emitted_ns: int
    range_m: float
    range_std_m: float  # the timing alone
    usv_position: np.ndarray  # map NED, m: the USV transducer at the emission
    usv_covariance: np.ndarray  # 3x3, m^2


def range_from_packet(msg, cfg: OwttConfig, uuv_depth_m: float = 0.0) -> OwttRange | str:
    """The range a delivered usv_beacon AcousticPacket gives, or why it gives none (a counter name).
    uuv_depth_m (the UUV's depth estimate) places the ray in a sound-speed profile."""
    if not msg.arrival_ns or not msg.emitted_ns or msg.arrival_ns <= msg.emitted_ns:
        return "owtt_untimed"  # a link without synchronized clocks, or a scripted fake link
    try:
        beacon = usv_beacon.decode(msg.payload)
    except ValueError:
        return "rejected:usv_beacon"
    travel_s = (msg.arrival_ns - msg.emitted_ns) * 1e-9
    if travel_s > cfg.max_travel_s:
        return "owtt_too_far"
    p = np.array(beacon.position_at(msg.emitted_ns))
    h, v = beacon.horizontal_std_m, beacon.vertical_std_m
    if not (np.all(np.isfinite(p)) and math.isfinite(h) and math.isfinite(v)):
        return "rejected:usv_beacon"
    cov = np.diag([h * h, h * h, v * v])
    profile = cfg.sound_speed_model
    c = cfg.sound_speed_mps if profile is None else profile.harmonic_mean_speed(float(p[2]), uuv_depth_m)
    return OwttRange(int(msg.arrival_ns), int(msg.emitted_ns), c * travel_s, c * cfg.toa_std_s, p, cov)
