"""`coopnav analyze` on synthetic recordings: full, missing a method, truncated, not an MCAP."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from coopnav.analysis import RecordingError, analyze_recording, summary_table
from coopnav.analysis.pointcloud import encode_cloud
from coopnav.analysis.reader import load_run
from coopnav.analysis.submaps import optimized_submaps
from coopnav.analysis.synthetic import SyntheticRun, write_synthetic
from coopnav.cli_analysis import register
from coopnav.geometry import euler_to_quat, set_quat, set_vec
from coopnav.recording import RecordingWriter
from coopnav.schemas import msgs

RUN = SyntheticRun(duration_s=300, truth_hz=5)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    with open(path, "wb") as f:
        written = write_synthetic(f, RUN)
    return path, written


def _expected_errors(written, method):
    kf_t = np.arange(0.0, RUN.duration_s + 1e-9, RUN.keyframe_s)
    truth, _ = RUN.truth_at(kf_t)
    return np.linalg.norm(written[method] - truth, axis=1)


def test_report_numbers_files_and_table(recording, tmp_path):
    path, written = recording
    rep = analyze_recording(str(path), str(tmp_path))
    assert rep["scenario"] == "synthetic" and rep["sensor_grade"] == "high-cost"
    assert rep["distance_m"] == pytest.approx(RUN.speed_mps * RUN.duration_s, rel=1e-6)
    assert rep["complete"] and not rep["missing"] and not rep["problems"]
    for m in ("ins", "terrain", "coop"):
        e = _expected_errors(written, m)
        got = rep["methods"][m]
        assert got["keyframes"] == len(e)
        assert got["ate_rmse_m"] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-6)
        assert got["ate_eq5_unnormalised_m"] == pytest.approx(np.sqrt(np.sum(e**2)), rel=1e-6)
        assert got["final_error_m"] == pytest.approx(e[-1], rel=1e-6)
    coop = rep["methods"]["coop"]
    n_kf = len(_expected_errors(written, "coop"))
    assert coop["usbl_fixes_received"] == 3 * n_kf and coop["usbl_fixes_gated"] == n_kf
    assert coop["loop_closures_accepted"] + coop["loop_closures_rejected"] == n_kf - 2
    # each closure measured RUN.loop_error_m off the true relative pose, with a sigma of RUN.loop_std_m
    lt = rep["methods"]["terrain"]["loop_truth"]
    assert lt["accepted"] == coop["loop_closures_accepted"] and lt["evaluated"] == n_kf - 2
    assert lt["translation_error_median_m"] == pytest.approx(RUN.loop_error_m, abs=1e-6)
    assert lt["nees_mean"] == pytest.approx((RUN.loop_error_m / RUN.loop_std_m) ** 2, rel=1e-4)
    assert lt["rejected_by_reason"]["low_overlap"]["count"] == coop["loop_closures_rejected"]
    assert "## Loop closures against the truth" in (tmp_path / "report.md").read_text()
    assert rep["methods"]["ins"]["ate_rmse_m"] > rep["methods"]["terrain"]["ate_rmse_m"] > coop["ate_rmse_m"]
    # drifting INS submaps disagree where they overlap, and lie off the true seafloor
    assert rep["methods"]["ins"]["map_vs_terrain"]["rms_m"] > coop["map_vs_terrain"]["rms_m"]
    assert rep["link"]["transmissions"] == RUN.duration_s + 1
    assert 0.6 < rep["link"]["delivery_ratio"] < 0.95
    on_disk = json.loads((tmp_path / "report.json").read_text())
    assert on_disk["methods"]["coop"]["ate_rmse_m"] == pytest.approx(coop["ate_rmse_m"])
    for f in (
        "report.md",
        "top_view.png",
        "ate_over_time.png",
        "pe_over_distance.png",
        "link.png",
        "ground_truth.tum",
        "ins.tum",
        "terrain.tum",
        "coop.tum",
    ):
        assert (tmp_path / f).stat().st_size > 0, f
    md = (tmp_path / "report.md").read_text()
    assert "| Cooperative navigation |" in md and "0.079" in md and "0.42" in md
    table = summary_table(rep)
    assert "Submap matching" in table and "2.07" in table


def test_paper_low_cost_numbers_are_the_swapped_reading():
    rep = {"sensor_grade": "low-cost", "methods": {"ins": {"ate_rmse_m": 1.0}}}
    assert "8.08" in summary_table(rep) and "0.668" in summary_table(rep)


def test_recording_lacking_methods_says_what_is_missing(tmp_path):
    path = tmp_path / "ins_only.mcap"
    with open(path, "wb") as f:
        write_synthetic(f, SyntheticRun(duration_s=120), methods=("ins",))
    rep = analyze_recording(str(path), str(tmp_path / "out"), plots=False)
    assert set(rep["methods"]) == {"ins"}
    assert any("terrain" in m for m in rep["missing"]) and any("coop" in m for m in rep["missing"])
    assert not (tmp_path / "out" / "coop.tum").exists() and (tmp_path / "out" / "ins.tum").exists()
    assert "coop" in summary_table(rep)  # the missing list is printed under the table


def test_truncated_recording_gives_a_report_for_what_it_has(tmp_path):
    buf = io.BytesIO()
    write_synthetic(buf, RUN)
    data = buf.getvalue()
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[: int(len(data) * 0.6)])
    rep = analyze_recording(str(path), str(tmp_path / "out"), plots=False)
    assert not rep["complete"] and not rep["indexed"]
    assert any("ends early" in p for p in rep["problems"])
    assert 0 < rep["sim_time_s"] < RUN.duration_s
    coop = rep["methods"]["coop"]
    assert 1 <= coop["keyframes"] < 6 and coop["ate_rmse_m"] is not None
    assert (tmp_path / "out" / "report.json").exists()


def test_unfinished_recording_without_summary_is_read(tmp_path):
    path = tmp_path / "unfinished.mcap"
    with open(path, "wb") as f:
        write_synthetic(f, SyntheticRun(duration_s=120), finish=False)
        f.flush()
    rep = analyze_recording(str(path), str(tmp_path / "out"), plots=False)
    assert not rep["indexed"] and rep["methods"]["coop"]["keyframes"] >= 1


def test_not_an_mcap_is_one_clear_error(tmp_path):
    bad = tmp_path / "notes.txt"
    bad.write_text("this is not a recording\n")
    with pytest.raises(RecordingError, match="not an MCAP"):
        load_run(bad)
    app = typer.Typer()
    register(app)
    res = CliRunner().invoke(app, ["analyze", str(bad)])
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert lines == [f"error: {bad}: not an MCAP file (bad magic bytes)"]
    res = CliRunner().invoke(app, ["analyze", str(tmp_path / "absent.mcap")])
    assert res.exit_code == 2 and "no such file" in res.output


def test_submaps_follow_their_keyframe_to_the_optimised_pose(tmp_path):
    """A cloud published in map at keyframe pose A ends where the final keyframe pose B puts it."""
    path = tmp_path / "sub.mcap"
    pose_a = (np.array([10.0, 0.0, 20.0]), euler_to_quat(0, 0, 0.0))
    pose_b = (np.array([12.0, 1.0, 20.0]), euler_to_quat(0, 0, np.pi / 2))
    local = np.array([[1.0, 0.0, 30.0], [0.0, 2.0, 31.0]])  # points in the keyframe frame
    with open(path, "wb") as f:
        w = RecordingWriter(f)
        info = msgs.SubmapInfo(method="terrain", index=3, keyframe_ns=5_000_000_000)
        info.header.stamp_ns = 5_000_000_000
        set_vec(info.keyframe_pose.position, pose_a[0])
        set_quat(info.keyframe_pose.orientation, pose_a[1])
        w.write_msg("uuv/nav/terrain/submaps", info)
        w.write(
            "uuv/nav/terrain/viz/submap",
            "foxglove.PointCloud",
            encode_cloud(local + pose_a[0], "map", 5_000_000_000).encode(),
            5_000_000_000,
        )
        traj = msgs.KeyframeTrajectory(method="terrain")
        traj.header.stamp_ns = 9_000_000_000
        kf = traj.keyframes.add(index=3, stamp_ns=5_000_000_000)
        set_vec(kf.pose.position, pose_b[0])
        set_quat(kf.pose.orientation, pose_b[1])
        w.write_msg("uuv/nav/terrain/keyframes", traj)
        w.finish()
    sub = optimized_submaps(load_run(path).methods["terrain"])
    # yaw 90 deg: body x -> map east (y), body y -> map -north
    expected = np.array([[12.0, 2.0, 50.0], [10.0, 1.0, 51.0]])
    assert sub[3] == pytest.approx(expected)


def test_keyframe_frame_clouds_without_submap_info_use_the_nearest_keyframe(tmp_path):
    """uuv_nav's form: cloud pose = keyframe pose at publish, points in the keyframe frame."""
    path = tmp_path / "sub2.mcap"
    local = np.array([[1.0, 0.0, 30.0], [0.0, 2.0, 31.0]])
    with open(path, "wb") as f:
        w = RecordingWriter(f)
        w.write(
            "uuv/nav/coop/viz/submap",
            "foxglove.PointCloud",
            encode_cloud(local, "map", 60_000_000_000, position=(10.0, 0.0, 20.0)).encode(),
            60_000_000_000,
        )
        traj = msgs.KeyframeTrajectory(method="coop")
        traj.header.stamp_ns = 70_000_000_000
        for i, (t, x) in enumerate([(0, 0.0), (60, 11.0)]):
            kf = traj.keyframes.add(index=i, stamp_ns=t * 1_000_000_000)
            set_vec(kf.pose.position, [x, 0.0, 20.0])
            set_quat(kf.pose.orientation, euler_to_quat(0, 0, 0))
        w.write_msg("uuv/nav/coop/keyframes", traj)
        w.finish()
    sub = optimized_submaps(load_run(path).methods["coop"])
    assert list(sub) == [1]
    assert sub[1] == pytest.approx(local + [11.0, 0.0, 20.0])


def test_recovered_recording_is_reported_as_such(tmp_path):
    path = tmp_path / "recovered.mcap"
    with open(path, "wb") as f:
        w = RecordingWriter(f)
        w.metadata("recovery", {"source": "runs/x/run.mcap", "messages": "1234"})
        w.finish()
    rep = analyze_recording(str(path), str(tmp_path / "out"), plots=False)
    assert rep["recovered"] and not rep["complete"]
    assert any("recovered recording" in p and "1234" in p for p in rep["problems"])


def test_corrupt_payloads_are_skipped_and_counted(tmp_path):
    path = tmp_path / "corrupt.mcap"
    buf = io.BytesIO()
    w = RecordingWriter(buf)
    for i in range(3):
        w.write("link/transmissions", "coopnav.v1.LinkTransmission", b"\xff\xff\xff" + bytes([i]), i * 1000)
    lt = msgs.LinkTransmission(direction="usv_to_uuv", delivered=True, fate="delivered", delay_s=0.5)
    w.write_msg("link/transmissions", lt, 5000)
    w.finish()
    path.write_bytes(buf.getvalue())
    rep = analyze_recording(str(path), str(tmp_path / "out"), plots=False)
    assert rep["link"]["transmissions"] == 1
    (line,) = [p for p in rep["problems"] if "undecodable" in p]
    assert line.startswith("link/transmissions: 3 undecodable message(s) skipped")


def test_a_coop_run_on_owtt_ranges_reports_them(tmp_path):
    path = tmp_path / "owtt.mcap"
    with open(path, "wb") as f:
        write_synthetic(f, SyntheticRun(duration_s=300, coop_owtt_ranges_per_keyframe=30))
    rep = analyze_recording(str(path), str(tmp_path / "out"), plots=False)
    assert rep["methods"]["coop"]["graph_owtt_ranges"] == 30 * 5  # 5 keyframes after X0 in 300 s
    assert rep["methods"]["terrain"]["graph_owtt_ranges"] == 0
    from coopnav.analysis.tables import markdown

    assert "| Cooperative navigation + 150 OWTT ranges |" in markdown(rep)


def test_supervisor_events_of_a_node_that_did_not_run_through_reach_the_report(tmp_path):
    path = tmp_path / "events.mcap"
    with open(path, "wb") as f:
        w = RecordingWriter(f)
        for t_s, node, kind, code, detail in [
            (0.0, "uuv_nav-coop", "ready", 0, ""),  # a smooth run's events are not listed
            (120.3, "uuv_nav-coop", "crash", 1, ""),
            (121.0, "uuv_nav-coop", "restart", 0, ""),
            (300.0, "usv_follower", "lost", 0, "left the bus (no liveliness) while its process runs"),
            (306.5, "usv_follower", "rejoined", 0, "back on the bus"),
            (600.0, "sim", "stop", 0, "scenario complete"),
        ]:
            ev = msgs.SupervisorEvent(node=node, event=kind, exit_code=code, detail=detail)
            ev.header.stamp_ns = int(t_s * 1e9)
            w.write_msg("sys/events", ev, int(t_s * 1e9))
        w.finish()
    rep = analyze_recording(str(path), str(tmp_path / "out"), plots=False)
    assert [(e["node"], e["event"], e["exit_code"]) for e in rep["supervision"]] == [
        ("uuv_nav-coop", "crash", 1), ("uuv_nav-coop", "restart", 0), ("usv_follower", "lost", 0),
        ("usv_follower", "rejoined", 0)]
    assert rep["supervision"][0]["t_s"] == pytest.approx(120.3)
    md = (tmp_path / "out" / "report.md").read_text()
    assert "## Supervision" in md and "- 120.3 s uuv_nav-coop crash (exit 1)" in md
    assert "- 300.0 s usv_follower lost: left the bus (no liveliness) while its process runs" in md
    assert "! 306.5 s usv_follower rejoined: back on the bus" in summary_table(rep)


def test_the_keyframes_of_a_navigation_restarted_from_its_checkpoint_are_both_graphs(tmp_path):
    """A restarted uuv_nav starts a new graph, numbering on from the old one's keyframes: the report's
    trajectory is the old graph's last trajectory up to where the new one begins, then the new one's."""

    def trajectory(first_index: int, stamps_s: list[float], east_m: float, loops: int):
        tr = msgs.KeyframeTrajectory(method="ins", loop_closures=loops)
        for i, t in enumerate(stamps_s):
            k = tr.keyframes.add(index=first_index + i, stamp_ns=int(t * 1e9))
            set_vec(k.pose.position, (t, east_m, 20.0))
            set_quat(k.pose.orientation, euler_to_quat(0.0, 0.0, 0.0))
        return tr

    path = tmp_path / "restart.mcap"
    with open(path, "wb") as f:
        w = RecordingWriter(f)
        for t_s, tr in [
            (60.0, trajectory(0, [0, 60], 0.0, 1)),
            (120.0, trajectory(0, [0, 60, 120], 0.5, 2)),  # the old graph's last: the crash is at ~130 s
            (190.0, trajectory(3, [130, 190], 1.0, 0)),  # resumed at 130 s, numbered on from 3
            (250.0, trajectory(3, [130, 190, 250], 1.5, 1)),
        ]:
            tr.header.stamp_ns = int(t_s * 1e9)
            w.write_msg("uuv/nav/ins/keyframes", tr, int(t_s * 1e9))
        w.finish()
    run = load_run(str(path))
    m = run.methods["ins"]
    assert m.keyframes.t == pytest.approx([0, 60, 120, 130, 190, 250])
    assert m.keyframes.p[:, 1].tolist() == [0.5] * 3 + [1.5] * 3  # each graph's last estimate
    assert m.keyframe_index.tolist() == [0, 1, 2, 3, 4, 5] and m.graph_loop_closures == 3


def test_the_modem_frames_each_end_put_together_come_from_its_last_status(tmp_path):
    path = tmp_path / "modem.mcap"
    with open(path, "wb") as f:
        w = RecordingWriter(f)
        for t_s, node, counters in [
            (10.0, "usv_usbl", {"relay:frames": 3}),
            (20.0, "usv_usbl", {"relay:frames": 79, "relay:frames_rebuilt": 23, "relay:frame_incomplete": 13}),
            (20.0, "uuv_autopilot", {"acoustic:frames": 16, "acoustic:frames_rebuilt": 6, "acoustic:parity_unneeded": 7}),
            (20.0, "recorder", {"relay:frames": 5}),  # another node's counter of the same name: not read
        ]:
            st = msgs.NodeStatus(node=node, counters=counters)
            st.header.stamp_ns = int(t_s * 1e9)
            w.write_msg(f"sys/status/{node}", st, int(t_s * 1e9))
        w.finish()
    rep = analyze_recording(str(path), str(tmp_path / "out"), plots=False)
    assert rep["modem_frames"] == {"down": {"frames": 16, "rebuilt": 6, "incomplete": 0},
                                   "up": {"frames": 79, "rebuilt": 23, "incomplete": 13}}  # fmt: skip
    md = (tmp_path / "out" / "report.md").read_text()
    assert ("Frames put together from their fragments: 16 down to the UUV (6 of them rebuilt from their parity "
            "fragment; 0 more begun but never completed); 79 up to the USV (23 of them") in md  # fmt: skip
    from coopnav.analysis.modem_frames import modem_frames, modem_frames_section

    assert modem_frames({"usv_usbl": {"relay:frames": 0}}) == {} and modem_frames_section({}) == []  # nothing crossed


def test_the_config_changes_a_ground_station_made_are_read_from_the_configs_published_again(tmp_path):
    import json

    from services.uuv_autopilot.config import AutopilotConfig

    path = tmp_path / "configs.mcap"
    start = AutopilotConfig()
    tuned = start.model_copy(deep=True)
    tuned.heading.kp, tuned.cruise_speed_mps = 3.0, 1.2
    with open(path, "wb") as f:
        w = RecordingWriter(f)
        for t_ns, node, cfg in [(1, "uuv_autopilot", start.model_dump_json()), (1, "sim", '{"physics_hz": 50}'),
                                (600_000_000_000, "uuv_autopilot", tuned.model_dump_json()),
                                (700_000_000_000, "sim", '{"physics_hz": 50}'),  # the same again: nothing changed
                                (800_000_000_000, "uuv_autopilot", "not json")]:  # fmt: skip
            m = msgs.NodeConfig(node=node, config_json=cfg, scenario="paper-high")
            m.header.stamp_ns = t_ns
            w.write_msg(f"sys/config/{node}", m, t_ns)
        w.finish()
    rep = analyze_recording(str(path), str(tmp_path / "out"), plots=False)
    assert rep["config_changes"] == [
        {"t_s": 600.0, "node": "uuv_autopilot", "key": "cruise_speed_mps", "old": 1.0, "new": 1.2},
        {"t_s": 600.0, "node": "uuv_autopilot", "key": "heading.kp", "old": 2.5, "new": 3.0}]  # fmt: skip
    md = (tmp_path / "out" / "report.md").read_text()
    assert "## Configuration changed during the run" in md and "- 600.0 s, uuv_autopilot: `heading.kp` 2.5 → 3.0" in md
    assert json.loads((tmp_path / "out" / "report.json").read_text())["config_changes"][1]["new"] == 3.0
