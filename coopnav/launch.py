"""The launch manifest: which processes a scenario runs, how, and in what order.

Both launchers read it: the local supervisor (`coopnav up`) and systemd
(`coopnav@<node>.service` runs `coopnav node <node>`, which builds the same
command line from the same scenario file).
"""

from __future__ import annotations

import importlib
import json
import sys
from dataclasses import dataclass, field

from coopnav import ROOT, topics
from coopnav.acoustic import usbl_fix
from coopnav.config import RECORDER, ConfigError, NodeLaunch, Scenario, build_config

CLOCK_SOURCE = "sim"


@dataclass
class NodePlan:
    node_id: str
    service: str
    instance: str
    launch: NodeLaunch
    after: list[str] = field(default_factory=list)

    def argv(self, scenario_file: str, router: str, extra_sets: list[str] = ()) -> list[str]:
        cmd = [sys.executable, "-m", module_of(self.service), "--scenario", scenario_file, "--router", router]
        if self.instance:
            cmd += ["--instance", self.instance]
        for s in extra_sets:
            cmd += ["--set", s]
        return cmd


def start_gate_sets(plans: list[NodePlan], node_id: str) -> list[str]:
    """Config overrides that make the simulator wait for every other node of the scenario.

    It starts its clock only once it sees them all alive, and counts them as lock-step nodes
    from the start (coopnav.lockstep `expected`): a commander it has not yet seen would not be
    waited for, and the start would depend on process timing. Used by `coopnav up` and by
    `coopnav node` (systemd), so both start the same way.
    """
    me = next((p for p in plans if p.node_id == node_id), None)
    if me is None or me.service != "sim":
        return []
    return [f"wait_for={json.dumps([p.node_id for p in plans if p.node_id != node_id])}"]


def module_of(service: str) -> str:
    """services/<name>/ normally; a dotted module path runs a test-suite service."""
    return service if "." in service else f"services.{service}"


def service_spec(service: str):
    """The ServiceSpec a service declares in services/<name>/__main__.py."""
    if "." in service and str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))  # test-suite services live in the repository
    try:
        name = module_of(service)
        module = importlib.import_module(name if "." in service else f"{name}.__main__")
    except ModuleNotFoundError as e:
        raise ConfigError(f"unknown service {service!r} (no services/{service}): {e}") from None
    return module.SPEC


def plan(scenario: Scenario) -> list[NodePlan]:
    """Enabled nodes in start order: recorder first, the clock source last, `after` respected."""
    nodes = {nid: n for nid, n in scenario.nodes.items() if n.enabled}
    plans: dict[str, NodePlan] = {}
    for nid, n in nodes.items():
        after = [a for a in n.after if a in nodes]
        missing = [a for a in n.after if a not in scenario.nodes]
        if missing:
            raise ConfigError(f"{scenario.where}: nodes.{nid}.after: unknown node {missing[0]!r}")
        if nid != RECORDER and RECORDER in nodes and RECORDER not in after:
            after.append(RECORDER)
        if nid == CLOCK_SOURCE:
            after = sorted(set(after) | (set(nodes) - {nid}))
        plans[nid] = NodePlan(nid, n.service, n.instance, n, after)
    order: list[NodePlan] = []
    state: dict[str, int] = {}

    def visit(nid: str, path: list[str]) -> None:
        if state.get(nid) == 2:
            return
        if state.get(nid) == 1:
            raise ConfigError(
                f"{scenario.where}: nodes.{nid}.after: dependency cycle {' -> '.join([*path, nid])}"
            )
        state[nid] = 1
        for dep in plans[nid].after:
            visit(dep, [*path, nid])
        state[nid] = 2
        order.append(plans[nid])

    for nid in sorted(plans, key=lambda n: (n == CLOCK_SOURCE, n != RECORDER, n)):
        visit(nid, [])
    return order


def validate(scenario: Scenario) -> list[NodePlan]:
    """Validate every node's config before anything starts (raises ConfigError)."""
    plans = plan(scenario)
    configs = {p.node_id: build_config(service_spec(p.service).config, scenario, p.node_id) for p in plans}
    _check_guidance_source(scenario, configs)
    _check_one_water(scenario, configs)
    _check_fix_fits_the_link(scenario, configs)
    return plans


def _check_one_water(scenario: Scenario, configs: dict) -> None:
    """The link's arrivals and the simulator's USBL pings cross the same water: two different profiles
    would be two oceans at once. (Either may have none: the constant speed.)"""
    link, sim = configs.get("acoustic_link"), configs.get("sim")
    a = getattr(link, "sound_speed_profile", None)
    b = getattr(getattr(sim, "sensors", None), "usbl_sound_speed_profile", None)
    if a is not None and b is not None and [tuple(map(float, p)) for p in a] != [tuple(map(float, p)) for p in b]:
        raise ConfigError(
            f"{scenario.where}: nodes.sim.config.sensors.usbl_sound_speed_profile differs from "
            "nodes.acoustic_link.config.sound_speed_profile: both are the water's; give them the same cast"
        )


def _check_fix_fits_the_link(scenario: Scenario, configs: dict) -> None:
    """A navigation that estimates the USBL's range scale needs fixes with their line of sight (36 bytes), one
    that estimates its mounting error the transceiver's attitude too (42 bytes): a link with smaller frames
    would drop every one."""
    usbl, link = configs.get("usv_usbl"), configs.get("acoustic_link")
    for nid, cfg in configs.items():
        graph = getattr(cfg, "graph", None)
        if usbl is not None and getattr(graph, "usbl_range_scale", False) and not usbl.send_line_of_sight:
            raise ConfigError(
                f"{scenario.where}: nodes.{nid}.config.graph.usbl_range_scale = true needs fixes that carry their "
                "line of sight: set nodes.usv_usbl.config.send_line_of_sight = true"
            )
        if usbl is not None and getattr(graph, "usbl_mounting_error", False) and not usbl.send_transceiver_attitude:
            raise ConfigError(
                f"{scenario.where}: nodes.{nid}.config.graph.usbl_mounting_error = true needs fixes that carry the "
                "transceiver's attitude: set nodes.usv_usbl.config.send_transceiver_attitude = true"
            )
    if usbl is None or link is None or not usbl.send_over_link:
        return
    if usbl.send_transceiver_attitude:
        size, flag = usbl_fix.SIZE_ATTITUDE, "send_transceiver_attitude"
    elif usbl.send_line_of_sight:
        size, flag = usbl_fix.SIZE_LOS, "send_line_of_sight"
    else:
        return
    if link.max_payload_bytes < size:
        raise ConfigError(
            f"{scenario.where}: nodes.usv_usbl.config.{flag} = true makes {size}-byte fixes, "
            f"but the link ({link.profile}) takes at most max_payload_bytes = {link.max_payload_bytes}"
        )


def _check_guidance_source(scenario: Scenario, configs: dict) -> None:
    """The navigation the autopilot steers by must publish a pose at least once per control period, as its
    sensor sample comes in: a merge that waits for a later sample (GNSS at 1 Hz while surfaced, the link's
    horizon) waits for a tick the simulator steps to only once the autopilot has commanded on that pose."""
    pilot = configs.get("uuv_autopilot")
    if pilot is None:
        return
    nav_id = topics.node_id("uuv_nav", pilot.nav_source.split("/")[2])  # uuv/nav/<instance>/pose
    ordered = getattr(configs.get(nav_id), "ordered_inputs", "off")
    if ordered in ("sensors", "all"):
        raise ConfigError(
            f'{scenario.where}: nodes.{nav_id}.config.ordered_inputs = "{ordered}": uuv_autopilot steers by '
            f'{pilot.nav_source}, and that merge would wait for samples after the pose it commands on; use "off" '
            'or "delayed_link" (link deliveries applied link_delay_s late, bit-exact)'
        )
    rate = getattr(configs.get(nav_id), "pose_rate_hz", 0.0)
    if 0 < rate < 1.0 / pilot.control_period_s:
        raise ConfigError(
            f"{scenario.where}: nodes.{nav_id}.config.pose_rate_hz = {rate:g}: uuv_autopilot steers by "
            f"{pilot.nav_source} every {pilot.control_period_s:g} s; use 0 (every AHRS sample) or >= "
            f"{1.0 / pilot.control_period_s:g}"
        )
