"""MAVLink's parameter protocol over a service's config model (no I/O): what a ground station's parameter editor
reads and sets (QGroundControl asks for the whole list when it connects).

A parameter is a name of at most 16 characters for a scalar number in the config (a dotted attribute path,
"heading.kp"). PARAM_REQUEST_LIST is answered with every PARAM_VALUE, PARAM_REQUEST_READ with one (by index, or
by name with index -1). PARAM_SET checks the new value as the config's own validation does (its ranges and its
checks across fields, on a copy of the whole config) and only then sets it on the live config: the answer is the
PARAM_VALUE of the new value; a refused one gets PARAM_ERROR (VALUE_OUT_OF_RANGE) and a STATUSTEXT that says why,
an unknown name PARAM_ERROR (DOES_NOT_EXIST). Values are REAL32 (an integer field takes only whole numbers).
The owner is told of each change (on_set: components that copied a value at their start take it up) and takes
them (take_changes(), for its log and its published config); `stored()` / `restore()` keep them across a restart.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import reduce

from pydantic import BaseModel, ValidationError

from coopnav.mavlink import mavlink2 as mav2

REAL32 = mav2.MAV_PARAM_TYPE_REAL32
NAME_MAX = 16  # MAVLink's param_id


@dataclass(frozen=True)
class Param:
    name: str  # MAVLink param_id
    path: str  # attribute path in the config model


def gains(prefix: str, path: str) -> list[Param]:
    """A PID's four parameters, ArduPilot's way: <prefix>_P, _I, _D, _IMAX for path.kp, .ki, .kd, .i_limit."""
    return [Param(f"{prefix}_{k}", f"{path}.{f}") for k, f in (("P", "kp"), ("I", "ki"), ("D", "kd"), ("IMAX", "i_limit"))]


class ParamServer:
    def __init__(self, mav, config: BaseModel, params: list[Param], on_set: Callable[[], None] | None = None):
        for p in params:
            if len(p.name) > NAME_MAX or not isinstance(self._get(config, p.path), int | float):
                raise ValueError(f"parameter {p.name}: a name of at most {NAME_MAX} characters for a number")
        if len({p.name for p in params}) != len(params):
            raise ValueError("parameter names repeat")
        self.mav, self.config, self.params, self.on_set = mav, config, params, on_set
        self.index = {p.name: i for i, p in enumerate(params)}
        self.changes: list[tuple[str, float, float]] = []  # (name, old, new) not yet taken by the owner
        self._set: dict[str, float] = {}  # every value set since the start, for storage
        self.counters = {"param_sets": 0, "param_refused": 0, "param_unknown": 0}
        self._texts = 0  # STATUSTEXT ids of the long ones (chunked)

    def handle(self, msg) -> list:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            return [self.value(i) for i in range(len(self.params))]
        if kind == "PARAM_REQUEST_READ":
            i = msg.param_index if msg.param_index >= 0 else self.index.get(param_name(msg.param_id), -1)
            if not 0 <= i < len(self.params):
                return [self._error(msg, mav2.MAV_PARAM_ERROR_DOES_NOT_EXIST)]
            return [self.value(i)]
        if kind == "PARAM_SET":
            return self._set_from(msg)
        return []

    def _set_from(self, msg) -> list:
        name = param_name(msg.param_id)
        if name not in self.index:
            self.counters["param_unknown"] += 1
            return [self._error(msg, mav2.MAV_PARAM_ERROR_DOES_NOT_EXIST)]
        why = self.set(name, msg.param_value)
        if why is not None:
            self.counters["param_refused"] += 1
            self._texts += 1
            text = statustext_chunks(self.mav, mav2.MAV_SEVERITY_WARNING, f"{name} {msg.param_value:.7g}: {why}",
                                     self._texts)  # fmt: skip
            return [self._error(msg, mav2.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE), *text]
        self.counters["param_sets"] += 1
        return [self.value(self.index[name])]

    def set(self, name: str, value: float) -> str | None:
        """Set a parameter if the config's validation takes it; None, or why not (one line)."""
        p = self.params[self.index[name]]
        old = self._get(self.config, p.path)
        if not math.isfinite(value):
            return "should be a finite number"
        if isinstance(old, int):
            if value != round(value):
                return "should be a whole number"
            value = int(round(value))
        else:
            value = float(f"{value:.7g}")  # what the REAL32 said (1.2, not 1.2000000476837158)
        data = self.config.model_dump()
        *parents, leaf = p.path.split(".")
        reduce(lambda d, k: d[k], parents, data)[leaf] = value
        try:
            checked = type(self.config).model_validate(data)
        except ValidationError as e:
            why = e.errors()[0]["msg"]
            return why.removeprefix("Input ").removeprefix("Value error, ")
        value = self._get(checked, p.path)
        if value == old:  # nothing changes: nothing to log, publish or keep
            return None
        setattr(reduce(getattr, parents, self.config), leaf, value)
        self.changes.append((name, float(old), float(value)))
        self._set[name] = float(value)
        if self.on_set is not None:
            self.on_set()
        return None

    def take_changes(self) -> list[tuple[str, float, float]]:
        """The (name, old, new) set since the last call, for the owner's log and its published config."""
        taken, self.changes = self.changes, []
        return taken

    def stored(self) -> dict[str, float]:
        return dict(self._set)

    def restore(self, stored: dict[str, float]) -> list[str]:
        """Set the stored values again (a restarted process); what could not be set, with why."""
        refused = []
        for name, value in stored.items():
            why = self.set(name, value) if name in self.index else "unknown"
            if why is not None:
                refused.append(f"{name}: {why}")
        return refused

    def value(self, i: int):
        """The PARAM_VALUE of the i-th parameter, as it is now."""
        p = self.params[i]
        return self.mav.param_value_encode(p.name.encode(), float(self._get(self.config, p.path)), REAL32,
                                           len(self.params), i)  # fmt: skip

    def _error(self, msg, error: int):
        return self.mav.param_error_encode(msg.get_srcSystem(), msg.get_srcComponent(), msg.param_id.encode()
                                           if isinstance(msg.param_id, str) else msg.param_id,
                                           getattr(msg, "param_index", -1), error)  # fmt: skip

    @staticmethod
    def _get(config: BaseModel, path: str):
        return reduce(getattr, path.split("."), config)


def param_name(param_id) -> str:
    """A param_id as text (pymavlink gives str or bytes; NUL-padded up to 16)."""
    text = param_id.decode(errors="replace") if isinstance(param_id, bytes) else str(param_id)
    return text.split("\0", 1)[0]


def statustext_chunks(mav, severity: int, text: str, text_id: int) -> list:
    """A STATUSTEXT, in chunks of 50 characters if it is longer (MAVLink 2's id and chunk_seq, which
    QGroundControl puts together; the last chunk is shorter than 50, an empty one if need be)."""
    data = text.encode()
    if len(data) <= 50:
        return [mav.statustext_encode(severity, data)]
    text_id = 1 + (text_id - 1) % 65535  # 0 would say "the only chunk"
    chunks = [data[i:i + 50] for i in range(0, len(data) + 1, 50)]  # fmt: skip
    return [mav.statustext_encode(severity, c, text_id, k) for k, c in enumerate(chunks)]
