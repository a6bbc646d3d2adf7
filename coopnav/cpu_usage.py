"""cpu.json: the CPU seconds and context switches of each of a run's live processes, while the clock ran
and in total, with the whole machine's CPU over the same span (the whole-system benchmark reads it)."""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

from coopnav.proc_stats import context_switches, cpu_seconds, host_cpu_shares, host_cpu_times

Usage = tuple[dict[str, float | None], dict[str, tuple[int, int] | None]]


def live_usage(procs: dict[str, subprocess.Popen | None]) -> Usage:
    """CPU seconds and (voluntary, involuntary) context switches so far of every live process."""
    live = {n: p.pid for n, p in procs.items() if p is not None and p.poll() is None}
    return {n: cpu_seconds(pid) for n, pid in live.items()}, {n: context_switches(pid) for n, pid in live.items()}


class CpuUsage:
    """The processes' and the machine's use at the clock's start, and cpu.json at the end."""

    def __init__(self):
        self._t_clock: float | None = None  # monotonic time of the clock's start (None: it never started)
        self._usage_at_clock: Usage = ({}, {})
        self._host_at_clock: list[int] | None = None

    def mark_clock_start(self, t_clock: float, procs: dict[str, subprocess.Popen | None]) -> None:
        self._t_clock = t_clock
        self._usage_at_clock = live_usage(procs)
        self._host_at_clock = host_cpu_times()

    def write(self, path: Path, procs: dict[str, subprocess.Popen | None], sim_s: float) -> None:
        """CPU seconds of every process over the run."""
        usage, switches = live_usage(procs)
        at_clock, switches_at_clock = self._usage_at_clock
        wall = time.monotonic() - (self._t_clock if self._t_clock is not None else time.monotonic())  # ~0: no clock
        data = {
            "wall_s": wall,
            "sim_s": sim_s,
            "real_time_factor": sim_s / wall if wall else 0.0,
            "cores": os.cpu_count(),
            # while the clock ran (start-up excluded) and in total
            "cpu_run_s": {n: round(v - (at_clock.get(n) or 0.0), 2) for n, v in usage.items() if v is not None},
            "cpu_total_s": {n: round(v, 2) for n, v in usage.items() if v is not None},
            # [voluntary, involuntary] context switches of all the process's threads while the clock
            # ran: a voluntary one is a thread blocking (a wake-up to come), an involuntary one a
            # thread preempted (where the bus's cost goes: README, Benchmarks)
            "switches_run": {
                n: [v - w for v, w in zip(sw, switches_at_clock.get(n) or (0, 0), strict=True)]
                for n, sw in switches.items()
                if sw is not None
            },
            # the whole machine over the same span: time the hypervisor took away (steal) makes runs
            # on a shared host differ by tens of percent, so compare runs with it in view
            "host_pct": host_cpu_shares(self._host_at_clock, host_cpu_times()),
        }
        path.write_text(json.dumps(data, indent=1))
