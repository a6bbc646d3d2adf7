"""`coopnav up` of the short mission with a scripted operator sending the UUV home through the USV's modem
(the `typical` link), the UUV's radio working only near the surface: the command goes down the acoustic link at its stamp plus the relay latency, the UUV
acts on it at the first control step its age after the delivery and answers up the link, and the operator
records the COMMAND_ACK at its delivery to the USV; the UUV's radio telemetry stops while it is under water, and a
little of it comes up the modem instead."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopnav.recording import iter_records
from coopnav.truth import truth_samples
from tests.test_mission_end_e2e import run_short_mission

AT_S = 40.0  # the operator's return
RELAY_S = 1.0  # usv_usbl.relay_latency_s (default)
AGE_S = 2.0  # uuv_autopilot.acoustic_command_age_s (default)
RADIO_DEPTH_M = 0.5  # uuv_autopilot.radio_max_depth_m
S = 1_000_000_000


@pytest.fixture(scope="module")
def operator_run(tmp_path_factory):
    return run_short_mission(tmp_path_factory.mktemp("operator"), [
        "scenario.link_profile=typical", "nodes.gcs_operator.enabled=true",
        f'gcs_operator.commands=[{{at_s={AT_S}, command="return"}}]', f"uuv_autopilot.radio_max_depth_m={RADIO_DEPTH_M}",
    ], analyze=True)  # fmt: skip


def mavlink_transmissions(mcap: str) -> dict[str, list]:
    out = {"usv_to_uuv": [], "uuv_to_usv": []}
    for m in iter_records(mcap, {"link/transmissions"}):
        t = m.decode()
        if t.kind == "mavlink":
            out[t.direction].append(t)
    return out


def ack_transmission(mcap: str):
    """The uuv_to_usv transmission that carried the COMMAND_ACK (the one the operator took at its delivery; the
    others carry the UUV's telemetry under water)."""
    (acked,) = [s for s in (m.decode() for m in iter_records(mcap, {"sys/operator/commands"})) if s.event == "acked"]
    (up,) = [t for t in mavlink_transmissions(mcap)["uuv_to_usv"] if t.delivered and t.rx_ns == acked.acked_ns]
    return up


def last_counters(mcap: str, node: str) -> dict:
    statuses = [m.decode() for m in iter_records(mcap, {f"sys/status/{node}"})]
    return dict(statuses[-1].counters) if statuses else {}


def test_the_command_goes_down_the_link_and_its_answer_comes_up(operator_run):
    mcap = str(operator_run / "run.mcap")
    late = (last_counters(mcap, "usv_usbl").get("relay:relay_late", 0), last_counters(mcap, "uuv_autopilot").get(
        "acoustic_late", 0))  # fmt: skip
    assert late == (0, 0), f"relay_late, acoustic_late = {late}: a frame came after its data time (machine load)"
    steps = [m.decode() for m in iter_records(mcap, {"sys/operator/commands"})]
    assert [(s.event, s.command, s.path, s.tries) for s in steps] == [("sent", "return", "acoustic", 1),
                                                                      ("acked", "return", "acoustic", 1)]  # fmt: skip
    sent, acked = steps
    assert sent.header.stamp_ns == sent.due_ns == round(AT_S * S)
    (down,), up = mavlink_transmissions(mcap)["usv_to_uuv"], ack_transmission(mcap)
    assert down.delivered and up.delivered
    assert down.tx_ns == round((AT_S + RELAY_S) * S)  # the relay hands it over at the stamp plus its latency
    assert down.size_bytes == 57 + 2  # a signed COMMAND_LONG and the fragment header: one 64-byte modem frame
    assert down.rx_ns - down.tx_ns == pytest.approx((down.serialization_s + down.propagation_s + down.latency_s) * S,
                                                    abs=2)  # fmt: skip
    # answered with the command of the first control step AGE_S after the delivery (tx at its next step)
    acting_step_ns = up.tx_ns - 100_000_000
    assert down.rx_ns + AGE_S * S <= acting_step_ns < down.rx_ns + (AGE_S + 0.1) * S
    assert up.size_bytes == 35 + 2  # a signed COMMAND_ACK
    assert acked.acked_ns == acked.header.stamp_ns == up.rx_ns and acked.result_name == "MAV_RESULT_ACCEPTED"


def test_the_uuv_turns_home_at_the_acting_step_and_the_report_tells_the_commands_latency(operator_run):
    mcap = str(operator_run / "run.mcap")
    up = ack_transmission(mcap)
    modes = [(s.header.stamp_ns, s.mode, s.return_reason) for s in (m.decode() for m in iter_records(mcap, {"uuv/autopilot/status"}))]
    acting_ns = up.tx_ns - 100_000_000
    # uuv/autopilot/status is a 1 Hz snapshot on the node's clock, which runs a little apart from the control
    # steps it has made (the lock-step lag; poses are not clock samples): none a second before the acting step
    # says return, every one a second after it does
    assert {m for t, m, _ in modes if t < acting_ns - S} == {"mission"}
    after = [(m, r) for t, m, r in modes if t >= acting_ns + S]
    assert after and after[0] == ("return", "command")
    import json

    report = json.loads((operator_run / "report.json").read_text())
    (cmd,) = report["operator"]["commands"]
    assert cmd["command"] == "return" and cmd["path"] == "acoustic" and cmd["result"] == "MAV_RESULT_ACCEPTED"
    assert cmd["sent_s"] == AT_S and cmd["tries"] == 1
    assert cmd["answer_s"] == pytest.approx((up.rx_ns / S) - AT_S, abs=1e-6)


def test_the_uuvs_radio_falls_silent_under_water_and_comes_back_at_the_surface(operator_run):
    mcap = str(operator_run / "run.mcap")
    t, depth = [], []
    for m in iter_records(mcap, {"sim/truth/uuv"}):
        series = truth_samples(m.decode())
        t += (series.t_ns / S).tolist()
        depth += series.position[:, 2].tolist()
    t, depth = np.array(t), np.array(depth)
    under = t[depth > RADIO_DEPTH_M + 0.5]  # clearly under water by the truth (the gate is on the estimate)
    assert len(under) and under[-1] - under[0] > 30.0
    out = np.array([m.decode().header.stamp_ns / S for m in iter_records(mcap, {"uuv/mavlink/out"})])
    assert np.any(out < under[0]) and np.any(out > under[-1])  # on the surface before the dive and back home
    assert not np.any((out > under[0] + 1.0) & (out < under[-1] - 1.0))
    (status,) = [m.decode() for m in iter_records(mcap, {"sys/status/uuv_autopilot"})][-1:]
    assert status.counters["radio_submerged_unsent"] > 30  # a heartbeat a second at least
    # ... while its HIGH_LATENCY2 (mode, position, battery in one frame) comes up the modem every 10 s, signed by the
    # UUV, on the USV relay's topic for the ground stations: the mode turns to return (5) after the command
    from coopnav import high_latency
    from coopnav.mavlink import MavlinkCodec, load_key

    ground = MavlinkCodec(255, 190, load_key("default"), 1)
    relayed = [(m.decode().header.stamp_ns / S, a) for m in iter_records(mcap, {"usv/mavlink/relayed"})
               for a in ground.parse(m.decode().data)]  # fmt: skip
    beats = [(t, high_latency.heartbeat_fields(a).custom_mode) for t, a in relayed
             if a.get_type() == "HIGH_LATENCY2" and a.get_srcSystem() == 1]  # fmt: skip
    sent_s = [10.0 * (t // 10.0) for t, _ in beats]  # from the first control step at or after each 10 s
    # up within 3 s: two fragments and the parity, 0.51 s of air time apart, the last needed when one is lost
    assert len(beats) >= 3 and all(t - s < 3.0 for (t, _), s in zip(beats, sent_s, strict=True)), beats
    assert all(np.interp(sent_s, t, depth) > RADIO_DEPTH_M - 0.2), beats  # only under water (the gate: the estimate)
    modes = [mode for _, mode in beats]
    assert 1 in modes and modes[-1] == 5 and modes == sorted(modes), modes
    kinds = {a.get_type() for _, a in relayed if a.get_srcSystem() == 1}
    assert {"HIGH_LATENCY2", "COMMAND_ACK"} <= kinds and "GLOBAL_POSITION_INT" not in kinds, kinds


def test_the_usv_reports_the_submerged_uuv_as_traffic_near_where_it_is(operator_run):
    from coopnav.config import load_scenario
    from coopnav.geoframe import geo_frame, map_point
    from coopnav.mavlink import MavlinkCodec
    from coopnav.uuv_status import FLAG_RETURN

    mcap = str(operator_run / "run.mcap")
    truth = {}
    for m in iter_records(mcap, {"sim/truth/uuv"}):
        series = truth_samples(m.decode())
        truth.update(zip((series.t_ns // 100_000_000).tolist(), series.position.tolist(), strict=True))  # 0.1 s bins
    geo = geo_frame(load_scenario(str(operator_run / "scenario.toml")).scenario)
    reader = MavlinkCodec(0, 0, None, require_signed=False)
    reports = []
    for m in iter_records(mcap, {"usv/mavlink/out"}):
        f = m.decode()
        reports += [(f.header.stamp_ns, a) for a in reader.parse(f.data) if a.get_type() == "ADSB_VEHICLE"]
    assert len(reports) > 40 and all(a.ICAO_address == 1 and a.callsign == "UUV1" for _, a in reports)
    errors = []
    for stamp, a in reports:
        t = stamp // 100_000_000 - a.tslc * 10  # the position's time, within a second (tslc is whole seconds)
        if t in truth:
            errors.append(math.dist(map_point(geo, a.lat / 1e7, a.lon / 1e7), truth[t][:2]))
    assert len(errors) > 40 and max(errors) < 5.0  # a USBL fix or the UUV's estimate, at ~1 m/s
    assert any(a.squawk & FLAG_RETURN for _, a in reports)  # the UUV's status says it is returning


def test_the_report_tells_how_old_the_ground_stations_picture_of_the_uuv_was(operator_run):
    import json

    g = json.loads((operator_run / "report.json").read_text())["ground_station"]
    assert g["positions"]["radio"] > 0 and g["positions"]["modem"] >= 3 and g["positions"]["traffic"] > 40, g
    assert g["heartbeats"]["modem"] >= 3 and g["radio_silent_s"] > 30.0, g
    # under water the USV's traffic report (its USBL fix, every second) keeps the picture fresh, the modem's
    # telemetry every 10 s the mode and battery; by radio on the surface it is a fraction of a second old
    assert g["position_age_radio_silent_s"]["max"] < 5.0 and g["position_age_s"]["p95"] < 3.0, g
    assert 5.0 < g["heartbeat_gap_max_s"] <= 30.0, g  # 1 s by radio; 10 s up the modem, or 20 if one is lost
    md = (operator_run / "report.md").read_text()
    assert "## The ground station's view of the UUV" in md and "up the modem" in md
