"""A ground station's read of a vehicle's whole parameter list (coopnav/gcs_params.read_all): the list requested
once, each value a lost PARAM_VALUE left out asked for by index once, as soon as the stream has passed it, on
silence the first one missing again (the whole list again only while none has come)."""

from __future__ import annotations

import time

import pytest

from coopnav.gcs import GcsError
from coopnav.gcs_params import read_all
from coopnav.mavlink import MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2

NAMES = [f"P{i}" for i in range(10)]


class Vehicle:
    """A GcsClient's face on a vehicle whose answers lose the PARAM_VALUEs of `lost` the first time they go."""

    def __init__(self, lost=(), silent_first_lists: int = 0):
        self.mav = MavlinkCodec(255, 190, None, require_signed=False).mav
        self.target, self.vehicle, self.retry_min_s = 1, "uuv", 0.0
        self.lost, self.silent = set(lost), silent_first_lists
        self.sent: list[tuple[str, int]] = []
        self._out: list = []

    def _value(self, i: int):
        return self.mav.param_value_encode(NAMES[i].encode(), float(i), mav2.MAV_PARAM_TYPE_REAL32, len(NAMES), i)

    def send(self, *msgs) -> None:
        for m in msgs:
            kind = m.get_type()
            self.sent.append((kind, getattr(m, "param_index", -1)))
            if kind == "PARAM_REQUEST_LIST":
                if self.silent:
                    self.silent -= 1
                    continue
                self._out += [self._value(i) for i in range(len(NAMES)) if i not in self.lost]
                self.lost.clear()
            elif kind == "PARAM_REQUEST_READ":
                self._out.append(self._value(m.param_index))

    def receive(self, timeout_s: float) -> list:
        if not self._out:
            time.sleep(min(timeout_s, 0.01))
            return []
        out, self._out = self._out[:1], self._out[1:]  # one at a time, as a slow link brings them
        return out


def test_the_list_is_asked_for_once_and_each_lost_value_by_index_once_the_stream_has_passed_it():
    vehicle = Vehicle(lost={3, 4, 7})
    t0 = time.monotonic()
    assert read_all(vehicle, timeout_s=5.0, retry_s=1.0) == {n: float(i) for i, n in enumerate(NAMES)}
    assert vehicle.sent == [("PARAM_REQUEST_LIST", -1), ("PARAM_REQUEST_READ", 3), ("PARAM_REQUEST_READ", 4),
                            ("PARAM_REQUEST_READ", 7)]  # fmt: skip
    assert time.monotonic() - t0 < 1.0  # no silence waited for: 3 and 4 asked when 5 came, 7 when 8 did


def test_a_lost_last_value_is_asked_for_after_a_silence():
    vehicle = Vehicle(lost={9})
    t0 = time.monotonic()
    assert len(read_all(vehicle, timeout_s=5.0, retry_s=0.3)) == len(NAMES)
    assert vehicle.sent == [("PARAM_REQUEST_LIST", -1), ("PARAM_REQUEST_READ", 9)]
    assert time.monotonic() - t0 >= 0.3


def test_silence_asks_for_the_list_again_only_while_no_value_has_come():
    vehicle = Vehicle(silent_first_lists=2)
    assert len(read_all(vehicle, timeout_s=5.0, retry_s=0.05)) == len(NAMES)
    assert [k for k, _ in vehicle.sent] == ["PARAM_REQUEST_LIST"] * 3


def test_no_answer_is_one_error_saying_how_many_came():
    vehicle = Vehicle(silent_first_lists=1000)
    with pytest.raises(GcsError, match=r"within 0.3 s \(0 of \? values came"):
        read_all(vehicle, timeout_s=0.3, retry_s=0.05)
