"""Event-driven follower: one thruster command per control period of AHRS sample time.

Each USV AHRS sample is released by `coopnav.pacing.OrderedInputs` with the GNSS samples
stamped before it applied first, in order, as it arrives (`gnss_order = "causal"`; the bus
keeps causal order), or with those stamped <= it once a GNSS sample at least as late has
arrived (`"wait"`); a
command is computed for the first AHRS sample of each control period and stamped with its
sample time. USBL fixes come from another process (usv_usbl) with a load-dependent delay,
so a command at t uses only fixes pinged at or before t - fix_age_s. Normally the fix has
long arrived by then (acoustic travel <= 0.4 s + the lock-step lag); to not depend on that,
the follower also hears the simulator's raw USBL pings (`on_ping`), and while usv_usbl is
there (`await_fixes`) a command whose horizon has passed a valid ping is held until that
ping's fix has come. Holding cannot deadlock: the fix is computable from data published
before the step the command is for (the simulator waits for it). A fix that never comes
is given up FIX_GIVE_UP_S of AHRS time after its use (counted). The simulator applies the
commands by its actuation rule.
The UUV's uuv_status packets come from the link emulator at their delivery times; a command
at t uses those delivered at or before t - status_age_s. While the link is there (`await_link`)
and statuses matter (`seek_on_status`), a command waits until the link's delivery horizon
(usv/link/horizon: every delivery up to then is published) has reached that time, so which
status a command sees is a function of the data too. status_age_s exceeds the time after
which the link stops waiting for a silent sender (3 s), so this wait cannot stall the
lock-step when a sender dies; without the lock-step a horizon that stops is given up
LINK_GIVE_UP_S of AHRS time after it was needed (counted).
The follower status is a snapshot taken with the first command of each status period of
the same sample time (`Command.status`), so it too is a function of the data.
"""

from __future__ import annotations

from bisect import insort
from collections import deque
from dataclasses import dataclass

from coopnav.pacing import CommandGrid, OrderedInputs

from .core import FollowerCore
from .tracker import Fix

GNSS_IDLE_S = 1.0  # AHRS this far (data time) ahead of the last GNSS sample: GNSS not waited for
FIX_GIVE_UP_S = 3.0  # AHRS this far past a held ping's use horizon: its fix is not waited for
LINK_GIVE_UP_S = 3.0  # AHRS this far past a use horizon the link's delivery horizon has not reached: go on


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
        self.status_age_ns = int(round(core.cfg.status_age_s * 1e9))
        self.inputs = OrderedInputs(("gnss",), idle_s=GNSS_IDLE_S, causal=core.cfg.gnss_order == "causal")
        self.grid = CommandGrid(core.cfg.control_period_s)
        self.status_grid = CommandGrid(core.cfg.status_period_s)
        self._fixes: deque[tuple[int, Fix]] = deque()
        self.fix_horizon_ns: int | None = None  # fixes pinged up to here are in use
        self.late_fixes = 0  # arrived after their use horizon had passed (timing-dependent)
        self.min_fix_margin_ns: int | None = None  # least (ping - use horizon) seen at a fix's arrival
        self.await_fixes = True  # hold commands for known pings' fixes (off while usv_usbl is absent)
        self._pings: deque[tuple[int, int]] = deque()  # valid pings (sample ns, key) whose fix has not come yet
        self._fixed: dict[int, int] = {}  # key of each fix received (its ping id, else its time) -> its time, ns
        self._held: deque = deque()  # released inputs waiting behind a held command, in order
        self.held_commands = 0  # commands that had to wait for a fix or the link's horizon
        self._last_held_ns: int | None = None
        self.fixes_given_up = 0
        self._statuses: list[tuple[int, object]] = []  # (delivery ns, UuvStatus) not yet handed over
        self.await_link = False  # hold commands for the link's delivery horizon (on while the link is alive)
        self.link_through_ns: int | None = None  # every delivery up to here has come
        self.link_stalled = False  # its horizon stopped (given up): commands go on without it
        self.link_waits_given_up = 0
        self.status_horizon_ns: int | None = None  # statuses delivered up to here are in use
        self.late_statuses = 0  # delivered at or before a use horizon already passed (timing-dependent)

    def on_ahrs(self, t_ns: int, yaw: float, yaw_rate: float, roll: float, pitch: float) -> list[Command]:
        return self._run(self.inputs.push_trigger(t_ns, (yaw, yaw_rate, roll, pitch)))

    def on_gnss(self, t_ns: int, north: float, east: float, valid: bool) -> list[Command]:
        return self._run(self.inputs.push_aux("gnss", t_ns, (north, east, valid)))

    def on_ping(self, t_ns: int, expect_fix: bool, ping_id: int | None = None) -> list[Command]:
        """A raw USBL ping (sample time); expect_fix: usv_usbl will make a fix of it. Its fix is known by the
        ping id (a fix compensated at the reply's reception is stamped after its ping), else by its time."""
        key = t_ns if ping_id is None else ping_id
        late = self.fix_horizon_ns is not None and t_ns <= self.fix_horizon_ns
        if expect_fix and not late and key not in self._fixed:
            self._pings.append((t_ns, key))
        return []

    def on_fix(self, t_ns: int, fix: Fix, ping_id: int | None = None) -> list[Command]:
        self._fixed[t_ns if ping_id is None else ping_id] = t_ns
        if self.fix_horizon_ns is not None:
            margin = t_ns - self.fix_horizon_ns  # data time left before the fix would have been needed
            self.min_fix_margin_ns = margin if self.min_fix_margin_ns is None else min(self.min_fix_margin_ns, margin)
            if margin <= 0:
                self.late_fixes += 1
        self._fixes.append((t_ns, fix))
        if len(self._fixes) > 1 and self._fixes[-2][0] > t_ns:  # overtook an older fix in transit
            self._fixes = deque(sorted(self._fixes, key=lambda x: x[0]))
        return self._run([])

    def on_status(self, delivered_ns: int, status) -> list[Command]:
        """A uuv_status packet (coopnav.uuv_status.UuvStatus) the link delivered at delivered_ns."""
        if self.status_horizon_ns is not None and delivered_ns <= self.status_horizon_ns:
            self.late_statuses += 1
        insort(self._statuses, (delivered_ns, status), key=lambda x: x[0])  # in delivery order
        return self._run([])

    def on_link_horizon(self, through_ns: int) -> list[Command]:
        if self.link_through_ns is None or through_ns > self.link_through_ns:
            self.link_through_ns = through_ns
            self.link_stalled = False
        return self._run([])

    def _waiting_for_link(self, horizon_ns: int) -> bool:
        """True while the link's deliveries up to horizon_ns are not known to be in (and not given up)."""
        if not (self.await_link and self.core.cfg.seek_on_status) or self.link_stalled or horizon_ns < 0:
            return False
        if self.link_through_ns is not None and self.link_through_ns >= horizon_ns:
            return False
        if self._held[-1].t_ns - (horizon_ns + self.status_age_ns) > int(LINK_GIVE_UP_S * 1e9):
            self.link_stalled = True  # not waited for again until its horizon moves
            self.link_waits_given_up += 1
            return False
        return True

    def _waiting_for_fix(self, horizon_ns: int) -> bool:
        """True while a known ping at or before horizon_ns still has no fix (and is not given up)."""
        newest = self._held[-1].t_ns
        while self._pings and self._pings[0][0] <= horizon_ns:
            ping, key = self._pings[0]
            if key in self._fixed or not self.await_fixes:
                self._pings.popleft()
            elif newest - self.fix_age_ns - ping > int(FIX_GIVE_UP_S * 1e9):
                self._pings.popleft()
                self.fixes_given_up += 1
            else:
                return True
        return False

    def _run(self, releases) -> list[Command]:
        out = []
        core = self.core
        self._held.extend(releases)
        while self._held:
            r = self._held[0]
            due = r.t_ns >= self.grid.next_due_ns
            if due and (
                self._waiting_for_fix(r.t_ns - self.fix_age_ns) or self._waiting_for_link(r.t_ns - self.status_age_ns)
            ):
                if r.t_ns != self._last_held_ns:
                    self._last_held_ns = r.t_ns
                    self.held_commands += 1
                break
            self._held.popleft()
            for _, t_ns, (north, east, valid) in r.aux:
                core.on_gnss(t_ns / 1e9, north, east, valid)
            core.on_ahrs(*r.item)
            if self.grid.due(r.t_ns):
                self.fix_horizon_ns = horizon = r.t_ns - self.fix_age_ns
                while self._fixes and self._fixes[0][0] <= horizon:
                    core.on_fix(self._fixes.popleft()[1])
                self.status_horizon_ns = r.t_ns - self.status_age_ns
                while self._statuses and self._statuses[0][0] <= self.status_horizon_ns:
                    delivered_ns, status = self._statuses.pop(0)
                    core.on_status(delivered_ns / 1e9, status)
                self._fixed = {k: t for k, t in self._fixed.items() if t > horizon}
                setpoints = core.control(r.t_ns / 1e9, horizon / 1e9)
                status = core.status(horizon / 1e9) if self.status_grid.due(r.t_ns) else None
                out.append(Command(r.t_ns, self.grid.next_due_ns, list(setpoints), status))
        return out
