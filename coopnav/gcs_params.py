"""A ground station's side of MAVLink's parameter protocol (coopnav/mavlink_params.py is the vehicle's), on a
GcsClient: the whole list, one value, a value set. Wall-clock timeouts, as every GcsClient operation."""

from __future__ import annotations

import time

from coopnav.gcs import GcsClient, GcsError
from coopnav.mavlink import mavlink2 as mav2
from coopnav.mavlink_params import param_name


def read_all(gcs: GcsClient, timeout_s: float = 10.0, retry_s: float = 2.0) -> dict[str, float]:
    """Every parameter, in the vehicle's order. The list comes as a stream in index order: a value the stream has
    passed without (a later one came) is asked for by index at once, each once; at its last value every one still
    missing; on silence the first one missing again (the whole list again only while none has come): through the
    modem a list takes minutes, and every resend of the list request would cost all of it again."""
    got: dict[int, tuple[str, float]] = {}
    asked: set[int] = set()
    count = None
    retry_s = max(retry_s, gcs.retry_min_s)
    deadline = time.monotonic() + timeout_s
    gcs.send(gcs.mav.param_request_list_encode(gcs.target, 0))
    quiet_until = time.monotonic() + retry_s
    while (left := deadline - time.monotonic()) > 0:
        for m in gcs.receive(min(retry_s, left)):
            if m.get_type() != "PARAM_VALUE":
                continue
            got[m.param_index], count = (m.param_id, m.param_value), m.param_count
            quiet_until = time.monotonic() + retry_s
            missing = [i for i in range(count) if i not in got]
            if not missing:
                return dict(got[i] for i in range(count))
            end = m.param_index >= count - 1
            for i in [i for i in missing if (end or i < m.param_index) and i not in asked]:
                gcs.send(_read(gcs, "", i))
                asked.add(i)
        if time.monotonic() >= quiet_until:
            first_missing = next(i for i in range(count) if i not in got) if count is not None else None
            gcs.send(_read(gcs, "", first_missing) if first_missing is not None
                     else gcs.mav.param_request_list_encode(gcs.target, 0))  # fmt: skip
            quiet_until = time.monotonic() + retry_s
    raise GcsError(f"{gcs.vehicle}: no answer to the parameter list within {timeout_s:g} s "
                   f"({len(got)} of {count if count is not None else '?'} values came; is the vehicle running?)")


def read(gcs: GcsClient, name: str, timeout_s: float = 5.0) -> float:
    def handle(m):
        if m.get_type() == "PARAM_VALUE" and m.param_id == name:
            return True, m.param_value, None
        if m.get_type() == "PARAM_ERROR" and param_name(m.param_id) == name:
            raise GcsError(f"{gcs.vehicle}: no parameter {name}")
        return False, None, None

    return gcs._exchange(_read(gcs, name, -1), handle, timeout_s, 0.5, f"a read of {name}")


def set_value(gcs: GcsClient, name: str, value: float, timeout_s: float = 5.0) -> float:
    """Set a parameter; its new value as the vehicle took it, or GcsError with the vehicle's reason (the STATUSTEXT
    after its PARAM_ERROR, chunks put together)."""
    refused: list[str] = []

    def handle(m):
        kind = m.get_type()
        if kind == "PARAM_VALUE" and m.param_id == name:
            return True, m.param_value, None
        if kind == "PARAM_ERROR" and param_name(m.param_id) == name:
            if m.error == mav2.MAV_PARAM_ERROR_DOES_NOT_EXIST:
                raise GcsError(f"{gcs.vehicle}: no parameter {name}")
            refused[:] = [""]
        elif kind == "STATUSTEXT" and refused and (refused[0] or m.text.startswith(f"{name} ")):
            refused[0] += m.text
            if len(m.text.encode()) < 50 or not m.id:  # the last chunk, or the only one
                raise GcsError(f"{gcs.vehicle}: {refused[0]}")
        return False, None, None

    msg = gcs.mav.param_set_encode(gcs.target, 0, name.encode(), value, mav2.MAV_PARAM_TYPE_REAL32)
    return gcs._exchange(msg, handle, timeout_s, 0.5, f"setting {name}")


def _read(gcs: GcsClient, name: str, index: int):
    return gcs.mav.param_request_read_encode(gcs.target, 0, name.encode(), index)

