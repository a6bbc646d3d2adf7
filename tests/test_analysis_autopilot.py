"""report.json's "autopilot" (coopnav/analysis/autopilot.py): the UUV's modes over the run and its STATUSTEXTs."""

from __future__ import annotations

from coopnav.analysis import analyze_recording
from coopnav.analysis.autopilot import statustext_frames
from coopnav.analysis.tables import markdown, summary_table
from coopnav.mavlink import MavlinkCodec, mavlink2
from coopnav.recording import RecordingWriter
from coopnav.schemas import msgs
from tests.test_analysis_energy import truth, truth_only_report

NS = 1_000_000_000
KEY = bytes(range(32))


def status(t_s: float, mode: str, reason: str = "", home=None) -> msgs.AutopilotStatus:
    m = msgs.AutopilotStatus(mode=mode, armed=True, return_reason=reason, return_to="rally point 0" if reason else "")
    if home is not None:
        m.home_set, m.home_north_m, m.home_east_m = True, *home
    m.header.stamp_ns = int(t_s * NS)
    return m


def test_the_report_lists_the_modes_with_their_spans_and_what_the_autopilot_said(tmp_path):
    """A signed autopilot stream (telemetry and heartbeats, two STATUSTEXTs among them): mission, then a
    battery return, then holding at home."""
    uuv = MavlinkCodec(1, 1, KEY, 0)
    path = tmp_path / "run.mcap"
    with open(path, "wb") as f:
        w = RecordingWriter(f)
        w.write_msg("sim/truth/uuv", truth("uuv", [0.0, 100.0], [0.0, 100.0], 20.0))
        for s in range(0, 101):
            mode, reason = ("mission", "") if s < 60 else ("return", "battery")
            w.write_msg("uuv/autopilot/status", status(s, mode, reason, home=(2.0, -3.0) if s else None))
            frames = [uuv.mav.heartbeat_encode(12, 0, 0, 1, 4), uuv.mav.attitude_encode(s * 1000, 0, 0, 0, 0, 0, 0)]
            if s == 60:
                frames.insert(1, uuv.mav.statustext_encode(mavlink2.MAV_SEVERITY_CRITICAL,
                                                           b"battery 40.0 % - 9.0 Wh back < 30 %: returning"))  # fmt: skip
            if s == 95:
                frames.append(uuv.mav.statustext_encode(mavlink2.MAV_SEVERITY_INFO, b"home reached: holding on the surface"))
            out = msgs.MavlinkFrame(data=uuv.pack_all(frames), source="uuv")
            out.header.stamp_ns = s * NS
            w.write_msg("uuv/mavlink/out", out)
        w.finish()
    rep = analyze_recording(str(path), str(tmp_path / "out"), plots=False)
    a = rep["autopilot"]
    assert a["modes"] == [{"mode": "mission", "from_s": 0.0, "to_s": 60.0, "reason": "", "to": ""},
                          {"mode": "return", "from_s": 60.0, "to_s": 100.0, "reason": "battery", "to": "rally point 0"}]  # fmt: skip
    assert a["texts"] == [
        {"t_s": 60.0, "severity": "critical", "text": "battery 40.0 % - 9.0 Wh back < 30 %: returning"},
        {"t_s": 95.0, "severity": "info", "text": "home reached: holding on the surface"},
    ]
    assert a["home_m"] == [2.0, -3.0]
    md = markdown(rep)
    assert "Modes (uuv/autopilot/status, sim time): mission 0–60 s → return (battery, to rally point 0) 60–100 s." in md
    assert "- 95.0 s (info): home reached: holding on the surface" in md


def test_only_the_statustext_frames_are_picked_out_of_a_frame_stream():
    codec = MavlinkCodec(1, 1, None, require_signed=False)
    text = codec.mav.statustext_encode(mavlink2.MAV_SEVERITY_WARNING, b"x")
    data = codec.pack_all([codec.mav.heartbeat_encode(12, 0, 0, 1, 4), text, codec.mav.sys_status_encode(*[0] * 13)])
    picked = statustext_frames(data)
    assert [m.get_type() for m in codec.parse(picked)] == ["STATUSTEXT"]
    assert statustext_frames(data[:5]) == b"" and statustext_frames(b"\x00garbage") == b""


def test_a_recording_without_autopilot_status_has_no_section(tmp_path):
    rep = truth_only_report(tmp_path)
    assert rep["autopilot"] == {} and "## UUV autopilot" not in markdown(rep)


def test_a_uuv_gone_dark_ends_its_modes_and_the_energy_note_says_when(tmp_path):
    """The simulator's energy messages carry the cut-off (VehicleEnergy dark_ns); the autopilot's status stops there."""
    from tests.test_analysis_energy import energy

    path = tmp_path / "run.mcap"
    with open(path, "wb") as f:
        w = RecordingWriter(f)
        w.write_msg("sim/truth/uuv", truth("uuv", [0.0, 100.0], [0.0, 100.0], 20.0))
        for s in range(0, 71):
            w.write_msg("uuv/autopilot/status", status(s, "mission"))
        for s in range(0, 101, 10):
            e = energy("uuv", s, 100.0 * min(s, 70), 60.0, 100.0 if s < 70 else 0.0)
            e.dark_ns = 70 * NS if s >= 70 else 0
            w.write_msg("sim/energy/uuv", e)
        w.finish()
    rep = analyze_recording(str(path), str(tmp_path / "out"), plots=False)
    assert rep["autopilot"]["dark_s"] == 70.0 and rep["energy"]["uuv_cutoff_s"] == 70.0
    assert "usv_cutoff_s" not in rep["energy"]
    md = markdown(rep)
    assert "mission 0–70 s → dark (battery cut off) from 70 s." in md
    assert "The UUV's battery reached its cut-off at 70.0 s: dark from then on" in md
    energy_line = next(x for x in summary_table(rep).splitlines() if x.startswith("energy: UUV"))
    assert energy_line.endswith(" m, battery cut off at 70 s")
