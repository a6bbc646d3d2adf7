"""A process's and the machine's CPU time and context switches, from Linux /proc (cpu.json, the benchmarks)."""

from __future__ import annotations

import os
from pathlib import Path

_HOST_FIELDS = ("user", "nice", "system", "idle", "iowait", "irq", "softirq", "steal")


def host_cpu_times() -> list[int] | None:
    """The machine's CPU time so far, in clock ticks, by kind (_HOST_FIELDS; Linux /proc/stat)."""
    try:
        return [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:9]]
    except (OSError, ValueError):
        return None


def host_cpu_shares(before: list[int] | None, after: list[int] | None) -> dict[str, float]:
    """Percent of all the machine's CPU time between two host_cpu_times() by kind ({} if unknown)."""
    if before is None or after is None:
        return {}
    spent = [b - a for a, b in zip(before, after, strict=True)]
    total = sum(spent) or 1
    return {k: round(100 * v / total, 1) for k, v in zip(_HOST_FIELDS, spent, strict=True)}


def cpu_seconds(pid: int) -> float | None:
    """user + system CPU time of a live process (Linux /proc)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def context_switches(pid: int) -> tuple[int, int] | None:
    """(voluntary, involuntary) context switches so far, summed over a live process's threads (Linux
    /proc; threads that already ended are not counted)."""
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return None
    counts = [c for c in (thread_switches(pid, int(tid)) for tid in tids) if c is not None]
    return sum(v for v, _ in counts), sum(i for _, i in counts)


def thread_switches(pid: int, tid: int) -> tuple[int, int] | None:
    """(voluntary, involuntary) context switches so far of one thread; None once it has ended."""
    try:
        status = Path(f"/proc/{pid}/task/{tid}/status").read_text()
    except OSError:
        return None
    fields = dict(line.split(":", 1) for line in status.splitlines() if ":" in line)
    return int(fields["voluntary_ctxt_switches"]), int(fields["nonvoluntary_ctxt_switches"])
