"""A ground station's side of MAVLink's parameter protocol (coopnav/mavlink_params.py is the vehicle's), on a
GcsClient: the whole list, one value, a value set. Wall-clock timeouts, as every GcsClient operation."""

from __future__ import annotations

from coopnav.gcs import GcsClient, GcsError
from coopnav.mavlink import mavlink2 as mav2
from coopnav.mavlink_params import param_name


def read_all(gcs: GcsClient, timeout_s: float = 10.0) -> dict[str, float]:
    """Every parameter, in the vehicle's order; the ones a lost PARAM_VALUE left out are asked for one by one."""
    got: dict[int, tuple[str, float]] = {}

    def handle(m):
        if m.get_type() != "PARAM_VALUE":
            return False, None, None
        got[m.param_index] = (m.param_id, m.param_value)
        missing = [i for i in range(m.param_count) if i not in got]
        if not missing:
            return True, dict(got[i] for i in range(m.param_count)), None
        return False, None, None if m.param_index + 1 in missing else _read(gcs, "", missing[0])

    return gcs._exchange(gcs.mav.param_request_list_encode(gcs.target, 0), handle, timeout_s, 2.0, "the parameter list")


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

