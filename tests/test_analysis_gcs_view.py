"""The ground station's picture of the UUV (coopnav/analysis/gcs_view.py): the age of the newest UUV position it
has, from radio telemetry, telemetry up the modem and the USV's traffic reports, against hand-computed values."""

import pytest

from coopnav.analysis.gcs_view import GcsView, gcs_figures, gcs_view_section
from coopnav.mavlink import MavlinkCodec

UUV, USV = MavlinkCodec(1, 1, None, require_signed=False), MavlinkCodec(2, 1, None, require_signed=False)


def position(codec, t_s: float) -> bytes:
    return codec.pack(codec.mav.global_position_int_encode(round(t_s * 1e3), 0, 0, 0, 0, 0, 0, 0, 0))


def heartbeat(codec) -> bytes:
    return codec.pack(codec.mav.heartbeat_encode(12, 0, 0, 1, 4))


def traffic(icao: int, tslc: int) -> bytes:
    return USV.pack(USV.mav.adsb_vehicle_encode(icao, 0, 0, 0, 0, 0, 0, 0, b"UUV1", 0, tslc, 0, 0))


def test_the_age_of_the_newest_position_over_radio_modem_and_traffic():
    view, t0 = GcsView(), 100.0
    for t in (0.0, 1.0, 2.0, 10.0):  # by radio, each a position 0.1 s old; silent from 2 s to 10 s
        view.on_frames("uuv/mavlink/out", position(UUV, t0 + t - 0.1) + heartbeat(UUV), t0 + t)
    view.on_frames("usv/mavlink/relayed", heartbeat(UUV) + position(UUV, t0 + 4.0), t0 + 6.0)  # up the modem: 2 s old
    view.on_frames("usv/mavlink/out", traffic(1, 3) + position(USV, t0 + 8.0) + heartbeat(USV), t0 + 8.0)  # 3 s old
    view.on_frames("usv/mavlink/out", traffic(7, 0), t0 + 9.0)  # some other traffic
    r = view.report(t0 + 12.0)
    # ages each second from t0 to t0 + 12: 0.1 0.1 0.1 1.1 2.1 3.1 | 2 (modem) 3 | 3 (traffic) 4 | 0.1 (radio) 1.1 2.1
    assert r["positions"] == {"radio": 4, "modem": 1, "traffic": 1} and r["heartbeats"] == {"radio": 4, "modem": 1}
    assert r["position_age_s"]["mean"] == pytest.approx(21.9 / 13) and r["position_age_s"]["max"] == pytest.approx(4.0)
    assert r["radio_silent_s"] == 5.0  # t0 + 5..9 s: the last radio position more than 2 s before
    silent = r["position_age_radio_silent_s"]
    assert silent["mean"] == pytest.approx((3.1 + 2 + 3 + 3 + 4) / 5) and silent["max"] == pytest.approx(4.0)
    assert r["heartbeat_gap_max_s"] == 4.0  # 2 -> 6 (the modem's) and 6 -> 10
    (line,) = [x for x in gcs_view_section(r) if x.startswith("The newest")]
    assert "1.7 s old on average" in line and "over the 5 s without the UUV's radio 3.0 s on average" in line
    assert gcs_figures(r) == {"position_age_s": pytest.approx(21.9 / 13), "heartbeat_gap_max_s": 4.0,
                              "position_age_radio_silent_s": pytest.approx(3.02)}  # sweep.csv gcs_*  # fmt: skip


def test_a_sweeps_table_of_a_ground_station_metric():
    from coopnav.analysis.sweep_out import markdown

    rows = [{"run_id": link, "status": "ok", "seed": 7, "link": link, "gcs_position_age_radio_silent_s": age}
            for link, age in [("typical", 1.3), ("harsh", 2.5)]]  # fmt: skip
    text = markdown(rows, "command-latency", "link", "", [], ["position_age_radio_silent_s"])
    assert "## position_age_radio_silent_s: the same over the seconds without the UUV's radio" in text
    assert "(The ground station's view of the UUV)" in text and "| harsh | 2.50 ± 0.00 (n=1) |" in text


def test_nothing_heard_gives_no_section():
    view = GcsView()
    view.on_frames("usv/mavlink/out", position(USV, 1.0) + heartbeat(USV), 1.0)
    assert view.report(10.0) == {} and gcs_view_section({}) == []
    assert gcs_figures({}) == {"position_age_s": None, "position_age_radio_silent_s": None, "heartbeat_gap_max_s": None}


def test_a_high_latency2_up_the_modem_is_a_position_with_its_estimates_time_and_a_heartbeat():
    fields = [0] * 27
    fields[0] = 95_500  # timestamp, ms: the estimate 4.5 s before it was heard
    report = UUV.pack(UUV.mav.high_latency2_encode(*fields))
    view = GcsView()
    view.on_frames("usv/mavlink/relayed", report, 100.0)
    view.on_frames("usv/mavlink/relayed", report, 103.0)  # the same again: no newer position
    r = view.report(103.0)
    assert r["positions"]["modem"] == 2 and r["heartbeats"] == {"radio": 0, "modem": 2}
    assert r["position_age_s"]["mean"] == pytest.approx((4.5 + 5.5 + 6.5 + 7.5) / 4)
    assert r["heartbeat_gap_max_s"] == 3.0
