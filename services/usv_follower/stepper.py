"""Event-driven follower: one thruster command per control period of AHRS sample time.

Each USV AHRS sample is released by `coopnav.pacing.OrderedInputs` once a GNSS sample at
least as late has arrived, with the GNSS samples up to its time applied first, in order; a
command is computed for the first AHRS sample of each control period and stamped with its
sample time. USBL fixes come from another process (usv_usbl) with a load-dependent delay,
so a command at t uses only fixes pinged at or before t - fix_age_s: by then the fix has
long arrived (acoustic travel <= 0.4 s + the lock-step lag), so which fixes are used does
not depend on process timing. The simulator applies the commands by its actuation rule.
The follower status is a snapshot taken with the first command of each status period of
the same sample time (`Command.status`), so it too is a function of the data.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from coopnav.pacing import CommandGrid, OrderedInputs

from .core import FollowerCore
from .tracker import Fix

GNSS_IDLE_S = 1.0  # AHRS this far (data time) ahead of the last GNSS sample: GNSS not waited for


@dataclass(frozen=True)
class Command:
    sample_ns: int
    next_sample_ns: int
    setpoints: list[float]
    status: dict | None = None  # FollowerStatus fields, with the first command of each status period


class FollowerStepper:
    def __init__(self, core: FollowerCore):
        self.core = core
        self.fix_age_ns = int(round(core.cfg.fix_age_s * 1e9))
        self.inputs = OrderedInputs(("gnss",), idle_s=GNSS_IDLE_S)
        self.grid = CommandGrid(core.cfg.control_period_s)
        self.status_grid = CommandGrid(core.cfg.status_period_s)
        self._fixes: deque[tuple[int, Fix]] = deque()
        self.fix_horizon_ns: int | None = None  # fixes pinged up to here are in use
        self.late_fixes = 0  # arrived after their use horizon had passed (timing-dependent)
        self.min_fix_margin_ns: int | None = None  # least (ping - use horizon) seen at a fix's arrival

    def on_ahrs(self, t_ns: int, yaw: float, yaw_rate: float, roll: float, pitch: float) -> list[Command]:
        return self._run(self.inputs.push_trigger(t_ns, (yaw, yaw_rate, roll, pitch)))

    def on_gnss(self, t_ns: int, north: float, east: float, valid: bool) -> list[Command]:
        return self._run(self.inputs.push_aux("gnss", t_ns, (north, east, valid)))

    def on_fix(self, t_ns: int, fix: Fix) -> None:
        if self.fix_horizon_ns is not None:
            margin = t_ns - self.fix_horizon_ns  # data time left before the fix would have been needed
            self.min_fix_margin_ns = margin if self.min_fix_margin_ns is None else min(self.min_fix_margin_ns, margin)
            if margin <= 0:
                self.late_fixes += 1
        self._fixes.append((t_ns, fix))
        if len(self._fixes) > 1 and self._fixes[-2][0] > t_ns:  # overtook an older fix in transit
            self._fixes = deque(sorted(self._fixes, key=lambda x: x[0]))

    def _run(self, releases) -> list[Command]:
        out = []
        core = self.core
        for r in releases:
            for _, t_ns, (north, east, valid) in r.aux:
                core.on_gnss(t_ns / 1e9, north, east, valid)
            core.on_ahrs(*r.item)
            if self.grid.due(r.t_ns):
                self.fix_horizon_ns = horizon = r.t_ns - self.fix_age_ns
                while self._fixes and self._fixes[0][0] <= horizon:
                    core.on_fix(self._fixes.popleft()[1])
                setpoints = core.control(r.t_ns / 1e9, horizon / 1e9)
                status = core.status(horizon / 1e9) if self.status_grid.due(r.t_ns) else None
                out.append(Command(r.t_ns, self.grid.next_due_ns, list(setpoints), status))
        return out
