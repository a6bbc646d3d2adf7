"""The lost-contact failsafe: nothing heard from the support vessel over the acoustic link for too long.

A UUV working with a USV depends on it for its fixes; when the USV falls silent (out of range, a dead
modem, a dark vehicle) a survey AUV's mission safety takes an action after a timeout (REMUS's and
Hugin's "lost comms", ArduPilot's GCS failsafe): here return (to the nearest of home and the rally
points) or abort (surface where it is).

Every packet delivered to the UUV (uuv/link/rx, stamped with its delivery time) counts as contact. A
decision at control time t looks only at deliveries stamped at or before t - link_age_s: the link
publishes a delivery once its model has reached that time, which trails sim time by the lock-step
lag and the link's own horizon, so the decision is the same at the same step every run. The silence
is counted from the newest such delivery, or from the mission's first control step if none came since.
A delivery that arrives after a control step already looked past its stamp is counted late (it is
taken all the same: the silence it would have broken may already have triggered).
"""

from __future__ import annotations

import bisect

from .battery import Failsafe
from .config import AutopilotConfig


class LinkWatch:
    def __init__(self, cfg: AutopilotConfig):
        self.cfg = cfg
        self._pending: list[float] = []  # delivery stamps not yet looked at, sorted
        self.heard_s: float | None = None  # the newest delivery looked at
        self.since_s: float | None = None  # the aged time of the mission's first control step: silence counted from
        self.looked_s = float("-inf")  # the aged time of the last control step
        self.late = 0

    @property
    def enabled(self) -> bool:
        return self.cfg.link_loss_timeout_s > 0

    def on_delivery(self, rx_s: float) -> None:
        if rx_s <= self.looked_s:  # a step already looked past it
            self.late += 1
            self._heard(rx_s)
            return
        bisect.insort(self._pending, rx_s)

    def _heard(self, rx_s: float) -> None:
        self.heard_s = rx_s if self.heard_s is None else max(self.heard_s, rx_s)

    def check(self, t_s: float, in_mission: bool) -> Failsafe | None:
        """What the silence demands at control time t_s (in_mission: a mission runs, the watch counts)."""
        aged = t_s - self.cfg.link_age_s
        self.looked_s = max(self.looked_s, aged)
        k = bisect.bisect_right(self._pending, aged)
        if k:
            self._heard(self._pending[k - 1])
            del self._pending[:k]
        if not self.enabled or not in_mission:
            return None
        if self.since_s is None:
            self.since_s = aged
        last = self.since_s if self.heard_s is None else max(self.since_s, self.heard_s)
        silent_s = aged - last
        if silent_s < self.cfg.link_loss_timeout_s:
            return None
        what = "returning" if self.cfg.link_loss_action == "return" else "surfacing"
        return Failsafe(self.cfg.link_loss_action, f"no USV contact for {silent_s:.0f} s: {what}")

    def storage(self) -> dict:
        return {"heard_s": self.heard_s, "since_s": self.since_s}

    def restore(self, stored: dict) -> None:
        self.heard_s = stored.get("heard_s")
        self.since_s = stored.get("since_s")
