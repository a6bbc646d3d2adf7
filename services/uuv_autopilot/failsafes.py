"""The autopilot's failsafes (a mixin of AutopilotCore): the battery's (battery.py) and lost contact with the USV
(link_watch.py), each deciding at a control step on data aged by a fixed time, and what they do: abort (surface
and hold where it is) or return to the nearest of home and the rally points."""

from __future__ import annotations

import math

from coopnav import telemetry
from coopnav.mavlink import mavlink2 as mav2

from .battery import Failsafe
from .control import NavState
from .home import nearest_return_point


class AutopilotFailsafes:
    def on_battery(self, sample, t_s: float) -> bool:
        """The battery monitor's sample stamped t_s (telemetry; and the battery failsafes, battery.py); False
        (not taken) when a value is not finite. One that comes after the control step it was due at is acted on
        at the next (counted in battery_late: that step then depends on arrival, not on the data)."""
        if not telemetry.battery_usable(sample):
            return False
        if self.last_t is not None and t_s + self.cfg.battery_age_s < self.last_t:
            self.battery_late += 1
        self.battery = sample
        self.watch.add(sample, t_s)
        return True

    def on_link_delivery(self, rx_s: float) -> None:
        """A packet from the USV delivered at rx_s (uuv/link/rx): contact (link_watch.py)."""
        self.link_watch.on_delivery(rx_s)

    def _link_failsafe(self, nav: NavState, t_s: float, events: list) -> None:
        """link_watch.py: return or abort from a mission or a pause once the USV has been silent too long."""
        fs = self.link_watch.check(t_s, self.mode in ("mission", "hold"))
        if fs is not None and self.mode in ("mission", "hold"):
            self._act_on(fs, nav, "link", events)

    def _battery_failsafe(self, nav: NavState, t_s: float, events: list) -> None:
        """battery.py: abort from a mission, a pause or the way home; return home from a mission or a pause."""
        back = speed = None  # the way back's length and speed over ground, where a battery return may start
        if self.mode in ("mission", "hold") and (self.cfg.battery_return_pct or self.cfg.battery_return_reserve_pct):
            pos = (nav.north, nav.east)
            point = nearest_return_point(pos, self.home_ne, self.server.rally_ne)[0]
            back = math.dist(pos, point)
            speed = self.watch.ground_speed((point[0] - pos[0], point[1] - pos[1]), nav.current)
        fs = self.watch.check(t_s, self.mode == "mission", back, nav.depth, speed)
        if fs is None or self.mode not in ("mission", "hold", "return") or (fs.action, self.mode) == ("return", "return"):
            return
        self._act_on(fs, nav, "battery", events)

    def _act_on(self, fs: Failsafe, nav: NavState, reason: str, events: list) -> None:
        """A failsafe's action: abort (surface and hold here) or return for `reason`; its STATUSTEXT."""
        if fs.action == "abort":
            self._abort_here(nav)
        else:
            self._start_return(nav, reason)
        events.append(self.mav.statustext_encode(mav2.MAV_SEVERITY_CRITICAL, fs.text.encode()))
