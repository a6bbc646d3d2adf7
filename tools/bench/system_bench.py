"""Whole-system speed: `coopnav up` with every service as its own process vs the same work without the bus.

    python tools/bench/system_bench.py [--scenario paper-high] [--duration 600]

1. Runs `coopnav up --scenario S --duration D --speed max` (all processes, lock-step)
   and reads the run's cpu.json: wall time, real-time factor, CPU seconds of every
   process while the clock ran (start-up excluded).
2. "The same work without the bus": the simulator core (physics + every sensor, no
   Zenoh) for D simulated seconds, the three navigation cores fed the run's own recorded
   sensor streams in-process (ins, terrain, coop), and the recorder, autopilot, follower
   and USBL cores fed the same recording (tools/bench/cores_cost.py) -- CPU seconds of each.
Prints both, their ratio (CPU with the bus / CPU without it), each process's wake-ups
(voluntary context switches) per simulated second, and for each service with a core measured
alone its CPU in its own process beside its core's.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools" / "bench"))

from up_run import run_up  # noqa: E402 - tools/bench/up_run.py


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-high")
    ap.add_argument("--duration", type=float, default=600.0)
    args = ap.parse_args()
    t0 = time.perf_counter()
    out, cpu = run_up(args.scenario, args.duration)
    total_wall = time.perf_counter() - t0
    run_cpu = cpu["cpu_run_s"]
    bus_total = sum(run_cpu.values())
    print(f"coopnav up --scenario {args.scenario} --duration {args.duration:g} (every service its own process):")
    print(f"  clock wall {cpu['wall_s']:.1f} s (whole command {total_wall:.1f} s), real-time factor "
          f"{cpu['real_time_factor']:.1f}x on {cpu['cores']} cores")
    switches = cpu.get("switches_run", {})
    print("  (CPU while the clock ran, its share, and context switches of all the process's threads per simulated "
          "second: voluntary = wake-ups, involuntary = preemptions; CPU per wake-up)")
    for name, s in sorted(run_cpu.items(), key=lambda kv: -kv[1]):
        vol, invol = switches.get(name, (0, 0))
        per_wake = f"{1e6 * s / vol:5.0f} us" if vol else "    -"
        print(f"  {name:18s} {s:8.1f} CPU s  {100 * s / bus_total:5.1f} %   wake-ups {vol / args.duration:5.0f}/s   "
              f"preempted {invol / args.duration:5.0f}/s   {per_wake} per wake-up")
    wakes = sum(v for v, _ in switches.values())
    print(f"  total             {bus_total:8.1f} CPU s            wake-ups {wakes / args.duration:5.0f}/s")

    from nav_cost import load, run  # tools/bench/nav_cost.py

    from coopnav.config import load_scenario
    from services.sim.config import SimConfig
    from services.sim.core import SimCore

    profile = load_scenario(args.scenario).scenario.sensor_profile
    core = SimCore(SimConfig(), seed=7, sensor_profile=profile)
    c0 = time.process_time()
    for _ in range(int(args.duration * core.world.config.physics_hz)):
        core.step()
    sim_cpu = time.process_time() - c0
    from cores_cost import costs  # tools/bench/cores_cost.py

    records = load(str(out / "run.mcap"))
    cores = {"sim": sim_cpu}
    cores |= {f"uuv_nav-{m}": run(records, m, "services.uuv_nav", collect=False)[0] for m in ("ins", "terrain", "coop")}
    cores |= costs(str(out / "run.mcap"))
    alone = sum(cores.values())
    print("same work without the bus (pure cores in one process), beside each service's CPU in its process:")
    for name, s in cores.items():
        print(f"  {name:18s} {s:8.1f} CPU s alone   {run_cpu.get(name, float('nan')):6.1f} in its process")
    print(f"  total             {alone:8.1f} CPU s  -> at 2 cores: {args.duration / (alone / 2):.0f}x real time")
    print(f"ratio with bus / without: {bus_total / alone:.2f} (target <= 1.5); "
          f"system real-time factor {cpu['real_time_factor']:.1f}x (target >= 50x)")


if __name__ == "__main__":
    main()
