"""`coopnav up` as a function: the scenario with the run's overrides, Ctrl-C as a stop, and a Supervisor
that uploads and starts the mission as a ground station before the clock starts."""

from __future__ import annotations

import logging
from pathlib import Path

from coopnav.config import Scenario, load_scenario
from coopnav.run_overrides import apply_run_overrides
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

    install_stop_handlers(sup.stop, dump_after_s=None)  # stopping a run takes its services' time
    return sup.run(on_before_clock=lambda session: start_mission(session, scenario)), scenario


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
