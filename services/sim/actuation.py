"""Deterministic actuation: which thruster command acts at each physics step (no Zenoh).

Commands are computed in other processes, so *when* one arrives depends on machine load.
A stamped command (ThrusterCommand.header.sample_ns = sim time of the data it was computed
from) therefore never acts on arrival but from a step defined by data times alone:

    A(T) = data horizon of the vehicle's commander: the latest time up to which every
           input stream of its pipeline has been published (min over the streams of their
           last sample time). A GNSS stream whose last sample was invalid is not waited
           for; before every stream has spoken nothing is applicable.
    H(T) = min(T - actuation_delay, A(T))        applicable horizon of the step T -> T + dt
    At step T the thrusters take the latest valid stamped command with sample_ns <= H(T).

A(T) is what makes waiting safe: a commander can only compute its command for data time s
once every stream its pipeline merges in time order has passed s (the UUV's navigation
waits for the next DVL/depth/MBES sample, and while surfaced for the next 1 Hz GNSS fix),
so a command with sample_ns <= H(T) is always computable from what the simulator published
before step T. Outside the surfaced phases H(T) = T - actuation_delay: the vehicle's
actuation latency (default 0.1 s).

Final: a commander's commands are strictly increasing in sample_ns, so the choice for H is
final once its latest command has sample_ns >= H, or promises (next_sample_ns) that the next
one is later than H. The shell waits for that before each step while the commander is
alive (`must_wait`), bounded in wall time.

Arming: commands act from a fixed sim time on, `arm_at` (config command_arm_s, 3 s), the
same in every run: before it the thrusters are off and commands are dropped (counted
early); from it on the shell waits for each alive commander's command as above, including
its very first one. The rule needs only that every commander's first command is sampled
by arm_at (the UUV's navigation starts after the first GNSS fix, at ~1 s). An arming time
relative to the first command *received* (first sample_ns + startup_s, the rule before)
is not enough: the simulator may already have stepped past it when that command arrives,
since the lock-step bounds how far a consumer's clock lags, not how long its pipeline
holds data (the navigation waits up to a GNSS period for its inputs). The relative rule is
still used without arm_at (0) and for a commander that goes away (liveliness) and comes
back after arm_at: it is re-armed from its first new command + startup_s.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable

GNSS_SUFFIX = "/sensors/gnss"


class DataHorizon:
    """A(T) for one commander: min over its input streams of the last published sample time."""

    def __init__(self, keys: Iterable[str]):
        self.keys = frozenset(keys)
        self.last: dict[str, int] = {}
        self.waived: set[str] = set()  # GNSS streams whose last sample was invalid
        self._value: int | None = None  # A(T) as of the last observe (asked several times a step)
        self._stale = True

    def observe(self, key: str, t_ns: int, valid: bool = True) -> None:
        if key not in self.keys:
            return
        self._stale = True
        self.last[key] = t_ns
        if key.endswith(GNSS_SUFFIX) and not valid:
            self.waived.add(key)
        else:
            self.waived.discard(key)

    def value(self, now_ns: int) -> int | None:
        """A(T), or None while some awaited stream has not published yet."""
        if not self.keys:
            return now_ns  # a commander without sensor inputs: only the actuation delay
        if self._stale:
            self._value, self._stale = self._compute(), False
        return self._value

    def _compute(self) -> int | None:
        awaited = self.keys - self.waived
        if any(k not in self.last for k in awaited):
            return None
        if not awaited:
            return max(self.last.values())
        return min(self.last[k] for k in awaited)


class CommandSchedule:
    """Stamped commands of one vehicle waiting for their step; finality and arming."""

    def __init__(self, startup_s: float, arm_at_s: float = 0.0):
        self.startup_ns = int(round(startup_s * 1e9))
        self.arm_at_ns = int(round(arm_at_s * 1e9)) or None
        self.pending: deque[tuple[int, list[float]]] = deque()
        self.latest_sample = -1  # newest sample_ns received (valid or not)
        self.latest_promise = 0  # its next_sample_ns
        self.armed_from: int | None = self.arm_at_ns  # commands with sample_ns >= this act
        self.used_horizon: int | None = None  # H of the last step taken
        self.stalled = False  # a wait timed out: no more waiting until the next command
        self.early = 0  # dropped: sampled before arming
        self.late = 0  # arrived after the step that should have used it (only after a timeout)
        self.out_of_order = 0

    @property
    def armed(self) -> bool:
        return self.armed_from is not None

    @property
    def heard(self) -> bool:
        """Whether a command has been received since the start or the last disarm."""
        return self.latest_sample >= 0

    def offer(self, sample_ns: int, next_sample_ns: int, setpoints: list[float] | None) -> None:
        """A command received; setpoints None when it failed validation (its promise still counts)."""
        if sample_ns <= self.latest_sample:
            self.out_of_order += 1
            return
        self.latest_sample, self.latest_promise = sample_ns, next_sample_ns
        self.stalled = False
        if self.armed_from is None:  # re-armed after a disarm, or no arm_at
            self.armed_from = max(self.arm_at_ns or 0, sample_ns + self.startup_ns)
        if setpoints is None:
            return
        if sample_ns < self.armed_from:
            self.early += 1
            return
        if self.used_horizon is not None and sample_ns <= self.used_horizon:
            self.late += 1  # acts from now on, one or more steps after the rule says
        self.pending.append((sample_ns, setpoints))

    def unstamped(self) -> None:
        """An unstamped command arrived: its commander promises nothing, so it is not waited
        for until it sends a stamped one."""
        self.stalled = True

    def final(self, horizon_ns: int) -> bool:
        return self.latest_sample >= horizon_ns or self.latest_promise > horizon_ns

    def must_wait(self, horizon_ns: int | None) -> bool:
        """True while a command that may act at this horizon can still arrive."""
        if self.armed_from is None or horizon_ns is None or self.stalled:
            return False
        return horizon_ns >= self.armed_from and not self.final(horizon_ns)

    def select(self, horizon_ns: int | None) -> tuple[int, list[float]] | None:
        """The latest pending command with sample_ns <= horizon (older ones are superseded)."""
        if horizon_ns is None:
            return None
        self.used_horizon = horizon_ns
        chosen = None
        while self.pending and self.pending[0][0] <= horizon_ns:
            chosen = self.pending.popleft()
        return chosen

    def disarm(self) -> None:
        """The commander is gone: forget its stream; its next first command re-arms (relative rule)."""
        self.pending.clear()
        self.latest_sample, self.latest_promise = -1, 0
        self.armed_from, self.stalled = None, False
