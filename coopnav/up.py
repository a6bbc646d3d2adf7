"""`coopnav up` as a function: the scenario with the run's overrides, Ctrl-C as a stop, and a Supervisor
that uploads and starts the mission as a ground station before the clock starts."""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from coopnav.config import Scenario, build_config, load_scenario
from coopnav.launch import service_spec
from coopnav.run_overrides import FOXGLOVE_BRIDGE, apply_run_overrides
from coopnav.run_processes import RunFailed
from coopnav.stopsignal import install_stop_handlers
from coopnav.supervisor import Supervisor

log = logging.getLogger("supervisor")  # the supervisor's log lines (tools/bench/startup_bench.py reads them)


def up(
    scenario_name: str | None,
    out: Path,
    duration: float | None,
    speed: str | None,
    port: int,
    quiet: bool,
    sets: list[str] = (),
    foxglove_port: int | None = None,
) -> tuple[bool, Scenario]:
    scenario = apply_run_overrides(load_scenario(scenario_name), duration, speed, sets, foxglove_port)
    out.mkdir(parents=True, exist_ok=True)
    sup = Supervisor(scenario, out, port, quiet=quiet)
    if not quiet and (where := live_view_address(scenario)):
        print(f"live view: {where} (Foxglove: Open connection -> Foxglove WebSocket)", file=sys.stderr, flush=True)

    install_stop_handlers(sup.stop, dump_after_s=None)  # stopping a run takes its services' time
    return sup.run(on_before_clock=lambda session: start_mission(session, scenario)), scenario


def live_view_address(scenario: Scenario) -> str | None:
    """Where the scenario's enabled live view (foxglove_bridge) serves, for the user to open; None without one."""
    node = scenario.nodes.get(FOXGLOVE_BRIDGE)
    if node is None or not node.enabled:
        return None
    cfg = build_config(service_spec(node.service or FOXGLOVE_BRIDGE).config, scenario, FOXGLOVE_BRIDGE)
    host, port = ("localhost" if cfg.host in ("127.0.0.1", "0.0.0.0", "::") else cfg.host), cfg.port
    return f"ws://{host}:{port}" if port else f"ws://{host} on a free port (logs/{FOXGLOVE_BRIDGE}.log)"


def start_mission(session, scenario: Scenario) -> None:
    """Upload and start the scenario's mission over signed MAVLink, as a ground station."""
    if not scenario.scenario.mission:
        return
    from coopnav import gcs, mission

    items, rally = mission.items_from_scenario(scenario), mission.rally_from_scenario(scenario)
    try:
        gcs.upload_and_start(session, "uuv", items, keyfile=None, timeout_s=30.0, rally=rally)
    except gcs.GcsError as e:
        raise RunFailed(f"mission upload/start failed: {e}") from None
    log.info("mission of %d items uploaded and started%s", len(items), f" ({len(rally)} rally points)" if rally else "")
