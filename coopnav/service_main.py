"""The main of every service process: command line, config, the one Zenoh session, stop signals.

`run_service(SPEC, setup)` parses `--scenario/--instance/--set/--router/--log-level`, validates the
node's config (a bad one: one line, exit 2), installs the stop handlers, opens the session, builds
the `Node`, runs `setup(node)`, declares it alive and spins until SIGTERM/SIGINT; then it closes
everything and ends the process with exit 0.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from coopnav import bus, topics
from coopnav.config import EXIT_CONFIG, ConfigError, Scenario, build_config, load_scenario
from coopnav.node import Node, ServiceSpec
from coopnav.stopsignal import end_process, install_stop_handlers


def common_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default=None, help="scenario name (deploy/scenarios) or TOML file")
    parser.add_argument("--instance", default="", help="instance name for multi-instance services")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    parser.add_argument("--router", default=None, help="Zenoh router endpoint (default $COOPNAV_ROUTER)")
    parser.add_argument("--log-level", default="INFO")


def configure_logging(level: str, name: str) -> None:
    logging.basicConfig(
        level=getattr(logging, level.upper(), logging.INFO),
        format=f"%(asctime)s {name} %(levelname)s %(message)s",
        stream=sys.stderr,
    )


def load_node_config(spec: ServiceSpec, scenario_name: str | None, instance: str, overrides: list[str]):
    scenario = load_scenario(scenario_name) if scenario_name != "" else Scenario()
    nid = topics.node_id(spec.name, instance)
    return scenario, build_config(spec.config, scenario, nid, overrides)


PROFILE_ENV = "COOPNAV_PROFILE_DIR"


def spin_profiled(node: Node, out_dir: str) -> None:
    """node.spin() under cProfile on main-thread CPU time (not wall: on a loaded machine wall
    time mostly measures the scheduler); the stats go to OUT_DIR/<node id>.prof. Set
    $COOPNAV_PROFILE_DIR for `coopnav up` to profile every service of a run."""
    import cProfile

    profile = cProfile.Profile(time.thread_time)
    profile.enable()
    try:
        node.spin()
    finally:
        profile.disable()
        os.makedirs(out_dir, exist_ok=True)
        profile.dump_stats(os.path.join(out_dir, f"{node.id}.prof"))


def run_service(spec: ServiceSpec, setup: Callable[[Node], Any], argv: list[str] | None = None) -> int:
    """Main of every service process. Exit codes: 0 clean stop (the process ends here), EXIT_CONFIG (2) bad config."""
    parser = argparse.ArgumentParser(prog=f"python -m services.{spec.name}", description=spec.description)
    common_arguments(parser)
    args = parser.parse_args(argv)
    nid = topics.node_id(spec.name, args.instance)
    configure_logging(args.log_level, nid)
    try:
        scenario, config = load_node_config(spec, args.scenario, args.instance, args.set)
    except ConfigError as e:
        print(f"config error: {e}", file=sys.stderr)
        return EXIT_CONFIG
    stop = threading.Event()
    wake: list[Callable[[], None]] = []
    install_stop_handlers(stop, wake)
    bus.init_zenoh_log()
    with bus.open_session(args.router) as session:
        node = Node(spec, session, config, scenario, args.instance, stop)
        wake.append(node.wake)
        try:
            setup(node)
            node.start()
            logging.getLogger(nid).info("ready (%s)", json.dumps(config.model_dump(mode="json"))[:400])
            if os.environ.get(PROFILE_ENV):
                spin_profiled(node, os.environ[PROFILE_ENV])
            else:
                node.spin()
        finally:
            node.close()
    end_process(0)  # everything of ours is closed by now
