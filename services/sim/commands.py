"""Thruster command gate: validation, rejection counting, and the command-timeout failsafe."""

from __future__ import annotations

import math

from coopnav.schemas import msgs

TOLERANCE = 1e-9  # setpoints may exceed +-1 by rounding only


class CommandGate:
    def __init__(self, vehicle: str, n_setpoints: int, timeout_s: float):
        self.vehicle = vehicle
        self.n = n_setpoints
        self.timeout_ns = int(round(timeout_s * 1e9))
        self.setpoints = [0.0] * n_setpoints
        self.last_valid_ns = 0
        self.failsafe = False
        self.accepted = 0
        self.rejected = 0
        self.last_reject_reason = ""

    def validate(self, setpoints) -> str:
        """ "" when acceptable, else the reason."""
        values = list(setpoints)
        if len(values) != self.n:
            return f"wrong_size:{len(values)}!={self.n}"
        if not all(math.isfinite(v) for v in values):
            return "not_finite"
        if any(abs(v) > 1.0 + TOLERANCE for v in values):
            return "out_of_range"
        return ""

    def offer(self, setpoints, now_ns: int):
        """Apply a command if valid. Returns a FailsafeEvent to publish (recovery), or None."""
        reason = self.validate(setpoints)
        if reason:
            self.rejected += 1
            self.last_reject_reason = reason
            return None
        self.accepted += 1
        self.last_valid_ns = now_ns
        self.setpoints = [max(-1.0, min(1.0, float(v))) for v in setpoints]
        if self.failsafe:
            self.failsafe = False
            return self.event(now_ns, active=False, reason="recovered")
        return None

    def check_timeout(self, now_ns: int):
        """Zero the thrusters when no valid command arrived for timeout_s; returns the event once."""
        if self.failsafe or now_ns - self.last_valid_ns <= self.timeout_ns:
            return None
        self.failsafe = True
        self.setpoints = [0.0] * self.n
        return self.event(now_ns, active=True, reason="command_timeout")

    def event(self, now_ns: int, active: bool, reason: str):
        msg = msgs.FailsafeEvent(
            vehicle=self.vehicle, active=active, reason=reason, rejected_commands=self.rejected
        )
        msg.header.frame_id = self.vehicle
        return msg
