"""Ground truth: the simulator's packed series round-trips, and readers take both message forms."""

import numpy as np
import pytest

from coopnav.analysis.reader import load_run
from coopnav.recording import RecordingWriter
from coopnav.schemas import msgs
from coopnav.truth import TruthColumns, truth_samples
from services.sim.body import VehicleState
from services.sim.truth import TruthSeries


def state(k: float) -> VehicleState:
    yaw = 0.1 * k
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    quat = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    return VehicleState(np.array([k, 2 * k, 3 + k]), quat, R, np.array([1.0, k, 0.0]), np.array([0, 0, 0.1]),
                        np.zeros(3), np.array([0.2, 0.0, 0.0]))  # fmt: skip


def test_series_round_trips_every_sample_and_empties():
    buf = TruthSeries("uuv")
    for k in range(5):
        buf.append(20_000_000 * (k + 1), state(k))
    msg = msgs.GroundTruthSeries.FromString(buf.flush().SerializeToString())
    assert len(buf) == 0 and buf.flush() is None
    s = truth_samples(msg)
    assert s.vehicle == "uuv" and s.t_ns.tolist() == [20_000_000 * (k + 1) for k in range(5)]
    assert np.allclose(s.position[3], [3, 6, 6]) and np.allclose(s.quat_wxyz[4], state(4).quat)
    assert np.allclose(msg.velocity_body_mps[6:9], state(2).R.T @ [1.0, 2.0, 0.0])  # body-frame velocity
    assert np.allclose(msg.current_map_mps[-3:], [0.2, 0, 0])


def test_single_sample_messages_of_older_recordings_still_read():
    old = msgs.GroundTruth(vehicle="usv")
    old.header.stamp_ns = 7_000_000_000
    old.pose.position.x, old.pose.orientation.w = 4.0, 1.0
    s = truth_samples(old)
    assert s.t_ns.tolist() == [7_000_000_000] and np.allclose(s.position, [[4, 0, 0]])


def test_a_series_with_missing_values_is_refused():
    bad = msgs.GroundTruthSeries(vehicle="uuv", sample_ns=[1, 2], position_m=[0.0] * 5)
    with pytest.raises(ValueError, match="5 values for 2 samples"):
        truth_samples(bad)


def test_columns_equal_the_per_message_samples_and_refuse_a_bad_series_whole():
    buf, series = TruthSeries("uuv"), []
    for k in range(7):
        buf.append(20_000_000 * (k + 1), state(k))
        if k in (2, 6):
            series.append(msgs.GroundTruthSeries.FromString(buf.flush().SerializeToString()))
    without_current = msgs.GroundTruthSeries()
    without_current.CopyFrom(series[0])
    without_current.ClearField("current_map_mps")
    old = msgs.GroundTruth(vehicle="uuv")
    old.header.sample_ns = 9_000_000_000
    old.pose.position.x, old.pose.orientation.w, old.current_map.x = 4.0, 1.0, 0.3
    given = [*series, without_current, old]
    columns = TruthColumns()
    for m in given:
        columns.add(m)
    with pytest.raises(ValueError, match="14 values for 5 samples of width 3"):
        columns.add(msgs.GroundTruthSeries(sample_ns=range(5), position_m=[0.0] * 15, orientation_wxyz=[1.0] * 20,
                                           velocity_map_mps=[0.0] * 15, current_map_mps=[0.0] * 14))  # fmt: skip
    one_by_one = [truth_samples(m) for m in given]
    got = columns.samples("uuv")
    assert len(columns) == len(got) == 3 + 4 + 3 + 1  # the refused series added nothing
    for field in ("t_ns", "position", "quat_wxyz", "velocity_map", "current_map"):
        want = np.concatenate([getattr(s, field) for s in one_by_one])
        np.testing.assert_array_equal(getattr(got, field), want)  # NaN where a message had no current
    assert np.isnan(got.current_map[7:10]).all() and got.current_map[10].tolist() == [0.3, 0.0, 0.0]


def test_analysis_reads_both_forms(tmp_path):
    path = tmp_path / "run.mcap"
    with open(path, "wb") as f:
        w = RecordingWriter(f)
        w.metadata("scenario", {"name": "t", "toml": '[scenario]\nname = "t"\n'})
        for k in range(3):  # the older form: one message per sample
            old = msgs.GroundTruth(vehicle="usv")
            old.header.stamp_ns = 10**8 * k
            old.pose.position.x, old.pose.orientation.w = float(k), 1.0
            w.write_msg("sim/truth/usv", old, 10**8 * k)
        buf = TruthSeries("uuv")
        for k in range(8):
            buf.append(10**8 * k, state(k))
            if k in (3, 7):
                w.write_msg("sim/truth/uuv", buf.flush(), 10**8 * k)
        w.finish()
    run = load_run(path)
    assert np.allclose(run.truth.t, 0.1 * np.arange(8)) and np.allclose(run.truth.p[:, 1], 2 * np.arange(8))
    assert np.allclose(run.usv_truth.t, 0.1 * np.arange(3)) and np.allclose(run.usv_truth.p[:, 0], np.arange(3))
