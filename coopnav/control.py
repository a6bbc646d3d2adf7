"""Guidance and control building blocks shared by the UUV autopilot and the USV follower.

Pure functions/classes on plain floats (map frame NED, angles in rad, times in s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from coopnav.geometry import wrap_angle


@dataclass
class Pid:
    """PID with derivative on the measurement (or a supplied rate) and clamped integral."""

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    out_min: float = -1.0
    out_max: float = 1.0
    i_limit: float = 1.0  # bound on ki * integral, in output units
    integral: float = 0.0

    @classmethod
    def of(cls, gains) -> Pid:
        """From a config's gains (kp, ki, kd, i_limit), output in [-1, 1]."""
        pid = cls(0.0)
        pid.retune(gains)
        return pid

    def retune(self, gains) -> None:
        """The gains again (a ground station set one: MAVLink parameters); the integral is kept."""
        self.kp, self.ki, self.kd, self.i_limit = gains.kp, gains.ki, gains.kd, gains.i_limit

    def reset(self) -> None:
        self.integral = 0.0

    def step(self, error: float, dt: float, rate: float = 0.0) -> float:
        """error = setpoint - measurement; rate = d(measurement)/dt (damps, no derivative kick)."""
        if not (math.isfinite(error) and math.isfinite(rate)) or dt <= 0:
            return 0.0
        p = self.kp * error
        d = -self.kd * rate
        out = p + self.ki * self.integral + d
        # Integrate only when not saturated in the direction of the error (anti-windup).
        if self.ki > 0 and not ((out >= self.out_max and error > 0) or (out <= self.out_min and error < 0)):
            self.integral += error * dt
            lim = self.i_limit / self.ki
            self.integral = max(-lim, min(lim, self.integral))
        out = p + self.ki * self.integral + d
        return max(self.out_min, min(self.out_max, out))


@dataclass(frozen=True)
class LosResult:
    course_rad: float  # desired course over ground
    cross_track_m: float  # signed, positive = to starboard (east of a northbound leg)
    along_track_m: float  # from the leg start
    leg_length_m: float
    distance_to_wp_m: float


def los_guidance(start: tuple[float, float], end: tuple[float, float], pos: tuple[float, float], lookahead_m: float):
    """Lookahead-based line-of-sight guidance along the leg start -> end (Fossen).

    course = alpha - atan(e / lookahead): steers back onto the line with a lookahead
    distance that sets how hard it converges.
    """
    dn, de = end[0] - start[0], end[1] - start[1]
    length = math.hypot(dn, de)
    to_wp = math.hypot(end[0] - pos[0], end[1] - pos[1])
    if length < 1e-6:
        course = math.atan2(end[1] - pos[1], end[0] - pos[0])
        return LosResult(course, 0.0, 0.0, 0.0, to_wp)
    alpha = math.atan2(de, dn)
    rn, re = pos[0] - start[0], pos[1] - start[1]
    along = rn * math.cos(alpha) + re * math.sin(alpha)
    cross = -rn * math.sin(alpha) + re * math.cos(alpha)
    course = wrap_angle(alpha - math.atan2(cross, lookahead_m))
    return LosResult(course, cross, along, length, to_wp)


def leg_reached(los: LosResult, radius_m: float) -> bool:
    """Within the acceptance circle, or past the end of the leg."""
    return los.distance_to_wp_m <= radius_m or los.along_track_m >= los.leg_length_m


def heading_error(desired: float, actual: float) -> float:
    return wrap_angle(desired - actual)


def mix_differential(surge: float, yaw: float) -> tuple[float, float]:
    """Port/starboard thrust for a surge and a yaw demand in [-1, 1].

    A positive yaw demand turns to starboard (port thruster pushes more). The yaw
    share is kept when saturating, so steering authority survives full throttle.
    """
    yaw = max(-1.0, min(1.0, yaw))
    surge = max(-1.0 + abs(yaw), min(1.0 - abs(yaw), surge))
    return surge + yaw, surge - yaw


def slew(current: float, target: float, max_rate: float, dt: float) -> float:
    """Move `current` towards `target` by at most max_rate * dt (smooth setpoints)."""
    step = max_rate * dt
    return current + max(-step, min(step, target - current))
