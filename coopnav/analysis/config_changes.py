"""What changed in the nodes' configs while the run went on: a node publishes its effective config on
sys/config/<node> at its start and again when a ground station set one of its MAVLink parameters (or a restarted
process set its stored ones again: coopnav/mavlink_params.py); each later config is compared with the one before.

report.json's "config_changes": [{"t_s", "node", "key" (a dotted path in the node's config), "old", "new"}] in log
order ([] when nothing changed); report.md's "Configuration changed during the run".
"""

from __future__ import annotations

import json


class ConfigHistory:
    def __init__(self):
        self._last: dict[str, dict] = {}  # node -> its config as last published
        self.changes: list[dict] = []

    def on_config(self, node: str, config_json: str, t_s: float) -> None:
        try:
            config = json.loads(config_json)
        except ValueError:
            return  # not a config: nothing to compare (the recorder kept the message as it was)
        before = self._last.get(node)
        self._last[node] = config
        if before is not None:
            self.changes += [{"t_s": t_s, "node": node, "key": key, "old": old, "new": new}
                             for key, old, new in _differences(before, config)]  # fmt: skip


def _differences(before, after, prefix: str = "") -> list[tuple[str, object, object]]:
    if isinstance(before, dict) and isinstance(after, dict):
        out = []
        for key in sorted(set(before) | set(after)):
            out += _differences(before.get(key), after.get(key), f"{prefix}{key}.")
        return out
    return [] if before == after else [(prefix.rstrip("."), before, after)]


def config_changes_section(changes: list[dict]) -> list[str]:
    """report.md's "Configuration changed during the run"."""
    if not changes:
        return []
    lines = [f"- {c['t_s']:.1f} s, {c['node']}: `{c['key']}` {c['old']} → {c['new']}" for c in changes]
    return ["## Configuration changed during the run", "",
            "A ground station set these MAVLink parameters (or a restarted process set its stored ones again):", "",
            *lines, ""]  # fmt: skip
