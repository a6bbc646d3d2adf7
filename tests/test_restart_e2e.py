"""Processes killed mid-mission: restarted by the supervisor while the clock waits for them, the INS
navigation resumes from its checkpoint and the autopilot from its stored mission, and the UUV carries
on with its survey."""

from __future__ import annotations

import sys

import pytest

from tests.conftest import ROOT, free_port

sys.path.insert(0, str(ROOT / "tools"))
import kill_run  # noqa: E402 - tools/kill_run.py

# Submaps (keyframes) every 30 s instead of Table 2's 60, so that a run half as long (the suite's time) holds
# as many of them: the kill comes after the old graph published a trajectory (keyframes at 0 and 30 s).
SUBMAP_S = 30.0
KILL_AT_S = 40.0
LOCKSTEP_MAX_LAG_S = 1.0  # sim.lockstep_max_lag_s
DURATION_S = 75.0


def run_killing(tmp_path, *kill: str) -> tuple[dict, str]:
    """75 s of paper-high with the nodes in kill SIGKILLed at KILL_AT_S of sim time; (report, stderr)."""
    report, stderr, killed = kill_run.run_killing(tmp_path / "run", list(kill), KILL_AT_S, duration_s=DURATION_S,
                                                  port=free_port(), timeout_s=400,
                                                  extra=["--set", f"uuv_nav.submap.assemble_duration_s={SUBMAP_S:g}"])  # fmt: skip
    assert killed, stderr
    return report, stderr


def restarted_at(report: dict, node: str) -> dict[str, float]:
    events = {e["event"]: e["t_s"] for e in report["supervision"] if e["node"] == node}
    assert set(events) == {"crash", "restart"}, report["supervision"]
    # The clock waited for the departed node: restarted at about the sim time it died at, not some
    # 10-60 s later (the wall time of a restart at 7-20x real time). The clock runs on up to
    # sim.lockstep_max_lag_s past where the node was, and the events carry the supervisor's own sim time,
    # which under load lags the clock's by a second or more (a clean CI run stamped a router crash 69.0 s for
    # a kill at 70.0 s; another an autopilot's crash 39.0 s and its restart 41.64 s for a kill at 40.0 s).
    assert KILL_AT_S - 2.0 <= events["crash"] <= events["restart"] <= KILL_AT_S + LOCKSTEP_MAX_LAG_S + 2.0
    return events


@pytest.mark.system
def test_the_ins_killed_mid_mission_resumes_from_its_checkpoint_and_the_autopilot_stays_on_track(tmp_path):
    """The terrain and coop navigation are killed with it: they take up their graphs from their journals."""
    report, _ = run_killing(tmp_path, "uuv_nav-ins", "uuv_nav-coop", "uuv_nav-terrain")
    events = restarted_at(report, "uuv_nav-ins")
    out = tmp_path / "run"
    assert "resumed the filter from its checkpoint" in (out / "logs" / "uuv_nav-ins.log").read_text()
    for method in ("terrain", "coop"):
        restarted_at(report, f"uuv_nav-{method}")
        log = (out / "logs" / f"uuv_nav-{method}.log").read_text()
        assert "the pose graph taken up from its journal (2 keyframes, 1 submaps" in log, log
        assert "pings of the open submap" in log, log  # the submap assembled since 30 s goes on
        assert report["methods"][method]["ate_rmse_m"] < 0.3
        tum = [line for line in (out / f"{method}.tum").read_text().splitlines() if not line.startswith("#")]
        assert len(tum) == report["methods"][method]["keyframes"] == 3  # one graph: 0, 30 and 60 s
    ins = report["methods"]["ins"]
    # Aligned again at the origin, as before checkpoints, the INS was 50 m off after the restart and
    # the autopilot steered the UUV off its survey by it.
    assert ins["pose_rmse_m"] < 1.0 and ins["ate_rmse_m"] < 1.0
    assert report["distance_m"] > 0.9 * DURATION_S  # the UUV kept going along its mission at ~1 m/s
    tum = [float(line.split()[0]) for line in (out / "ins.tum").read_text().splitlines() if not line.startswith("#")]
    assert min(tum) < events["crash"] < max(tum)  # keyframes of both graphs, before and after the restart


@pytest.mark.system
def test_the_autopilot_killed_mid_mission_takes_up_its_stored_mission(tmp_path):
    report, _ = run_killing(tmp_path, "uuv_autopilot")
    restarted_at(report, "uuv_autopilot")
    log = (tmp_path / "run" / "logs" / "uuv_autopilot.log").read_text()
    assert "resumed from its state of" in log and ": mission, " in log
    # Without its mission the restarted autopilot left the UUV idle where it died (measured: 56 m in a
    # 300 s run killed at 37 s, against 303 m).
    assert report["distance_m"] > 0.9 * DURATION_S


@pytest.mark.system
def test_a_router_killed_mid_run_is_started_again_and_every_node_reconnects(tmp_path):
    """The router is the bus: killed, every node is cut off and the clock waits for them. The supervisor
    starts it again on the same port; the zenoh clients reconnect by themselves and the run completes
    (measured beside an undisturbed run: the same ATE to 0.1 mm, not bit-identical: what was in flight
    during the outage is lost)."""
    report, stderr = run_killing(tmp_path, "router")
    restarted_at(report, "router")
    assert "router exited with code -9: starting it again" in stderr
    assert report["distance_m"] > 0.9 * DURATION_S
    assert all(report["methods"][m]["ate_rmse_m"] < 0.3 for m in ("ins", "terrain", "coop"))
    assert report["methods"]["coop"]["usbl_fixes_used"] >= DURATION_S - 8  # of ~74 fixes in 75 s


def test_a_run_coopnav_up_refuses_fails_with_its_error_line(tmp_path, monkeypatch):
    monkeypatch.setenv("COOPNAV_CONNECT_TIMEOUT", "1")  # each try for the router that never comes
    with pytest.raises(RuntimeError, match=r"exited with 2: .*nodes\.uuv_nav-ins\.config\.bogus: Extra inputs"):
        kill_run.run_killing(tmp_path / "run", ["uuv_autopilot"], 5.0, duration_s=10.0, port=free_port(),
                             extra=["--set", "uuv_nav.bogus=1"])  # fmt: skip
