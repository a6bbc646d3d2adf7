"""Waypoint sequencing with LOS guidance along the legs of the active mission.

A waypoint with a hold time (MAV_CMD_NAV_WAYPOINT param1) is reported reached on arrival, then held
for that long in sim time: no surge, the course it arrived on, its depth or altitude (at the surface:
GNSS, so the INS learns its biases before a dive); the next leg starts where it ends."""

from __future__ import annotations

from dataclasses import dataclass, field

from coopnav.control import LosResult, leg_reached, los_guidance

from .mission_server import Waypoint


@dataclass
class GuidanceOutput:
    course_rad: float
    speed_mps: float
    vertical: str  # "depth" | "altitude"
    vertical_m: float
    los: LosResult
    reached: list[int] = field(default_factory=list)  # mission item seqs reached on this update
    done: bool = False


class MissionExecutor:
    """Follows waypoints in order; the first leg starts where the vehicle is when started."""

    def __init__(self, waypoints: list[Waypoint], start_ne, lookahead_m: float, default_radius_m: float,
                 default_speed_mps: float, first: int = 0):  # fmt: skip
        self.waypoints = waypoints
        self.lookahead_m = lookahead_m
        self.default_radius_m = default_radius_m
        self.default_speed_mps = default_speed_mps
        self.index = max(0, min(first, len(waypoints)))
        self.leg_start = tuple(start_ne)
        self.done = self.index >= len(waypoints)
        self.hold_until_s: float | None = None  # holding at waypoints[index] (reached) until this sim time
        self.hold_course = 0.0

    @property
    def current(self) -> Waypoint | None:
        return None if self.done else self.waypoints[self.index]

    def _radius(self, wp: Waypoint) -> float:
        return wp.radius_m if wp.radius_m > 0 else self.default_radius_m

    def update(self, pos_ne, t_s: float = 0.0) -> GuidanceOutput | None:
        if self.done:
            return None
        reached: list[int] = []
        while True:
            wp = self.waypoints[self.index]
            if self.hold_until_s is not None:
                los = los_guidance(self.leg_start, (wp.north_m, wp.east_m), pos_ne, self.lookahead_m)
                if t_s < self.hold_until_s:
                    return GuidanceOutput(self.hold_course, 0.0, wp.vertical, wp.value_m, los, reached)
                self.hold_until_s = None
                if self._advance():
                    return GuidanceOutput(los.course_rad, 0.0, wp.vertical, wp.value_m, los, reached, True)
                continue
            los = los_guidance(self.leg_start, (wp.north_m, wp.east_m), pos_ne, self.lookahead_m)
            if not leg_reached(los, self._radius(wp)):
                break
            reached.append(wp.seq)
            self.leg_start = (wp.north_m, wp.east_m)
            if wp.hold_s > 0:
                self.hold_until_s, self.hold_course = t_s + wp.hold_s, los.course_rad
                continue
            if self._advance():
                return GuidanceOutput(los.course_rad, 0.0, wp.vertical, wp.value_m, los, reached, True)
        speed = wp.speed_mps if wp.speed_mps > 0 else self.default_speed_mps
        return GuidanceOutput(los.course_rad, speed, wp.vertical, wp.value_m, los, reached)

    def resume_hold(self, hold_until_s: float | None, course_rad: float) -> None:
        """A restarted autopilot: holding at the current waypoint until hold_until_s (None: not holding)."""
        self.hold_until_s, self.hold_course = hold_until_s, course_rad

    def _advance(self) -> bool:
        """On to the next waypoint; True when that was the last."""
        self.index += 1
        self.done = self.index >= len(self.waypoints)
        return self.done
