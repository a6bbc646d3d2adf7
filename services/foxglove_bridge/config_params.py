"""Every node's effective config as read-only parameters for the viewer (pure): Foxglove's Parameters panel lists
"<node>.<key>[.<key>...]" from the sys/config/<node> each node publishes at its start and again on a change (a
MAVLink PARAM_SET: coopnav mission param, QGroundControl), so a change shows there as it is made. Setting one from
Foxglove is refused: configs change through the vehicles' MAVLink parameters, which check them."""

from __future__ import annotations

import json

READ_ONLY = "parameters are read-only here: set a vehicle's with `coopnav mission param NAME VALUE` or QGroundControl"


def _flat(prefix: str, value, out: dict[str, object]) -> None:
    """A config's leaves by dotted name: tables opened; a list of one scalar type as it is, of ints and floats as
    floats (one type, as a parameter array is), any other as its JSON text."""
    if isinstance(value, dict):
        for k, v in value.items():
            _flat(f"{prefix}.{k}", v, out)
    elif isinstance(value, list):
        types = {type(v) for v in value}
        if len(types) <= 1 and types <= {bool, int, float, str}:
            out[prefix] = value
        elif types == {int, float}:
            out[prefix] = [float(v) for v in value]
        else:
            out[prefix] = json.dumps(value)
    elif value is not None:
        out[prefix] = value


class ConfigParams:
    def __init__(self):
        self.values: dict[str, object] = {}

    def on_config(self, node: str, config_json: str) -> dict[str, object]:
        """A node's config (JSON): the parameters it changed or added, by name."""
        try:
            config = json.loads(config_json)
        except ValueError:
            return {}
        flat: dict[str, object] = {}
        _flat(node, config, flat)
        changed = {k: v for k, v in flat.items() if self.values.get(k, ...) != v}
        self.values.update(changed)
        return changed

    def get(self, names: list[str]) -> dict[str, object]:
        """The values of `names` (every one for none) that exist."""
        values = dict(self.values)  # a copy: called from the server's thread
        return values if not names else {n: values[n] for n in names if n in values}
