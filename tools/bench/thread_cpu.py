"""CPU of every thread of every coopnav process over one run: where each service's time goes.

    python tools/bench/thread_cpu.py [--scenario paper-high] [--duration 300]

Runs `coopnav up --speed max` and samples /proc/<pid>/task/<tid>/stat every 0.2 s while it
runs; a thread's last sample is its total (start-up included, so short runs weigh imports
more). Prints per node: total CPU s, the main thread's share, and zenoh's threads (rx-*,
tx-*, acc-*, app-*) and any other Python thread by name; then each thread's wake-ups (voluntary
context switches) and preemptions (involuntary ones) per simulated second. Linux only.
"""

from __future__ import annotations

import argparse
import collections
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from up_run import ROOT, up_argv  # tools/bench/up_run.py

from coopnav.forkserver import command_line
from coopnav.proc_stats import thread_switches

TICKS_PER_S = os.sysconf("SC_CLK_TCK")


def node_of(argv: list[str]) -> str | None:
    """'uuv_nav-ins' for `python -m services.uuv_nav ... --instance ins`; None if not a service."""
    if "-m" not in argv or argv.index("-m") + 1 >= len(argv):
        return None
    module = argv[argv.index("-m") + 1]
    if not module.startswith("services."):
        return None
    name = module.removeprefix("services.")
    if "--instance" in argv and argv.index("--instance") + 1 < len(argv):
        name += "-" + argv[argv.index("--instance") + 1]
    return name


Totals = dict[tuple[str, int, int], tuple[str, float, tuple[int, int]]]  # (node, pid, tid) -> (name, CPU s, switches)


def sample(totals: Totals) -> None:
    """Record the CPU and context switches so far of every thread of every running service process."""
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            argv = command_line(int(entry))
            node = node_of(argv)
            if node is None:
                continue
            for tid in os.listdir(f"/proc/{entry}/task"):
                stat = Path(f"/proc/{entry}/task/{tid}/stat").read_text()
                comm = stat[stat.index("(") + 1 : stat.rindex(")")]
                fields = stat[stat.rindex(")") + 2 :].split()
                cpu_s = (int(fields[11]) + int(fields[12])) / TICKS_PER_S  # utime + stime
                name = "main" if tid == entry else comm
                switches = thread_switches(int(entry), int(tid)) or (0, 0)
                totals[(node, int(entry), int(tid))] = (name, cpu_s, switches)
        except (OSError, ValueError):
            continue  # the process or thread ended between listing and reading


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-high")
    ap.add_argument("--duration", type=float, default=300.0)
    args = ap.parse_args()
    out = Path(tempfile.mkdtemp(prefix="coopnav-threads-"))
    run = subprocess.Popen(up_argv(args.scenario, args.duration, out), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    totals: Totals = {}
    while run.poll() is None:
        sample(totals)
        time.sleep(0.2)
    if run.returncode != 0:
        sys.exit(f"coopnav up failed: {run.stderr.read()[-2000:]}")
    per_node: dict[str, dict[str, float]] = collections.defaultdict(lambda: collections.defaultdict(float))
    wakes: dict[str, dict[str, list[int]]] = collections.defaultdict(lambda: collections.defaultdict(lambda: [0, 0]))
    for (node, _pid, _tid), (name, cpu_s, (voluntary, involuntary)) in totals.items():
        per_node[node][name] += cpu_s
        wakes[node][name][0] += voluntary
        wakes[node][name][1] += involuntary
    print(f"coopnav up --scenario {args.scenario} --duration {args.duration:g}: CPU s per thread (start-up included)")
    for node, threads in sorted(per_node.items(), key=lambda kv: -sum(kv[1].values())):
        total = sum(threads.values())
        main_share = 100 * threads.get("main", 0.0) / total if total else 0.0
        others = ", ".join(f"{n} {s:.1f}" for n, s in sorted(threads.items(), key=lambda kv: -kv[1]) if s >= 0.05)
        print(f"  {node:18s} {total:5.1f}  main {main_share:3.0f} %   {others}")
    print("wake-ups / preemptions per simulated second, by thread (start-up included):")
    for node, threads in sorted(wakes.items()):
        busy = sorted(threads.items(), key=lambda kv: -kv[1][0])
        print(f"  {node:18s} " + "  ".join(f"{n} {v / args.duration:.0f}/{i / args.duration:.0f}"
                                          for n, (v, i) in busy if v + i >= args.duration))


if __name__ == "__main__":
    main()
