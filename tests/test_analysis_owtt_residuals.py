"""OWTT ranges in the analysis: each range against the true transducer-to-transducer distance,
with the lever arms of the recorded configs and the vehicles' attitudes; the estimated bias series."""

from __future__ import annotations

import json

import numpy as np
import pytest

from coopnav.analysis.metrics import Trajectory
from coopnav.analysis.owtt_residuals import range_residuals, residual_stats
from coopnav.analysis.run_data import MethodData, RunData
from coopnav.schemas import msgs

UUV_LEVER, USV_LEVER = np.array([-0.2, 0.0, -0.13]), np.array([0.5, 0.0, 0.6])
YAW_90 = (np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4))  # the UUV heads east


def recorded_run(offsets: list[float], statuses: list[str]) -> RunData:
    t = np.arange(0.0, 100.0, 0.02)
    uuv = Trajectory(t, np.column_stack([30.0 + 0 * t, t, 40.0 + 0 * t]), np.tile(YAW_90, (len(t), 1)))
    usv = Trajectory(t, np.column_stack([0 * t, 0.5 * t, 0 * t]), np.tile((1.0, 0, 0, 0), (len(t), 1)))
    events = []
    for k, (offset, status) in enumerate(zip(offsets, statuses, strict=True)):
        t_e = 10.0 + 2.0 * k
        t_a = t_e + 0.035
        transponder = np.array([30.0, t_a, 40.0]) + np.array([0.0, -0.2, -0.13])  # the lever turned east
        transceiver = np.array([0.0, 0.5 * t_e, 0.0]) + USV_LEVER
        events.append(msgs.RangeFactorEvent(method="coop", arrival_ns=int(round(t_a * 1e9)),
                                            emitted_ns=int(round(t_e * 1e9)), status=status,
                                            range_m=float(np.linalg.norm(transponder - transceiver)) + offset))  # fmt: skip
    metadata = {"config/uuv_nav-coop": {"json": json.dumps({"geometry": {"usbl_transponder": {"position_m": UUV_LEVER.tolist()}}})},
                "config/usv_usbl": {"json": json.dumps({"geometry": {"usbl_transceiver": {"position_m": USV_LEVER.tolist()}}})}}  # fmt: skip
    return RunData(path="synthetic", metadata=metadata, truth=uuv, usv_truth=usv,
                   methods={"coop": MethodData("coop", range_factors=events)})  # fmt: skip


def test_residuals_are_the_ranges_minus_the_true_transducer_distances():
    offsets = [0.1] * 8 + [20.0, -0.3]
    run = recorded_run(offsets, ["used"] * 8 + ["gated", "used"])
    t, residual, used = range_residuals(run, "coop")
    assert np.allclose(residual, offsets, atol=1e-6)  # the lever arms turned by each vehicle's attitude
    assert used.tolist() == [True] * 8 + [False, True] and np.all(np.diff(t) > 0)
    stats = residual_stats(run, "coop")
    assert stats["owtt_residual_max_m"] == pytest.approx(20.0, abs=1e-6)
    assert stats["owtt_residual_used_mean_m"] == pytest.approx((0.8 - 0.3) / 9, abs=1e-6)
    assert stats["owtt_residual_mean_m"] == pytest.approx(sum(offsets) / 10, abs=1e-6)


def test_no_residuals_without_the_levers_or_the_usv_truth():
    run = recorded_run([0.1, 0.2], ["used", "used"])
    run.metadata.pop("config/usv_usbl")
    assert range_residuals(run, "coop") is None and residual_stats(run, "coop") == {}
    run = recorded_run([0.1, 0.2], ["used", "used"])
    run.usv_truth = Trajectory.empty()
    assert residual_stats(run, "coop") == {}


def test_the_estimated_bias_series_skips_ranges_without_an_estimate():
    """RangeFactorEvent v1 carries no bias (it reads 0 and 0), a gated range before any bias variable NaN."""
    from coopnav.analysis.owtt_clock import bias_series

    events = [msgs.RangeFactorEvent(arrival_ns=1_000_000_000, emitted_ns=1, bias_m=0.0, bias_std_m=0.0),
              msgs.RangeFactorEvent(arrival_ns=2_000_000_000, emitted_ns=2, bias_m=float("nan"), bias_std_m=float("nan")),
              msgs.RangeFactorEvent(arrival_ns=3_000_000_000, emitted_ns=3, bias_m=0.4, bias_std_m=0.05)]  # fmt: skip
    t, b, s = bias_series(MethodData("coop", range_factors=events))
    assert t.tolist() == [3.0] and b.tolist() == [0.4] and s.tolist() == [0.05]


def test_usbl_ranges_against_the_truth_give_the_devices_range_scale():
    """usv/sensors/usbl measurements 1.2 % short (a sound speed the device has 1.2 % too low) plus one
    no-reply ping: the residuals and the least-squares scale against the simulator's mounts."""
    from coopnav.analysis.usbl_residuals import usbl_range_stats

    run = recorded_run([], [])
    sim = {"uuv_geometry": {"usbl_transponder": {"position_m": UUV_LEVER.tolist()}},
           "usv_geometry": {"usbl_transceiver": {"position_m": USV_LEVER.tolist()}}}  # fmt: skip
    run.metadata["config/sim"] = {"json": json.dumps(sim)}
    pings = np.arange(5.0, 95.0, 1.0)
    true = [float(np.linalg.norm(np.array([30.0, t - 0.2, 40.0 - 0.13]) - (np.array([0.0, 0.5 * t, 0.0]) + USV_LEVER)))
            for t in pings]  # fmt: skip
    run.usbl = [(int(round(t * 1e9)), True, 0.988 * r) for t, r in zip(pings, true, strict=True)]
    run.usbl.append((int(96e9), False, float("nan")))
    stats = usbl_range_stats(run)
    assert (stats["measurements"], stats["valid"]) == (91, 90)
    assert stats["range_scale"] == pytest.approx(0.988, abs=1e-9)
    assert stats["range_residual_mean_m"] == pytest.approx(-0.012 * np.mean(true), abs=1e-6)
    assert stats["range_residual_max_m"] == pytest.approx(-0.012 * max(true), abs=1e-6)
    measured = 0.988 * np.array(true)  # the slant ranges answered (the invalid ping has none)
    assert stats["slant_range_mean_m"] == pytest.approx(np.mean(measured), abs=1e-9)
    assert stats["slant_range_p95_m"] == pytest.approx(np.percentile(measured, 95), abs=1e-9)
    assert stats["slant_range_max_m"] == pytest.approx(max(measured), abs=1e-9)
    run.metadata.pop("config/sim")
    slant = {k: stats[k] for k in ("slant_range_mean_m", "slant_range_p95_m", "slant_range_max_m")}
    assert usbl_range_stats(run) == {"measurements": 91, "valid": 90} | slant  # no mounts: no residuals
    run.usbl = []
    assert usbl_range_stats(run) == {}


def test_the_estimated_range_scale_is_the_last_fixs_and_v1_events_carry_none():
    """UsblFactorEvent v1 reads 0 and 0 for the scale, a fix of a graph that estimates none NaN; the last
    fix by ping id decides (a fix offered again later keeps its last fate), reported in report.md."""
    from coopnav.analysis.tables import markdown
    from coopnav.analysis.usbl_residuals import scale_estimate_stats

    nan = float("nan")
    events = [msgs.UsblFactorEvent(ping_id=1, measured_ns=1, range_scale=0.0, range_scale_std=0.0),
              msgs.UsblFactorEvent(ping_id=2, measured_ns=2, range_scale=nan, range_scale_std=nan),
              msgs.UsblFactorEvent(ping_id=3, measured_ns=3, range_scale=0.99, range_scale_std=0.004),
              msgs.UsblFactorEvent(ping_id=4, measured_ns=5, range_scale=0.9889, range_scale_std=0.0002),
              msgs.UsblFactorEvent(ping_id=5, measured_ns=4, range_scale=0.9891, range_scale_std=0.0003)]  # fmt: skip
    stats = scale_estimate_stats(MethodData("coop", usbl_factors=events))
    assert stats == {"usbl_range_scale_final": 0.9889, "usbl_range_scale_final_std": 0.0002, "usbl_range_scale_fixes": 3}
    assert scale_estimate_stats(MethodData("coop", usbl_factors=events[:2])) == {}
    report = {"usbl": {"measurements": 10, "valid": 9, "range_residual_mean_m": -0.5, "range_residual_std_m": 0.05,
                       "range_scale": 0.98885}, "methods": {"coop": stats}}  # fmt: skip
    md = markdown(report)
    assert "range scale 0.98885" in md and "estimated the range scale (from 3 fixes): 0.98890 (σ 0.00020)" in md
    replayed = markdown({"methods": {"coop": stats}})  # a replay: the estimate, no raw measurements
    assert "## USBL ranges" in replayed and "0.98890 (σ 0.00020)" in replayed and "pings answered" not in replayed


def test_the_owtt_range_scale_series_skips_v2_events_and_reaches_report_md():
    """RangeFactorEvent v2 has no scale (it reads 0 and 0); v3 events carry the graph's scale before each range."""
    from coopnav.analysis.owtt_clock import bias_stats, range_scale_series
    from coopnav.analysis.tables import markdown

    events = [msgs.RangeFactorEvent(arrival_ns=1_000_000_000, emitted_ns=1, range_scale=0.0, range_scale_std=0.0),
              msgs.RangeFactorEvent(arrival_ns=2_000_000_000, emitted_ns=2, range_scale=0.992, range_scale_std=0.003),
              msgs.RangeFactorEvent(arrival_ns=3_000_000_000, emitted_ns=3, range_scale=0.9889, range_scale_std=0.0004,
                                    status="used")]  # fmt: skip
    t, k, s = range_scale_series(MethodData("coop", range_factors=events))
    assert t.tolist() == [2.0, 3.0] and k.tolist() == [0.992, 0.9889] and s.tolist() == [0.003, 0.0004]
    run = RunData("x")
    run.methods["coop"] = MethodData("coop", range_factors=events)
    stats = bias_stats(run, "coop")
    assert stats == {"owtt_range_scale_final": 0.9889, "owtt_range_scale_final_std": 0.0004}
    md = markdown({"methods": {"coop": {"owtt_ranges_received": 3, "owtt_ranges_used": 1, **stats}}})
    assert "range scale at the end 0.98890 (σ 0.00040)" in md


def test_the_range_scale_plot_draws_the_estimate_and_each_measurements_ratio(tmp_path):
    from coopnav.analysis.plots import range_scale

    t = np.linspace(0.0, 600.0, 300)
    series = (t, 0.989 + 0.002 * np.sin(t / 100), np.full_like(t, 4e-4))
    truth = 60.0 + 10 * np.cos(t / 50)
    range_scale("coop", series, (t, 0.989 * truth, truth), "a title", tmp_path / "with.png")
    range_scale("coop", series, None, "a title", tmp_path / "without.png")  # a recording without the truth
    assert (tmp_path / "with.png").stat().st_size > 10_000 and (tmp_path / "without.png").stat().st_size > 10_000


def test_usbl_fixes_against_the_true_transponder_give_their_error_and_consistency():
    """Fixes drawn from their own covariance are consistent (NEES ~3, ~95 % within the bound); the same
    errors with covariances four times too small read four times the NEES."""
    from coopnav.analysis.usbl_residuals import usbl_fix_stats

    run = recorded_run([], [])
    sim = {"uuv_geometry": {"usbl_transponder": {"position_m": UUV_LEVER.tolist()}}}
    run.metadata["config/sim"] = {"json": json.dumps(sim)}
    rng = np.random.default_rng(5)
    cov = np.diag([0.04, 0.09, 0.25])  # 0.2, 0.3, 0.5 m
    pings = np.arange(1.0, 99.0, 0.05)
    truth = np.column_stack([30.0 + 0 * pings, pings - 0.2, 40.0 - 0.13 + 0 * pings])  # the lever turned east
    errors = rng.multivariate_normal(np.zeros(3), cov, len(pings))
    run.usbl_fixes = [(int(round(t * 1e9)), tuple(p + e), tuple(cov.ravel())) for t, p, e in zip(pings, truth, errors, strict=True)]
    run.usbl_fixes.append((int(150e9), (0.0, 0.0, 0.0), tuple(cov.ravel())))  # after the truth ends: left out
    stats = usbl_fix_stats(run)
    assert stats["fixes"] == len(pings)
    assert stats["fix_error_rms_m"] == pytest.approx(float(np.sqrt(np.mean(np.sum(errors**2, axis=1)))), rel=1e-9)
    assert stats["fix_error_horizontal_rms_m"] == pytest.approx(np.sqrt(0.04 + 0.09), rel=0.05)
    assert stats["fix_error_vertical_rms_m"] == pytest.approx(0.5, rel=0.05)
    assert stats["fix_std_rms_m"] == pytest.approx(np.sqrt(0.04 + 0.09 + 0.25))
    assert stats["fix_nees_mean"] == pytest.approx(3.0, rel=0.06) and stats["fix_nees_xy_mean"] == pytest.approx(2.0, rel=0.06)
    assert stats["fix_within_95_pct"] == pytest.approx(95.0, abs=1.5)
    run.usbl_fixes = [(t, p, tuple((cov / 4).ravel())) for t, p, _ in run.usbl_fixes]
    assert usbl_fix_stats(run)["fix_nees_mean"] == pytest.approx(4 * stats["fix_nees_mean"], rel=1e-9)
    run.metadata.pop("config/sim")
    assert usbl_fix_stats(run) == {}  # no transponder mount: no truth to compare with


def test_the_usv_motion_is_its_roll_pitch_and_heave_about_their_means():
    from coopnav.analysis.motion import usv_motion

    t = np.arange(0.0, 200.0, 0.02)
    roll, pitch = np.radians(4.0) * np.sin(2 * np.pi * t / 5.0), np.radians(2.0) * np.cos(2 * np.pi * t / 7.0)
    # roll about x, then pitch about y: q = q_y(pitch) q_x(roll)
    cr, sr, cp, sp = np.cos(roll / 2), np.sin(roll / 2), np.cos(pitch / 2), np.sin(pitch / 2)
    q = np.column_stack([cp * cr, cp * sr, sp * cr, -sp * sr])
    heave = -0.25 + 0.3 * np.sin(2 * np.pi * t / 6.0)
    m = usv_motion(Trajectory(t, np.column_stack([0 * t, 0 * t, heave]), q))
    assert m["usv_roll_std_deg"] == pytest.approx(4.0 / np.sqrt(2), rel=0.01)
    assert m["usv_pitch_std_deg"] == pytest.approx(2.0 / np.sqrt(2), rel=0.01)
    assert m["usv_heave_std_m"] == pytest.approx(0.3 / np.sqrt(2), rel=0.01)
    assert m["usv_roll_max_deg"] == pytest.approx(4.0, abs=0.01) and m["samples"] == len(t) - 500
    assert usv_motion(Trajectory.empty()) == {}
