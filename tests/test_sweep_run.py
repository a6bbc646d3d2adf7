"""A small sweep end to end with a stand-in launcher that has `coopnav up`'s options.

The sweep through the real `coopnav up` is tests/test_sweep_e2e.py.
"""

from __future__ import annotations

import csv
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest

from coopnav.analysis.sweep import run_sweep
from coopnav.analysis.sweep_def import load_definition
from coopnav.analysis.sweep_run import DEFAULT_COMMAND
from services.acoustic_link.core import FATES

FAKE_UP = Path(__file__).with_name("fake_up_for_sweep.py")
coop_ate = runpy.run_path(str(FAKE_UP))["coop_ate"]
FAKE = [
    sys.executable,
    str(FAKE_UP),
    "up",
    "--scenario",
    "{scenario}",
    "--out",
    "{out}",
    "--port",
    "{port}",
    "--quiet",
]

DEF_2X2 = """
[sweep]
name = "two-by-two"
base = "paper-high"
seeds = [1, 2]
duration_s = 60
[[sweep.axis]]
name = "latency_s"
key = "nodes.acoustic_link.config.latency_s"
values = [0.0, 2.0]
[[sweep.axis]]
name = "loss_pct"
values = [0, 50]
set = { "nodes.acoustic_link.config.p_max" = [1.0, 0.5] }
[sweep.plot]
metrics = ["ate_rmse_m", "pose_rmse_m", "mean_pe_pct"]
"""


def _rows(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def test_default_launcher_is_coopnav_up():
    assert DEFAULT_COMMAND[1:4] == ["-m", "coopnav.cli", "up"]
    assert {"{scenario}", "{out}", "{port}", "--quiet"} <= set(DEFAULT_COMMAND)


def test_2x2_sweep_runs_in_parallel_writes_csv_plots_and_resumes(tmp_path):
    (tmp_path / "d.toml").write_text(DEF_2X2)
    spec = load_definition(tmp_path / "d.toml")
    out = tmp_path / "sweep"
    result = run_sweep(spec, out, jobs=2, command=FAKE, progress=False)
    assert not result.failed, result.summary()
    rows = _rows(out / "sweep.csv")
    assert len(rows) == 8
    for r in rows:
        lat, loss, seed = float(r["latency_s"]), float(r["loss_pct"]), int(r["seed"])
        assert float(r["coop_ate_rmse_m"]) == pytest.approx(coop_ate(lat, 1 - loss / 100, seed))
        assert float(r["coop_pose_rmse_m"]) == pytest.approx(2 * coop_ate(lat, 1 - loss / 100, seed))
        assert float(r["link_delivery_ratio"]) == pytest.approx(1 - loss / 100)
        assert int(r["link_queue_drop"]) == round(loss)
        others = [f"link_{fate}" for fate in FATES if fate not in ("delivered", "queue_drop")]
        assert {c: r[c] for c in others} == dict.fromkeys(others, "0")  # a column per fate; a fate not seen counts 0
        assert r["status"] == "ok" and r["sensor_grade"] == "high-cost"
    ports = {(out / "runs" / r["run_id"] / "port").read_text() for r in rows}
    assert len(ports) == 8  # every run had its own router port
    for f in ("sweep_ate_rmse_m.png", "sweep_pose_rmse_m.png", "sweep_mean_pe_pct.png", "sweep.md"):
        assert (out / f).stat().st_size > 0
    md = (out / "sweep.md").read_text()
    ate_table, pose_table = md.split("## ate_rmse_m")[1].split("## pose_rmse_m")
    ates = [coop_ate(2.0, 0.5, 1), coop_ate(2.0, 0.5, 2)]  # ~0.40: 3 decimals (3 significant digits of 0.101)
    assert "| 2.0 | " in ate_table and f"{np.mean(ates):.4f} ± {np.std(ates):.4f} (n=2)"  # the spread 0.0005 shows in ate_table
    poses = [2 * a for a in ates]
    assert f"{np.mean(poses):.3f} ± {np.std(poses):.3f} (n=2)" in pose_table.split("## mean_pe_pct")[0]

    # resume: every report exists, so nothing runs again (a launcher that would fail is never called)
    walls = {r["run_id"]: float(r["wall_s"]) for r in rows}
    again = run_sweep(
        spec, out, jobs=2, command=[sys.executable, "-c", "raise SystemExit(9)"], progress=False
    )
    assert {o.status for o in again.outcomes.values()} == {"skipped"}
    resumed = _rows(out / "sweep.csv")
    assert len(resumed) == 8
    # each row keeps the wall time and exit code of its run (they were 0 and empty after a resume)
    assert all(float(r["wall_s"]) == walls[r["run_id"]] > 0 and r["returncode"] == "0" for r in resumed)


def test_failed_run_is_reported_and_retried_next_time(tmp_path):
    (tmp_path / "d.toml").write_text(
        DEF_2X2.replace("values = [0.0, 2.0]", "values = [0.0, 99]").replace("seeds = [1, 2]", "seeds = [1]")
    )
    spec = load_definition(tmp_path / "d.toml")
    result = run_sweep(spec, tmp_path / "s", jobs=1, command=FAKE, progress=False)
    failed = {o.run_id for o in result.failed}
    assert failed == {"latency_s=99_loss_pct=0_seed=1", "latency_s=99_loss_pct=50_seed=1"}
    assert all(o.returncode == 3 and "simulated crash" in o.message for o in result.failed)
    rows = {r["run_id"]: r for r in _rows(tmp_path / "s" / "sweep.csv")}
    assert rows["latency_s=99_loss_pct=0_seed=1"]["status"] == "failed"
    assert rows["latency_s=99_loss_pct=0_seed=1"]["coop_ate_rmse_m"] == ""
    again = run_sweep(spec, tmp_path / "s", jobs=1, command=FAKE, progress=False)
    assert {o.run_id for o in again.outcomes.values() if o.status != "skipped"} == failed


def test_a_run_that_failed_once_is_retried_and_its_failed_attempt_kept_aside(tmp_path):
    (tmp_path / "d.toml").write_text(
        DEF_2X2.replace("values = [0.0, 2.0]", "values = [44, 99]").replace("seeds = [1, 2]", "seeds = [1]")
        .replace("values = [0, 50]", "values = [0]").replace("[1.0, 0.5]", "[1.0]")
    )
    spec = load_definition(tmp_path / "d.toml")
    assert spec.retries == 1
    result = run_sweep(spec, tmp_path / "s", jobs=2, command=FAKE, progress=False)
    mended, broken = result.outcomes["latency_s=44_loss_pct=0_seed=1"], result.outcomes["latency_s=99_loss_pct=0_seed=1"]
    assert (mended.status, mended.attempts) == ("ok", 2) and "failed once" in mended.earlier[0]
    assert (broken.status, broken.attempts, broken.returncode) == ("failed", 2, 3)  # retried, failed again
    rundir = tmp_path / "s" / "runs" / mended.run_id
    assert "fake up: failed once" in (rundir / "attempt-1" / "up.log").read_text()
    assert "failed once" not in (rundir / "up.log").read_text() and (rundir / "report.json").exists()
    assert (rundir / "scenario.toml").exists() and not (rundir / "attempt-1" / "scenario.toml").exists()
    assert "ok at attempt 2; before: failed (exit 4)" in result.summary()
    rows = {r["run_id"]: r for r in _rows(tmp_path / "s" / "sweep.csv")}
    assert rows[mended.run_id]["attempts"] == "2" and rows[mended.run_id]["status"] == "ok"
    no_retry = spec.model_copy(update={"retries": 0})
    again = run_sweep(no_retry, tmp_path / "s2", jobs=2, command=FAKE, progress=False)
    assert {o.run_id: (o.status, o.attempts) for o in again.outcomes.values()} == {
        mended.run_id: ("failed", 1),
        broken.run_id: ("failed", 1),
    }


def test_run_that_only_records_is_analysed_by_the_sweep(tmp_path):
    (tmp_path / "d.toml").write_text(
        DEF_2X2.replace("values = [0.0, 2.0]", "values = [0.0]")
        .replace("values = [0, 50]", "values = [0]")
        .replace("[1.0, 0.5]", "[1.0]")
        .replace("seeds = [1, 2]", "seeds = [1]")
    )
    spec = load_definition(tmp_path / "d.toml")
    result = run_sweep(spec, tmp_path / "s", command=[*FAKE, "--mcap"], progress=False)
    (o,) = result.outcomes.values()
    assert o.status == "ok"
    rundir = tmp_path / "s" / "runs" / o.run_id
    assert (rundir / "report.json").exists() and (rundir / "coop.tum").exists()
    (row,) = _rows(tmp_path / "s" / "sweep.csv")
    assert float(row["ins_ate_rmse_m"]) > float(row["coop_ate_rmse_m"]) > 0


def test_sigterm_stops_the_sweep_and_its_runs_and_keeps_what_finished(tmp_path):
    """SIGTERM (systemd stop, kill): the run under way is stopped with its process group, no run
    starts after it, the outputs are written from the finished runs, and the exit is one line."""
    import os
    import signal
    import subprocess
    import time

    from tests.conftest import ROOT

    command = ", ".join(f'"{part}"' for part in ["{python}", str(FAKE_UP), *FAKE[2:]])
    definition = (
        DEF_2X2.replace("values = [0.0, 2.0]", "values = [0.0, 77, 2.0]")
        .replace("seeds = [1, 2]", "seeds = [1]")
        .replace("values = [0, 50]", "values = [0]")
        .replace("[1.0, 0.5]", "[1.0]")
        .replace('duration_s = 60', f"duration_s = 60\ncommand = [{command}]")
    )
    (tmp_path / "d.toml").write_text(definition)
    sweep = subprocess.Popen(
        [sys.executable, "-m", "coopnav.cli", "sweep", str(tmp_path / "d.toml"), "--out", str(tmp_path / "s"),
         "--jobs", "1", "--quiet"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    long_run = tmp_path / "s" / "runs" / "latency_s=77_loss_pct=0_seed=1"
    deadline = time.monotonic() + 60
    while not (long_run / "pid").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    launcher_pid = int((long_run / "pid").read_text())
    sweep.send_signal(signal.SIGTERM)
    out, err = sweep.communicate(timeout=30)
    assert sweep.returncode == 1
    assert err.strip().splitlines()[-1] == (
        "error: sweep interrupted: 2 of 3 runs not finished; the same command resumes it"
    )
    with pytest.raises(ProcessLookupError):
        os.kill(launcher_pid, 0)  # the run's process group was stopped, not orphaned
    rows = {r["run_id"]: r["status"] for r in _rows(tmp_path / "s" / "sweep.csv")}
    assert rows == {"latency_s=0_loss_pct=0_seed=1": "ok", "latency_s=77_loss_pct=0_seed=1": "cancelled",
                    "latency_s=2_loss_pct=0_seed=1": "cancelled"}
    assert not (tmp_path / "s" / "runs" / "latency_s=2_loss_pct=0_seed=1" / "up.log").exists()  # never started


def test_a_run_stopped_after_it_completed_counts_as_finished(tmp_path):
    import threading
    import time

    from coopnav.analysis.sweep_run import launch

    def stopped_once(latency_s: float, waits_for: str) -> str:
        rundir = tmp_path / f"lat{latency_s:g}"
        rundir.mkdir()
        (rundir / "scenario.toml").write_text(
            f'[scenario]\nname = "t"\nseed = 1\nsensor_profile = "high-cost"\n[nodes.acoustic_link.config]\nlatency_s = {latency_s}\n'
        )
        cancel = threading.Event()

        def stop_when_ready():
            while not (rundir / waits_for).exists():
                time.sleep(0.05)
            cancel.set()

        threading.Thread(target=stop_when_ready, daemon=True).start()
        return launch("t", rundir, rundir / "scenario.toml", 1, FAKE, 60, cancel).status

    assert stopped_once(55, "report.json") == "ok"  # exit 0 with its report: it had completed
    assert stopped_once(77, "pid") == "cancelled"  # stopped mid-run


def test_metrics_of_runs_without_a_report_status_are_not_plotted(tmp_path):
    from coopnav.analysis import sweep_out

    rows = [{"run_id": "a", "status": "cancelled", "latency_s": 0.0, "loss_pct": 0, "coop_ate_rmse_m": 0.03}]
    assert not sweep_out.plot_metric(rows, "latency_s", "loss_pct", [], "ate_rmse_m", tmp_path / "p.png")
    assert not (tmp_path / "p.png").exists()
    rows[0]["status"] = "ok"
    assert sweep_out.plot_metric(rows, "latency_s", "loss_pct", [], "ate_rmse_m", tmp_path / "p.png")


def test_the_survey_flown_is_a_column_set_a_plot_panel_and_a_table(tmp_path):
    from types import SimpleNamespace

    from coopnav.analysis import sweep_out
    from coopnav.analysis.sweep_def import PlotSpec

    rows = []
    for guidance, seed, xt, cov in (("ins", 1, 3.1, 99.6), ("ins", 2, 2.9, 99.4), ("coop", 1, 0.2, 99.7)):
        report = {"methods": {"coop": {"ate_rmse_m": 0.04}}, "path_following": {"survey_cross_track_rms_m": xt},
                  "coverage": {"coverage_pct": cov, "overlap_pct": 36.0, "hole_area_m2": 400.0}}
        run = SimpleNamespace(run_id=f"{guidance}-{seed}", base="paper-low", seed=seed, params={"guidance": guidance})
        outcome = SimpleNamespace(report=report, status="ok", wall_s=1.0, returncode=0, attempts=1)
        rows.append(sweep_out.row_for(run, outcome))
    assert rows[0]["survey_cross_track_rms_m"] == 3.1 and rows[2]["survey_coverage_pct"] == 99.7
    assert sweep_out.plot_metric(rows, "guidance", "", [], "coverage_pct", tmp_path / "c.png")
    md = sweep_out.markdown(rows, "guidance", "guidance", "", [], ["ate_rmse_m", "cross_track_rms_m"])
    assert "| ins | 3.000 ± 0.100 (n=2) |" in md and "Survey flown (true path)" in md
    assert "| coop | 0.0400 ± 0.0000 (n=1) |" in md  # the per-method metric stays the coop column's
    PlotSpec(metrics=["coverage_pct", "ate_rmse_m"])  # both kinds are valid plot metrics
    with pytest.raises(ValueError, match="unknown"):
        PlotSpec(metrics=["coverage"])


def test_the_usbl_fixes_and_the_usv_motion_are_a_run_panel_of_their_own(tmp_path):
    from types import SimpleNamespace

    from coopnav.analysis import sweep_out
    from coopnav.analysis.sweep_def import PlotSpec, run_panel

    rows = []
    for usbl, seed, nees, roll in (("ping", 1, 150.0, 1.9), ("ping", 2, 160.0, 2.1), ("reception", 1, 2.2, 1.9)):
        report = {"methods": {"coop": {"ate_rmse_m": 0.03}}, "usbl": {"fix_nees_mean": nees, "fix_error_rms_m": 0.5},
                  "usv_motion": {"usv_roll_std_deg": roll}}  # fmt: skip
        run = SimpleNamespace(run_id=f"{usbl}-{seed}", base="paper-high", seed=seed, params={"usbl": usbl})
        outcome = SimpleNamespace(report=report, status="ok", wall_s=1.0, returncode=0, attempts=1)
        rows.append(sweep_out.row_for(run, outcome))
    assert rows[0]["usbl_fix_nees_mean"] == 150.0 and rows[2]["usbl_usv_roll_std_deg"] == 1.9
    assert rows[0]["usbl_usv_heave_std_m"] is None  # not in that report: an empty cell
    assert run_panel("fix_nees_mean") == "usbl" and run_panel("coverage_pct") == "survey" and run_panel("ate_rmse_m") is None
    assert sweep_out.plot_metric(rows, "usbl", "", [], "fix_nees_mean", tmp_path / "n.png")
    md = sweep_out.markdown(rows, "sea", "usbl", "", [], ["fix_nees_mean"])
    assert "| ping | 155.00 ± 5.00 (n=2) |" in md and "USBL fixes and the USV" in md
    PlotSpec(metrics=["fix_nees_mean", "usv_roll_std_deg"])


def test_on_resuming_a_run_stopped_mid_way_runs_again_and_a_finished_one_is_kept(tmp_path):
    import json

    from coopnav.analysis.sweep_run import finished_report

    def rundir(name: str, status: str | None) -> Path:
        d = tmp_path / name
        d.mkdir()
        (d / "scenario.toml").write_text("[scenario]\n")
        (d / "report.json").write_text(json.dumps({"sim_time_s": 42.0}))
        if status is not None:
            (d / "outcome.json").write_text(json.dumps({"status": status, "returncode": 1, "wall_s": 3.0}))
        return d

    stopped = rundir("stopped", "cancelled")  # `coopnav up` analysed the part it ran when it was stopped
    assert finished_report(stopped) is None
    assert sorted(p.name for p in stopped.iterdir()) == ["attempt-1", "scenario.toml"]  # set aside, to run again
    assert (stopped / "attempt-1" / "report.json").exists()
    assert finished_report(rundir("done", "ok")) == {"sim_time_s": 42.0}
    assert finished_report(rundir("older", None)) == {"sim_time_s": 42.0}  # from before outcome files
    assert finished_report(rundir("incomplete", "incomplete")) == {"sim_time_s": 42.0}  # it ran to its end


def test_the_modem_frames_are_a_run_panel_with_the_shares_rebuilt_and_never_completed(tmp_path):
    from types import SimpleNamespace

    from coopnav.analysis import sweep_out
    from coopnav.analysis.sweep_def import PlotSpec, run_panel

    rows = []
    for parity, seed, rebuilt in (("on", 1, 6), ("on", 2, 10), ("off", 1, 0)):
        report = {"methods": {}, "modem_frames": {"down": {"frames": 16, "rebuilt": rebuilt, "incomplete": 4},
                                                  "up": {"frames": 64, "rebuilt": rebuilt, "incomplete": 16}}}  # fmt: skip
        run = SimpleNamespace(run_id=f"{parity}-{seed}", base="paper-high", seed=seed, params={"parity": parity})
        rows.append(sweep_out.row_for(run, SimpleNamespace(report=report, status="ok", wall_s=1.0, returncode=0,
                                                           attempts=1)))  # fmt: skip
    assert (rows[0]["modem_frames_down"], rows[0]["modem_frames_up"]) == (16, 64)
    assert rows[0]["modem_rebuilt_pct"] == pytest.approx(100 * 12 / 80)
    assert rows[0]["modem_incomplete_pct"] == pytest.approx(100 * 20 / 100)  # of the 80 made and the 20 never made
    empty = sweep_out.row_for(SimpleNamespace(run_id="x", base="b", seed=1, params={}),
                              SimpleNamespace(report={}, status="ok", wall_s=1.0, returncode=0, attempts=1))  # fmt: skip
    assert empty["modem_rebuilt_pct"] is None and run_panel("rebuilt_pct") == "modem"
    md = sweep_out.markdown(rows, "parity", "parity", "", [], ["rebuilt_pct"])
    assert "| on | 20.0 ± 5.0 (n=2) |" in md and "MAVLink through the modem" in md
    PlotSpec(metrics=["rebuilt_pct", "incomplete_pct"])


def test_a_sweep_killed_with_sigkill_takes_its_runs_with_it(tmp_path):
    """A sweep that cannot stop its runs (SIGKILL) still ends them: each `coopnav up` it started stops as on a
    SIGTERM when the sweep dies (coopnav/parent_watch.py; the stand-in installs the same stop handlers)."""
    import contextlib
    import os
    import signal
    import subprocess
    import time

    from tests.conftest import ROOT

    command = ", ".join(f'"{part}"' for part in ["{python}", str(FAKE_UP), *FAKE[2:]])
    definition = (
        DEF_2X2.replace("values = [0.0, 2.0]", "values = [66]").replace("seeds = [1, 2]", "seeds = [1]")
        .replace("values = [0, 50]", "values = [0]").replace("[1.0, 0.5]", "[1.0]")
        .replace('duration_s = 60', f"duration_s = 60\ncommand = [{command}]")
    )  # fmt: skip
    (tmp_path / "d.toml").write_text(definition)
    sweep = subprocess.Popen([sys.executable, "-m", "coopnav.cli", "sweep", str(tmp_path / "d.toml"), "--out",
                              str(tmp_path / "s"), "--jobs", "1", "--quiet"], cwd=ROOT, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)  # fmt: skip
    run = tmp_path / "s" / "runs" / "latency_s=66_loss_pct=0_seed=1"
    deadline = time.monotonic() + 60
    while not (run / "pid").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    pid = int((run / "pid").read_text())
    sweep.kill()
    sweep.wait()
    deadline = time.monotonic() + 20
    while not (run / "stopped").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    try:
        assert (run / "stopped").exists()  # it stopped as on a SIGTERM, long before its minute
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
