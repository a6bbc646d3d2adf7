"""Home and the way back to it (mode "return": MAV_CMD_NAV_RETURN_TO_LAUNCH, a mission's last item, the battery).

Home is a point on the sea surface of the map: where the vehicle was at its first control step after
arming (as ArduPilot sets home at arming), or what MAV_CMD_DO_SET_HOME gave. A return goes to the nearest
of home and the rally points (MAV_MISSION_TYPE_RALLY, as ArduPilot's RTL) from where it begins. The way
there is an LOS leg at return_speed_mps, at return_depth_m (0: on the surface, where
the GNSS bounds the INS drift; deeper, never closer than min_altitude_m to the seafloor the DVL sees);
within the acceptance radius the vehicle surfaces and holds there, as after its mission. A mission's return
item is done once the vehicle is there and on the surface (shallower than SURFACED_M).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from coopnav.control import leg_reached, los_guidance

from .config import AutopilotConfig
from .control import SURFACED_M, NavState, UuvController


def nearest_return_point(pos_ne, home_ne, rally_ne) -> tuple[tuple[float, float], str]:
    """The nearest of home and the rally points from pos_ne, and its name ("home", "rally point k")."""
    candidates = [(tuple(home_ne), "home")] + [(tuple(p), f"rally point {k}") for k, p in enumerate(rally_ne)]
    return min(candidates, key=lambda c: math.dist(pos_ne, c[0]))


@dataclass
class HomeReturn:
    target_ne: tuple[float, float]  # where it returns to: home or a rally point, map north, east, m
    start_ne: tuple[float, float]  # where the return began: the leg's start
    reason: str  # "command" | "mission" | "battery" | "link"
    seq: int = -1  # the mission's return item (reason "mission"), else -1
    arrived: bool = False
    home_ns: int = 0  # sample time of the control step that found it there on the surface (0: not yet)
    target: str = "home"  # "home" | "rally point k"
    resume_seq: int = -1  # the mission item it was heading for when the return began (-1: none): where a switch
    # back to the mission mode goes on from

    def storage(self) -> dict:
        return asdict(self)

    @classmethod
    def restore(cls, stored: dict) -> HomeReturn:
        """From storage() (a file of an older autopilot has no resume_seq)."""
        return cls(tuple(stored["target_ne"]), tuple(stored["start_ne"]), str(stored["reason"]), int(stored["seq"]),
                   bool(stored["arrived"]), int(stored["home_ns"]), str(stored["target"]),
                   int(stored.get("resume_seq", -1)))  # fmt: skip


def return_step(cfg: AutopilotConfig, ctrl: UuvController, ret: HomeReturn, nav: NavState, dt: float,
                altitude_m: float | None) -> tuple[list[float], bool]:  # fmt: skip
    """Thruster setpoints on the way back, and whether its point was reached at this step."""
    pos = (nav.north, nav.east)
    los = los_guidance(ret.start_ne, ret.target_ne, pos, cfg.lookahead_m)
    arrived_now = not ret.arrived and leg_reached(los, cfg.acceptance_radius_m)
    ret.arrived = ret.arrived or arrived_now
    if ret.arrived:  # surface and hold at home
        to_target = los_guidance(pos, ret.target_ne, pos, 1.0)
        course = to_target.course_rad if to_target.distance_to_wp_m > cfg.hold_radius_m else None
        return ctrl.surface(nav, dt, ret.target_ne, course), arrived_now
    if cfg.return_depth_m > 0:
        depth = cfg.return_depth_m
        if altitude_m is not None:  # the altitude floor, as in altitude mode
            depth = min(depth, nav.depth + altitude_m - cfg.min_altitude_m)
        return ctrl.step(nav, dt, los.course_rad, cfg.return_speed, max(0.0, depth)), False
    setpoints = ctrl.step(nav, dt, los.course_rad, cfg.return_speed, 0.0)
    setpoints[2] = cfg.surface_heave if nav.depth > SURFACED_M else 0.0  # up, then float: the depth loop off
    return setpoints, False
