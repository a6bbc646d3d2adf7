"""tools/qgc_links.py's LinkRules: QGroundControl's choice of the UUV's first link between its radio and a link
marked high latency (the gateway's uuv_modem_udp_target), and its MAV_CMD_CONTROL_HIGH_LATENCY on a change."""

from __future__ import annotations

import sys

from tests.conftest import ROOT

sys.path.insert(0, str(ROOT / "tools"))
from qgc_links import MODEM, RADIO, LinkRules  # noqa: E402 - tools/qgc_links.py


def _run(rules: LinkRules, heard: dict, until_s: float) -> list:
    """Ticks every 0.1 s with the UUV heard on each link at the times given; the commands sent, with their time."""
    sent = []
    for k in range(round(until_s * 10) + 1):
        t = k / 10
        for link, times in heard.items():
            if any(abs(t - h) < 1e-6 for h in times):
                sent += [(t, c.link, c.param1, c.tries) for c in rules.on_message(link, t)]
        sent += [(t, c.link, c.param1, c.tries) for c in rules.tick(t)]
    return sent


def test_the_radio_falls_silent_the_modem_link_becomes_first_and_the_reports_are_asked_for_on_it():
    rules = LinkRules()
    radio = [k * 1.0 for k in range(13)]  # a heartbeat a second until 12 s (the dive)
    sent = _run(rules, {RADIO: radio, MODEM: [14.0, 24.0]}, 30.0)
    assert sent == [(16.0, MODEM, 1.0, 1)]  # lost after 3.5 s without (checked each second), then 1 on the modem
    assert rules.primary == MODEM and RADIO in rules.lost
    assert [(t, link, what) for t, link, what in rules.events] == [
        (0.0, RADIO, "vehicle heard"), (0.0, RADIO, "first link"), (14.0, MODEM, "vehicle heard"),
        (16.0, RADIO, "communication lost"), (16.0, MODEM, "first link")]  # fmt: skip
    rules.on_ack(19.1, 0)
    assert rules.pending is None and "answered 0 after 3.1 s" in rules.events[-1][2]


def test_the_radio_back_is_first_again_and_the_reports_are_stopped_on_the_modem_link():
    rules = LinkRules()
    radio = [0.0, 1.0] + [40.0 + k for k in range(6)]  # the dive, then the surface at 40 s
    sent = _run(rules, {RADIO: radio, MODEM: [10.0, 20.0, 30.0]}, 45.0)
    assert sent == [(10.0, MODEM, 1.0, 1), (40.0, MODEM, 0.0, 1)]  # radio lost at 5 s, the modem link heard at 10 s
    assert rules.pending.param1 == 0.0  # the 0 went on the link it leaves
    assert rules.primary == RADIO and not rules.lost


def test_a_modem_link_never_counts_as_lost_and_an_unanswered_command_is_tried_three_times_120_s_apart():
    rules = LinkRules()
    sent = _run(rules, {RADIO: [0.0], MODEM: [1.0]}, 400.0)
    assert sent == [(4.0, MODEM, 1.0, 1), (124.1, MODEM, 1.0, 2), (244.1, MODEM, 1.0, 3)]
    assert rules.primary == MODEM and MODEM not in rules.lost and rules.pending is None
    assert rules.events[-1][2] == "CONTROL_HIGH_LATENCY unanswered"


def test_with_only_the_modem_link_heard_it_is_first_at_once():
    rules = LinkRules()
    assert _run(rules, {MODEM: [2.0]}, 5.0) == [(2.0, MODEM, 1.0, 1)]
