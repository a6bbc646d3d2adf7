"""A run as the supervisor sees it on the bus: the nodes whose liveliness tokens are up, the simulator's
time, speed and end, the mission's completion, and whether sim time stands still."""

from __future__ import annotations

import subprocess
import threading
import time

import zenoh

from coopnav.node import CUTOFF_REASON
from coopnav.run_processes import ChildExited, RunFailed

# Sim seconds past the mission's completion after which the supervisor ends a run the simulator
# has not ended (it does at sim.end_after_mission_complete_s, at most 30 s).
MISSION_END_FALLBACK_S = 60.0


class RunStatus:
    def __init__(self):
        self.alive: set[str] = set()
        self._alive_lock = threading.Lock()  # the liveliness subscriber's thread adds and removes
        self.sim_time_s = 0.0
        self.rtf = 0.0
        self.finished = False
        self.mission_complete = False
        self.mission_complete_s = 0.0  # sim time of the autopilot's completion step (or of its return home)
        self.mission_end_reason = "mission complete"
        self.waiting_for = ""  # the node the simulator last waited for (its status)
        self.progress_at = (0.0, 0.0)  # (sim time, monotonic wall) when sim time last moved

    def is_alive(self, node_id: str) -> bool:
        with self._alive_lock:
            return node_id in self.alive

    def wait_alive(self, node_id: str, timeout_s: float, stop: threading.Event, proc: subprocess.Popen | None = None) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not stop.is_set():
            if self.is_alive(node_id):
                return
            if proc is not None and proc.poll() is not None:
                raise ChildExited(proc.returncode, f"{node_id} exited with code {proc.returncode} before it was ready (see logs/{node_id}.log)")
            time.sleep(0.02)
        if not stop.is_set():
            raise RunFailed(f"{node_id} not alive after {timeout_s:.0f} s (see logs/{node_id}.log)")

    def count_alive(self, excluding: str) -> int:
        with self._alive_lock:
            return len(self.alive - {excluding})

    def on_alive(self, sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._alive_lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive.add(name)
            else:
                self.alive.discard(name)

    def on_sim_status(self, st) -> None:
        self.sim_time_s = st.header.stamp_ns / 1e9
        self.waiting_for = st.waiting_for
        if self.sim_time_s != self.progress_at[0]:  # moved: on, or back to the start of a restarted simulator
            self.progress_at = (self.sim_time_s, time.monotonic())
        self.rtf = st.real_time_factor
        self.finished = self.finished or st.finished

    def on_autopilot(self, st) -> None:
        if (st.mission_complete or st.home_reached_ns) and not self.mission_complete:  # the sim's end, as it sees it
            self.mission_complete = True
            self.mission_complete_s = (st.mission_complete_ns or st.home_reached_ns or st.header.stamp_ns) / 1e9
            self.mission_end_reason = "mission complete" if st.mission_complete else "UUV home"

    def on_uuv_failsafe(self, ev) -> None:
        if ev.reason == CUTOFF_REASON and not self.mission_complete:  # the sim ends the run after it too
            self.mission_complete = True
            self.mission_complete_s = ev.header.stamp_ns / 1e9
            self.mission_end_reason = "UUV battery cut off"

    def mark_clock_start(self, t_clock: float) -> None:
        """The stall watch's reference: the clock starts about now."""
        self.progress_at = (self.sim_time_s, t_clock)

    def end_reason(self, meta) -> str:
        """Why the scenario is complete, "" while it runs. The simulator ends the run itself a fixed sim
        time after the mission's completion step (sim.end_after_mission_complete_s, at most 30 s): the
        same step every run. End it from here only if it has not done so well after that."""
        by_mission = meta.end_on_mission_complete and self.mission_complete
        overdue = by_mission and self.sim_time_s > self.mission_complete_s + MISSION_END_FALLBACK_S
        if not (self.finished or overdue):
            return ""
        reason = self.mission_end_reason if by_mission else "duration reached"
        if not self.finished:
            reason += ", the simulator did not end the run itself"
        return reason

    def check_progress(self, meta) -> None:
        """At --speed max, fail a run whose sim time has stood still for scenario.stall_timeout_s of wall time:
        the lock-step waits for a node that gets no input (a lost route, say) or hangs; it would wait forever."""
        stood_s = time.monotonic() - self.progress_at[1]
        if meta.speed != "max" or self.finished or stood_s < meta.stall_timeout_s or not self.is_alive("sim"):
            return
        who = self.waiting_for
        blame = f"the simulator last waited for {who} (see logs/{who}.log)" if who else "see logs/sim.log"
        raise RunFailed(f"sim time has not advanced past {self.sim_time_s:.2f} s for {stood_s:.0f} s of wall "
                        f"time (scenario.stall_timeout_s): {blame}")  # fmt: skip
