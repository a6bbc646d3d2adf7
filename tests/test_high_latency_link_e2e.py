"""The whole chain of the high-latency link, live: `coopnav up` of the short mission at 4x real time with the
gateway's second UDP link for the UUV through the USV's modem, the UUV's radio only at the surface, and
tools/qgc_links.py playing QGroundControl on both links. When the UUV dives its radio falls silent, the stand-in
makes the modem link the first and sends MAV_CMD_CONTROL_HIGH_LATENCY 1 on it: down the USV's relay and the
acoustic link to the autopilot, whose COMMAND_ACK comes back up the same way, and the UUV's HIGH_LATENCY2 reports
on the modem link."""

from __future__ import annotations

import socket
import sys
import threading

import pytest

from tests.conftest import ROOT
from tests.test_gateway import free_port
from tests.test_mission_end_e2e import run_short_mission

sys.path.insert(0, str(ROOT / "tools"))
from qgc_links import MODEM, RADIO, listen  # noqa: E402 - tools/qgc_links.py


@pytest.mark.system
def test_the_stand_in_takes_the_modem_link_when_the_uuv_dives_and_the_uuv_answers_it(tmp_path):
    radio_port, modem_port = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)
    stop, result = threading.Event(), {}

    def play() -> None:
        result["rules"], result["beats"] = listen(radio_port, modem_port, 300.0, stop=stop)

    stand_in = threading.Thread(target=play, daemon=True)
    stand_in.start()
    try:
        run_short_mission(tmp_path, [
            'scenario.speed="4"', "scenario.duration_s=60", "uuv_autopilot.radio_max_depth_m=0.5",
            f"mavlink_gateway.udp_target=127.0.0.1:{radio_port}",
            f"mavlink_gateway.uuv_modem_udp_target=127.0.0.1:{modem_port}",
        ])  # fmt: skip
    finally:
        stop.set()
        stand_in.join(timeout=10)
    rules, beats = result["rules"], result["beats"]
    events = [(link, what) for _, link, what in rules.events]
    assert events[:2] == [(RADIO, "vehicle heard"), (RADIO, "first link")], events
    lost = events.index((RADIO, "communication lost"))
    switched = events.index((MODEM, "first link"))
    assert (MODEM, "vehicle heard") in events[:switched + 1] and lost <= switched  # the dive: radio silent, modem on
    assert events[switched + 1] == (MODEM, "CONTROL_HIGH_LATENCY 1 sent (try 1)")
    answered = [what for link, what in events[switched + 1:] if what.startswith("CONTROL_HIGH_LATENCY 1 answered")]
    assert answered and answered[0].startswith("CONTROL_HIGH_LATENCY 1 answered 0 after"), events  # ACCEPTED
    assert beats[MODEM] >= 2 and beats[RADIO] >= 3, beats  # reports up the modem; radio heartbeats before the dive
