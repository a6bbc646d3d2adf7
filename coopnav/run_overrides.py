"""`coopnav up`'s run options on a scenario: --duration, --speed and --set KEY=VALUE overrides, validated."""

from __future__ import annotations

import copy

from pydantic import ValidationError

from coopnav.config import ConfigError, Scenario, format_validation_error, parse_override, with_overrides

FOXGLOVE_BRIDGE = "foxglove_bridge"


def apply_run_overrides(
    scenario: Scenario, duration: float | None = None, speed: str | None = None, sets: list[str] = (),
    foxglove_port: int | None = None,
) -> Scenario:
    """--duration/--speed, --foxglove PORT, and --set scenario.KEY=V, --set NODE.KEY=V (node config; NODE may be
    a service with instances, e.g. uuv_nav: every instance of it) or --set nodes.NODE.KEY=V (the node's own table,
    as in the scenario file: launch keys such as after or cpu_class, and config.KEY)."""
    raw = scenario.as_written()
    if foxglove_port is not None:  # the live view: the scenario's bridge node, or one in the background class
        bridge = raw["nodes"].setdefault(FOXGLOVE_BRIDGE, {"cpu_class": "background"})
        bridge["enabled"] = True
        bridge.setdefault("config", {})["port"] = foxglove_port
    if duration is not None:
        raw["scenario"]["duration_s"] = duration
    if speed is not None:
        raw["scenario"]["speed"] = speed
    for text in sets:
        path, value = parse_override(text)
        if len(path) < 2 or (path[0] == "nodes" and len(path) < 3):
            raise ConfigError(f"--set {text!r}: expected scenario.KEY=VALUE, NODE.KEY=VALUE or nodes.NODE.KEY=VALUE")
        if path[0] == "scenario":
            targets, rest = [raw["scenario"]], path[1:]
        elif path[0] == "nodes":  # the node's own table
            targets, rest = [raw["nodes"][nid] for nid in _nodes_named(raw, path[1], text, scenario)], path[2:]
        else:  # its config
            targets, rest = [raw["nodes"][nid]["config"] for nid in _nodes_named(raw, path[0], text, scenario)], path[1:]
        for target in targets:
            for p in rest[:-1]:
                target = target.setdefault(p, {})
            target[rest[-1]] = copy.deepcopy(value)  # one copy per instance: a table set in all is not shared
    try:
        out = Scenario.model_validate(raw)
    except ValidationError as e:
        raise ConfigError(format_validation_error(with_overrides(scenario.path), e)) from None
    out.path = scenario.path
    out._overridden = bool(sets) or duration is not None or speed is not None or foxglove_port is not None
    return out


def _nodes_named(raw: dict, name: str, text: str, scenario: Scenario) -> list[str]:
    """The node called name, or every instance of the service called name."""
    if name in raw["nodes"]:
        return [name]
    ids = [nid for nid in raw["nodes"] if nid.split("-", 1)[0] == name]
    if not ids:
        raise ConfigError(f"--set {text!r}: no node or service {name!r} in {scenario.path}")
    return ids
