"""Where the simulator core's time goes: wall time per section, per simulated second.

    python tools/bench/sim_sections.py [--sim-seconds 120] [--profile high-cost]

Runs the survey leg of `sim_bench.py` (core only, no Zenoh) with timers wrapped
around the world step's parts and each sensor model, and prints ms per simulated second
and µs per call. The timers add ~0.3 µs per call; the total is the core step.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

from services.sim import body, truth, world
from services.sim import core as sim_core
from services.sim.config import SimConfig
from services.sim.sensors import ahrs, dvl, mbes

SECTIONS = (
    (sim_core.SimCore, "step", "core step (total)"),
    (world.World, "step", "  world step"),
    (world.World, "_apply_uuv", "    UUV forces"),
    (world.World, "_apply_usv", "    USV forces"),
    (body.Body, "read", "    body reads"),
    (world.World, "_update_contacts", "    seafloor contact switch"),
    (mbes.MbesModel, "sample", "  MBES ping"),
    (ahrs.AhrsModel, "sample", "  AHRS sample"),
    (dvl.DvlModel, "sample", "  DVL sample"),
    (body.Body, "truth_row", "  truth row"),
    (truth.TruthSeries, "append_row", "  truth append"),
    (truth.TruthSeries, "flush", "  truth series message"),
    (sim_core.SimCore, "_actuate", "  actuation rule"),
)


def timed(cls, name: str, label: str, wall: Counter, calls: Counter) -> None:
    fn = getattr(cls, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            wall[label] += time.perf_counter() - t0
            calls[label] += 1

    setattr(cls, name, wrapper)


def survey_leg(sim_seconds: float, profile: str) -> None:
    """sim_bench's core run: the survey leg at 25 m altitude, 10 Hz thruster commands."""
    from sim_bench import pilot, start_survey_leg  # tools/bench/sim_bench.py

    core = sim_core.SimCore(SimConfig(), seed=7, sensor_profile=profile)
    try:
        hold = start_survey_leg(core)
        for k in range(int(sim_seconds * core.world.config.physics_hz)):
            pilot(core, k, hold)
            core.step()
    finally:
        core.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-seconds", type=float, default=120.0)
    ap.add_argument("--profile", default="high-cost")
    args = ap.parse_args()
    wall, calls = Counter(), Counter()
    for cls, name, label in SECTIONS:
        timed(cls, name, label, wall, calls)
    survey_leg(args.sim_seconds, args.profile)
    print(f"simulator core sections ({args.sim_seconds:g} s simulated, {args.profile}):")
    print(f"  {'section':30s} {'ms per sim s':>12s} {'us per call':>12s} {'calls per sim s':>16s}")
    for _, _, label in SECTIONS:
        n = calls[label]
        if n:
            per_s = wall[label] / args.sim_seconds * 1e3
            print(f"  {label:30s} {per_s:12.2f} {wall[label] / n * 1e6:12.1f} {n / args.sim_seconds:16.1f}")


if __name__ == "__main__":
    main()
