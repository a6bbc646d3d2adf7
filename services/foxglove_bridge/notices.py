"""What the viewer should hear about at once (pure): a vehicle's failsafe and a process that crashed, was lost or
was given up on become Foxglove status notices (the server's `status` operation: a banner in the app) beside
their messages on sys/events and <vehicle>/failsafe. A vehicle's command timeout before its first command (every
run's start: commands act from `sim.command_arm_s`) is not news: its failsafes count from its first recovery."""

from __future__ import annotations

FAILSAFE_KEYS = ("uuv/failsafe", "usv/failsafe")
EVENTS_KEY = "sys/events"
EVENT_LEVELS = {"crash": "warning", "lost": "warning", "give_up": "error", "rejoined": "info"}


class Notices:
    def __init__(self):
        self._commanded: set[str] = set()  # vehicles whose commands have come (a failsafe recovered)

    @staticmethod
    def wants(key: str) -> bool:
        return key == EVENTS_KEY or key in FAILSAFE_KEYS

    def notice(self, key: str, msg) -> tuple[str, str] | None:
        """(level "info" | "warning" | "error", text) for a FailsafeEvent or SupervisorEvent worth one, else None."""
        t = f"{msg.header.stamp_ns / 1e9:.1f} s"
        if key in FAILSAFE_KEYS:
            vehicle = key.split("/", 1)[0]
            if msg.reason == "battery_cutoff":
                return "error", f"{t}: {vehicle.upper()} battery cut off: the vehicle is dark"
            commanded = vehicle in self._commanded
            if not msg.active:
                self._commanded.add(vehicle)
            if not commanded:
                return None
            if msg.active:
                return "warning", f"{t}: {vehicle.upper()} failsafe ({msg.reason}): thrusters zeroed"
            return "info", f"{t}: {vehicle.upper()} failsafe cleared ({msg.reason})"
        level = EVENT_LEVELS.get(msg.event)
        if level is None:
            return None
        detail = f": {msg.detail}" if msg.detail else ""
        code = f" (exit {msg.exit_code})" if msg.event == "crash" else ""
        return level, f"{t}: {msg.node} {msg.event.replace('_', ' ')}{code}{detail}"
