"""Simulator shell: the clock source. Steps SimCore, publishes clock, truth, sensors, viz.

    python -m services.sim --scenario paper-high [--set speed=max] [--set export_dir=out]

At speed "max" it waits (coopnav.lockstep) for lock-step consumers before each step; at
a number it paces to that real-time factor. Either way, after that wait it drains its queue
and, while a vehicle's commander is alive, waits (at most command_wait_s of wall time) until
the command that acts at the coming step is final (services/sim/actuation.py), so thrust
depends on data times only, never on when a command happened to arrive. It waits for the nodes in `wait_for` to be
alive before the clock starts, ends at scenario.duration_s, or (scenario.end_on_mission_complete)
end_after_mission_complete_s after the control step that completed the UUV's mission or found it home
after a return, or after the step its battery's cut-off left it dark (SimStatus finished=true), and then idles, publishing nothing, until SIGTERM.
"""

from __future__ import annotations

import sys

from coopnav.config import EXIT_CONFIG
from coopnav.geoframe import geo_frame
from coopnav.node import Node, ServiceSpec
from coopnav.service_main import run_service
from services.sim.config import SimConfig, parse_speed

SENSOR_KEYS = (
    "uuv/sensors/ahrs",
    "uuv/sensors/dvl",
    "uuv/sensors/depth",
    "uuv/sensors/gnss",
    "uuv/sensors/mbes",
    "usv/sensors/gnss",
    "usv/sensors/ahrs",
    "usv/sensors/usbl",
    "uuv/sensors/battery",
    "usv/sensors/battery",
)
SPEC = ServiceSpec(
    name="sim",
    side="sim",
    config=SimConfig,
    publishes=(
        "sim/clock",
        "sim/status",
        "sim/truth/uuv",
        "sim/truth/usv",
        "sim/energy/uuv",
        "sim/energy/usv",
        "sim/terrain",
        "sim/viz/scene",
        "sim/viz/tf",
        "uuv/failsafe",
        "usv/failsafe",
        *SENSOR_KEYS,
    ),
    subscribes=("uuv/cmd/thrusters", "usv/cmd/thrusters", "uuv/autopilot/status"),
    clock_source=True,
    description=__doc__.splitlines()[0],
)


def setup(node: Node) -> None:
    # The physics (pybullet, the terrain) is imported here, when the node runs: a launcher reads
    # SPEC alone (coopnav.launch.service_spec), and validating a scenario should not cost a second.
    from services.sim.core import SimCore
    from services.sim.shell import SimShell
    from services.sim.terrain import TerrainError

    meta = node.scenario.scenario
    cfg: SimConfig = node.config
    factor = parse_speed(cfg.speed or meta.speed)  # validated with the config
    try:
        core = SimCore(cfg, seed=meta.seed, sensor_profile=meta.sensor_profile, geo=geo_frame(meta))
    except TerrainError as e:
        print(f"terrain error: {e}", file=sys.stderr)
        raise SystemExit(EXIT_CONFIG) from None
    shell = SimShell(node, core, factor)
    for template in SPEC.publishes:  # up front, so the first samples find their subscribers matched
        node.declare(template)
    node.subscribe("uuv/cmd/thrusters", lambda m: shell.on_command("uuv", m))
    node.subscribe("usv/cmd/thrusters", lambda m: shell.on_command("usv", m))
    if meta.end_on_mission_complete:
        node.subscribe("uuv/autopilot/status", shell.on_autopilot_status)
    node.on_stop(core.close)
    node.spin = shell.run  # the clock source drives its own loop instead of waiting on the clock


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
