"""The UUV steering by the cooperative estimate (scenario paper-low-feedback), every service its own
process: the clock never waits for a command that cannot come, and the report says what it steered by
and how closely the true path followed the plan."""

from __future__ import annotations

import json
import subprocess
import sys

from coopnav.recording import iter_records
from tests.conftest import ROOT, free_port


def coop_poses(mcap) -> list[tuple]:
    """(sample time, position) of every coop pose (the publish stamp is the node clock)."""
    out = []
    for r in iter_records(str(mcap), {"uuv/nav/coop/pose"}):
        m = r.decode()
        p = m.pose.position
        out.append((m.header.sample_ns, p.x, p.y, p.z))
    return out


def test_guidance_on_the_cooperative_estimate_runs_in_lock_step_without_a_stall(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "coopnav.cli", "up", "--scenario", "paper-low-feedback", "--duration", "45",
         "--out", str(out), "--port", str(free_port()), "--quiet", "--no-plots"],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:] + r.stdout[-2000:]
    # With coop merging its fixes up to the link's horizon ("all"), each command waited for a tick the
    # simulator could step to only after it: 10 s of wall time, then a step without the command.
    sim_log = (out / "logs" / "sim.log").read_text()
    assert "stepping without it" not in sim_log, sim_log[-2000:]
    report = json.loads((out / "report.json").read_text())
    assert report["guidance_source"] == "uuv/nav/coop/pose"
    pf = report["path_following"]
    assert pf["samples"] >= 44 and 0.0 <= pf["cross_track_rms_m"] <= pf["cross_track_max_m"] < 10.0
    assert report["methods"]["coop"]["usbl_fixes_used"] >= 35  # one fix a second, from the first seconds on
    assert report["distance_m"] > 35  # it flew its transit leg
    # A replay of the recording runs coop as it ran live (delayed_link, not the replay's usual "all",
    # which would apply each fix 1 s sooner): the same pose at every AHRS sample.
    from coopnav.replay import replay

    replay(str(out / "run.mcap"), str(tmp_path / "replay.mcap"), ["coop"])
    live, replayed = coop_poses(out / "run.mcap"), coop_poses(tmp_path / "replay.mcap")
    assert len(live) > 20 * 40 and replayed == live
