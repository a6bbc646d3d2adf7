"""Thruster command gate: validation, rejection counting, and the command-timeout failsafe.

An unstamped command (`offer`) acts from the next step and its age is measured in sim time;
a stamped one (`apply`, chosen by services.sim.actuation) is aged against the applicable
horizon H, so the failsafe fires when the newest command that may act is older than
`timeout_s` — never just because the vehicle's data horizon lags (surfaced UUV).
"""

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
        self.aged_on_horizon = False  # last_valid_ns is a sample time (stamped command)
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

    def check(self, setpoints) -> bool:
        """Validate, counting a rejection; True when acceptable."""
        reason = self.validate(setpoints)
        if reason:
            self.rejected += 1
            self.last_reject_reason = reason
        return not reason

    def offer(self, setpoints, now_ns: int):
        """Apply an unstamped command if valid. Returns a FailsafeEvent to publish (recovery), or None."""
        if not self.check(setpoints):
            return None
        return self._set(setpoints, now_ns, aged_on_horizon=False)

    def apply(self, setpoints, sample_ns: int, now_ns: int):
        """Apply a validated stamped command computed from data at sample_ns."""
        return self._set(setpoints, sample_ns, aged_on_horizon=True, now_ns=now_ns)

    def _set(self, setpoints, ref_ns: int, aged_on_horizon: bool, now_ns: int | None = None):
        self.accepted += 1
        self.last_valid_ns, self.aged_on_horizon = ref_ns, aged_on_horizon
        self.setpoints = [max(-1.0, min(1.0, float(v))) for v in setpoints]
        now_ns = ref_ns if now_ns is None else now_ns
        if self.failsafe:
            self.failsafe = False
            return self.event(now_ns, active=False, reason="recovered")
        return None

    def check_timeout(self, now_ns: int, horizon_ns: int | None = None):
        """Zero the thrusters when the valid command is older than timeout_s; returns the event once."""
        ref_now = horizon_ns if self.aged_on_horizon and horizon_ns is not None else now_ns
        if self.failsafe or ref_now - self.last_valid_ns <= self.timeout_ns:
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
