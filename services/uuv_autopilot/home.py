"""Home and the way back to it (mode "return": MAV_CMD_NAV_RETURN_TO_LAUNCH, a mission's last item, the battery).

Home is a point on the sea surface of the map: where the vehicle was at its first control step after
arming (as ArduPilot sets home at arming), or what MAV_CMD_DO_SET_HOME gave. The way home is an LOS leg
from where the return began to home at return_speed_mps, at return_depth_m (0: on the surface, where
the GNSS bounds the INS drift; deeper, never closer than min_altitude_m to the seafloor the DVL sees);
within the acceptance radius the vehicle surfaces and holds there, as after its mission. A mission's return
item is done once the vehicle is home and on the surface (shallower than SURFACED_M).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from coopnav.control import leg_reached, los_guidance

from .config import AutopilotConfig
from .control import SURFACED_M, NavState, UuvController


@dataclass
class HomeReturn:
    home_ne: tuple[float, float]  # map north, east, m
    start_ne: tuple[float, float]  # where the return began: the leg's start
    reason: str  # "command" | "mission" | "battery"
    seq: int = -1  # the mission's return item (reason "mission"), else -1
    arrived: bool = False
    home_ns: int = 0  # sample time of the control step that found it home on the surface (0: not yet)

    def storage(self) -> dict:
        return asdict(self)

    @classmethod
    def restore(cls, stored: dict) -> HomeReturn:
        return cls(tuple(stored["home_ne"]), tuple(stored["start_ne"]), str(stored["reason"]), int(stored["seq"]),
                   bool(stored["arrived"]), int(stored.get("home_ns", 0)))  # fmt: skip


def return_step(cfg: AutopilotConfig, ctrl: UuvController, ret: HomeReturn, nav: NavState, dt: float,
                altitude_m: float | None) -> tuple[list[float], bool]:  # fmt: skip
    """Thruster setpoints on the way home, and whether home was reached at this step."""
    pos = (nav.north, nav.east)
    los = los_guidance(ret.start_ne, ret.home_ne, pos, cfg.lookahead_m)
    arrived_now = not ret.arrived and leg_reached(los, cfg.acceptance_radius_m)
    ret.arrived = ret.arrived or arrived_now
    if ret.arrived:  # surface and hold at home
        to_home = los_guidance(pos, ret.home_ne, pos, 1.0)
        course = to_home.course_rad if to_home.distance_to_wp_m > cfg.hold_radius_m else None
        return ctrl.surface(nav, dt, ret.home_ne, course), arrived_now
    if cfg.return_depth_m > 0:
        depth = cfg.return_depth_m
        if altitude_m is not None:  # the altitude floor, as in altitude mode
            depth = min(depth, nav.depth + altitude_m - cfg.min_altitude_m)
        return ctrl.step(nav, dt, los.course_rad, cfg.return_speed, max(0.0, depth)), False
    setpoints = ctrl.step(nav, dt, los.course_rad, cfg.return_speed, 0.0)
    setpoints[2] = cfg.surface_heave if nav.depth > SURFACED_M else 0.0  # up, then float: the depth loop off
    return setpoints, False
