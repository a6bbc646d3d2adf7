"""Simulator benchmark: the core alone at max speed, and optionally the full shell via a router.

    python tools/bench/sim_bench.py [--sim-seconds 120] [--profile high-cost] [--shell]

Core: SimCore on the default survey terrain, the UUV driving a straight survey leg at the
paper's 25 m altitude (the same per-step work as the paper scenario: physics at 50 Hz,
truth for both vehicles, every sensor stream at its nominal rate), no Zenoh.
Shell (--shell): router + `python -m services.sim` at speed max with a subscriber counting
every message; the real-time factor is the simulator's own SimStatus. The UUV starts at the
same point and depth as the core benchmark and the benchmark pilots it like an autopilot
would (a thruster command on every DVL sample: constant surge, heave holding the paper's 25 m
altitude on the DVL), so the MBES and DVL see the survey geometry, not a UUV at the surface.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from services.sim.config import SimConfig
from services.sim.core import SimCore

ALTITUDE_M, START = 25.0, (100.0, 100.0)


def start_survey_leg(core: SimCore) -> float:
    """The UUV at START, ALTITUDE_M above the seafloor, 1 m/s north; returns the heave
    setpoint that cancels its net buoyancy."""
    w = core.world
    north, east = START
    w.place("uuv", north, east, float(w.terrain.depth_at(north, east)) - ALTITUDE_M, yaw=0.0, surge_mps=1.0)
    return w.config.uuv_geometry.mass_kg * 9.81 * w.config.uuv.buoyancy_margin / w.config.uuv.max_thrust_n[2]


def pilot(core: SimCore, step: int, hold: float) -> None:
    """10 Hz autopilot-like commands, as in the scenario: 1 m/s at ALTITUDE_M (a no-op between)."""
    if step % 5:
        return
    w = core.world
    s = w.uuv_state()
    altitude = w.terrain.depth_at_point(float(s.position[0]), float(s.position[1])) - float(s.position[2])
    heave = hold + 0.2 * (altitude - ALTITUDE_M) - 2.0 * float(s.velocity_map[2])
    core.command("uuv", [0.375, 0.375, max(-1.0, min(1.0, heave))])
    core.command("usv", [0.3, 0.3])


def bench_core(sim_seconds: float, profile: str) -> dict:
    t0 = time.perf_counter()
    core = SimCore(SimConfig(), seed=7, sensor_profile=profile)
    build_s = time.perf_counter() - t0
    w = core.world
    hold = start_survey_leg(core)
    steps = int(sim_seconds * w.config.physics_hz)
    counts: Counter = Counter()
    size = 0
    chunk = max(1, steps // 20)  # the cores are shared: report the spread over 20 chunks
    chunk_walls = []
    t0 = t_chunk = time.perf_counter()
    for k in range(steps):
        pilot(core, k, hold)
        for out in core.step():
            counts[out.key] += 1
            size += out.msg.ByteSize()
        if (k + 1) % chunk == 0:
            now = time.perf_counter()
            chunk_walls.append(now - t_chunk)
            t_chunk = now
    wall = time.perf_counter() - t0
    chunk_rtf = chunk / w.config.physics_hz / np.array(chunk_walls)
    state = w.uuv_state()
    final_altitude = (
        w.terrain.depth_at_point(float(state.position[0]), float(state.position[1])) - state.position[2]
    )
    ping_t = []
    for _ in range(200):
        t = time.perf_counter()
        core.mbes.sample(state, w)
        ping_t.append(time.perf_counter() - t)
    step_t = []
    for _ in range(500):
        t = time.perf_counter()
        w.step()
        step_t.append(time.perf_counter() - t)
    core.close()
    n_msgs = sum(counts.values())
    return {
        "build_s": build_s,
        "steps_per_s": steps / wall,
        "real_time_factor": sim_seconds / wall,
        "rtf_chunks_median": float(np.median(chunk_rtf)),
        "rtf_chunks_best": float(chunk_rtf.max()),
        "messages_per_s": n_msgs / wall,
        "messages_per_sim_s": n_msgs / sim_seconds,
        "bytes_per_sim_s": size / sim_seconds,
        "physics_step_us": 1e6 * float(np.median(step_t)),
        "core_step_us": 1e6 * wall / steps,
        "mbes_ping_us": 1e6 * float(np.median(ping_t)),
        "final_altitude_m": float(final_altitude),
        "counts_per_sim_s": {k: v / sim_seconds for k, v in sorted(counts.items())},
    }


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def survey_start_depth() -> float:
    core = SimCore(SimConfig(), seed=7)
    try:
        return float(core.world.terrain.depth_at(*START)) - ALTITUDE_M
    finally:
        core.close()


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def bench_shell(sim_seconds: float, profile: str) -> dict:
    from coopnav import bus, schemas
    from coopnav.schemas import msgs

    cfg = SimConfig().uuv
    hold = SimConfig().uuv_geometry.mass_kg * 9.81 * cfg.buoyancy_margin / cfg.max_thrust_n[2]
    depth = survey_start_depth()
    altitudes: list[float] = []
    cmd_encoding = bus.encoding_for("coopnav.v1.ThrusterCommand")
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    router = subprocess.Popen([sys.executable, "-m", "services.router", "--listen", endpoint])
    time.sleep(1.0)
    counts: Counter = Counter()
    status = {}
    try:
        with bus.open_session(endpoint) as session:

            def on_sample(s):
                key = str(s.key_expr)
                counts[key] += 1
                if key == "sim/status":
                    m = schemas.decode("coopnav.v1.SimStatus", s.payload.to_bytes())
                    status.update(rtf=m.real_time_factor, finished=m.finished, wall=m.wall_time_s)
                    marks = (cpu_seconds(sim.pid), cpu_seconds(router.pid), cpu_seconds(os.getpid()))
                    if "cpu0" not in status:  # the clock runs: start-up is over
                        status.update(cpu0=marks, sim0=m.header.stamp_ns * 1e-9)
                    elif m.finished and "cpu1" not in status:
                        status.update(cpu1=marks, sim1=m.header.stamp_ns * 1e-9)
                elif key == "uuv/sensors/dvl":  # the pilot: surge 1 m/s-ish, heave on the DVL altitude
                    m = schemas.decode("coopnav.v1.DvlSample", s.payload.to_bytes())
                    heave = hold
                    if m.altitude_m > 0:
                        altitudes.append(m.altitude_m)
                        heave = min(1.0, max(-1.0, hold + 0.05 * (m.altitude_m - ALTITUDE_M)))  # +z = down
                    cmd = msgs.ThrusterCommand(setpoints=[0.45, 0.45, heave])
                    cmd.header.version = 1
                    session.put("uuv/cmd/thrusters", cmd.SerializeToString(), encoding=cmd_encoding)

            sub = session.declare_subscriber("**", on_sample)
            scenario = "paper-high" if profile == "high-cost" else "paper-low"
            sim = subprocess.Popen(
                [sys.executable, "-m", "services.sim", "--router", endpoint, "--scenario", scenario,
                 "--set", f"duration_s={sim_seconds}", "--set", 'speed="max"', "--log-level", "WARNING",
                 "--set", f"uuv_start={{north_m={START[0]}, east_m={START[1]}, depth_m={depth:.2f}}}"]
            )  # fmt: skip
            deadline = time.monotonic() + 600
            while not status.get("finished") and time.monotonic() < deadline:
                time.sleep(0.2)
            time.sleep(0.5)
            sim.send_signal(signal.SIGTERM)
            sim.wait(timeout=10)
            sub.undeclare()
    finally:
        router.send_signal(signal.SIGTERM)
        router.wait(timeout=10)
    n = sum(counts.values())
    cpu, router_cpu, subscriber_cpu = (
        (a - b for a, b in zip(status["cpu1"], status["cpu0"], strict=True))
        if "cpu1" in status
        else (math.nan,) * 3
    )
    return {
        "real_time_factor": status.get("rtf", float("nan")),
        "cpu_s": cpu,
        "router_cpu_s": router_cpu,
        "subscriber_cpu_s": subscriber_cpu,
        "sim_s_per_cpu_s": (status.get("sim1", math.nan) - status.get("sim0", math.nan)) / cpu,
        "wall_s": status.get("wall", float("nan")),
        "messages_received": n,
        "messages_per_s": n / status["wall"] if status.get("wall") else float("nan"),
        "altitude_m": (float(np.median(altitudes)), float(np.min(altitudes)), float(np.max(altitudes)))
        if altitudes
        else (float("nan"),) * 3,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-seconds", type=float, default=120.0)
    parser.add_argument("--profile", default="high-cost")
    parser.add_argument("--shell", action="store_true", help="also run the real process through a router")
    args = parser.parse_args()
    r = bench_core(args.sim_seconds, args.profile)
    print(f"sim core ({args.sim_seconds:.0f} s sim, {args.profile}):")
    print(f"  world build (terrain + heightfield) {r['build_s']:.2f} s")
    print(f"  steps/s {r['steps_per_s']:.0f}   real-time factor {r['real_time_factor']:.0f}x "
          f"(per 5 % chunk: median {r['rtf_chunks_median']:.0f}x, best {r['rtf_chunks_best']:.0f}x)")  # fmt: skip
    print(f"  core step {r['core_step_us']:.0f} us (physics only {r['physics_step_us']:.0f} us)")
    print(f"  MBES ping (256 beams, {r['final_altitude_m']:.1f} m altitude) {r['mbes_ping_us']:.0f} us")
    print(f"  messages/s {r['messages_per_s']:.0f}  ({r['messages_per_sim_s']:.0f} per sim s, "
          f"{r['bytes_per_sim_s'] / 1024:.1f} KiB per sim s)")  # fmt: skip
    for k, v in r["counts_per_sim_s"].items():
        print(f"    {k:22s} {v:6.1f} Hz")
    if args.shell:
        s = bench_shell(args.sim_seconds, args.profile)
        print(f"sim shell through a router ({args.sim_seconds:.0f} s sim):")
        print(f"  real-time factor {s['real_time_factor']:.0f}x in {s['wall_s']:.1f} s wall")
        print(f"  simulator process CPU {s['cpu_s']:.1f} s while the clock ran: {s['sim_s_per_cpu_s']:.0f} sim s per CPU s "
              "(the real-time factor it reaches on a core of its own)")  # fmt: skip
        print(f"  meanwhile the router used {s['router_cpu_s']:.1f} CPU-s and this subscriber {s['subscriber_cpu_s']:.1f}")
        print(f"  messages received {s['messages_received']}  ({s['messages_per_s']:.0f} msg/s)")
        print("  DVL altitude median {:.1f} m (min {:.1f}, max {:.1f})".format(*s["altitude_m"]))


if __name__ == "__main__":
    main()
