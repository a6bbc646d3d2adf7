"""A restarted navigation process resumes its filter from the checkpoint the old one wrote."""

from __future__ import annotations

import numpy as np
import pytest

from coopnav import runstate
from services.uuv_nav import checkpoint, synthetic
from services.uuv_nav.config import NavConfig
from services.uuv_nav.core import KEYFRAMES, NavCore

CFG = NavConfig.model_validate({"sensor_profile": "high-cost", "method": "ins"})


@pytest.fixture(scope="module")
def run():
    return synthetic.generate(duration_s=130.0, seed=3, sensor_profile="high-cost", leg_s=30, turn_s=15,
                              mbes_beams=32, terrain_size_m=300.0)


def feed(core: NavCore, run, after_ns: int = -1) -> list:
    out = []
    for key, m in run.messages:
        if m.header.sample_ns > after_ns:
            out += core.handle(key.rsplit("/", 1)[-1], m, m.header.sample_ns)
    return out


def position_error(core: NavCore, run) -> float:
    return float(np.linalg.norm(core.ins.ekf.p - run.p[-1]))


def test_the_checkpoint_file_round_trips_and_refuses_another_runs(tmp_path):
    core = NavCore(CFG)
    assert core.checkpoint() is None  # nothing to resume before the filter is aligned
    state = {"t_ns": np.int64(12_000_000_000), "x": np.arange(20.0), "R": np.eye(3), "R_c": np.eye(3),
             "P": np.eye(20) * 0.5, "bottom_lock": np.bool_(True)}
    path = tmp_path / "state" / "uuv_nav-ins.ckpt"
    runstate.write_atomic(path, checkpoint.encode(state, "paper-high/seed 7"))
    back, why = runstate.read(path, "paper-high/seed 7", checkpoint.decode)
    assert why == "" and set(back) == set(state)
    assert all(np.array_equal(back[k], v) for k, v in state.items())
    assert not list(path.parent.glob("*.tmp"))
    assert runstate.read(path, "paper-high/seed 8", checkpoint.decode) == (None, f"state {path} is another run's")
    whole = path.read_bytes()
    for damaged in (b"not a checkpoint", whole[: len(whole) - 8], whole[:30]):  # a stranger's file, cut short
        path.write_bytes(damaged)
        back, why = runstate.read(path, "paper-high/seed 7", checkpoint.decode)
        assert back is None and why.startswith(f"unreadable state {path}"), why
    assert runstate.read(tmp_path / "none.ckpt", "x", checkpoint.decode) == (None, runstate.NONE_KEPT)


def test_a_restarted_filter_resumes_from_its_checkpoint_instead_of_aligning_at_the_origin(run):
    whole = NavCore(CFG)
    snapshot = {}
    for key, m in run.messages:  # the old process, checkpointing at 40 s, then crashing at 41 s
        whole.handle(key.rsplit("/", 1)[-1], m, m.header.sample_ns)
        if not snapshot and m.header.sample_ns >= 40e9:
            snapshot = whole.checkpoint()
    crash_ns = 41_000_000_000
    resumed = NavCore(CFG)
    resumed.resume_from(snapshot)
    published = feed(resumed, run, after_ns=crash_ns)
    afresh = NavCore(CFG)  # what a restart did before: no GNSS under water, aligned at the origin after 30 s
    feed(afresh, run, after_ns=crash_ns)
    assert resumed.ins.counters["resumed_from_checkpoint"] == 1
    assert position_error(resumed, run) < position_error(whole, run) + 0.3
    assert position_error(afresh, run) > 10.0
    assert resumed.warnings()[-1][0] == "resumed_from_checkpoint"
    # The graph starts again at the resumed pose: its first keyframe is after the restart.
    assert resumed.keyframes[0].t_ns > crash_ns
    # ...numbered on from the old process's keyframes, so one run's keyframe numbers stay unique.
    assert int(snapshot["next_keyframe_index"]) == 1  # the origin keyframe, then a keyframe every 60 s
    last = [msg for key, msg in published if key == KEYFRAMES][-1]
    assert [k.index for k in last.keyframes] == [1, 2]


def test_a_checkpoint_older_than_max_gap_s_is_not_used(run):
    whole = NavCore(CFG)
    feed(whole, run)
    state = whole.checkpoint()
    late = NavCore(CFG)
    late.resume_from({**state, "t_ns": np.int64(1_000_000_000)})  # 1 s of sim time: long before the samples fed
    feed(late, run, after_ns=20_000_000_000)
    assert late.ins.counters["checkpoint_not_used"] == 1 and not late.ins.counters["resumed_from_checkpoint"]


def test_a_checkpoint_that_cannot_be_written_is_counted_and_the_navigation_goes_on(run, tmp_path, monkeypatch):
    from types import SimpleNamespace

    from coopnav.config import Scenario
    from services.uuv_nav.state_files import keep_state

    (tmp_path / "state").write_text("a file where the state directory should be")
    monkeypatch.setenv("COOPNAV_RUN_DIR", str(tmp_path))
    timers, counts, warnings = [], [], []
    node = SimpleNamespace(
        config=CFG, instance="ins", scenario=Scenario.model_validate({"scenario": {"name": "t"}}),
        log=SimpleNamespace(info=print, warning=print), every=lambda period, fn: timers.append(fn),
        count=counts.append, warn_once=lambda tag, text: warnings.append(text),
    )
    core = NavCore(CFG)
    kept = keep_state(node, core, "uuv_nav-ins")
    feed(core, run)
    kept.write_checkpoint()
    timers[0](0)
    assert counts == ["state_write_failed"] * 2
    assert warnings[0].startswith(f"cannot write the state {tmp_path / 'state' / 'uuv_nav-ins.ckpt'}")


def test_a_restarted_coop_graph_starts_at_its_old_estimate_not_at_the_ins_pose():
    """The fixes had corrected the low-cost INS's drift; a restarted coop process that started its graph at the
    INS pose (as before) threw that away until enough new fixes came, and claimed the filter's covariance."""
    from tests.test_nav_core import packet

    survey = synthetic.generate(duration_s=160.0, seed=5, sensor_profile="low-cost", leg_s=60, turn_s=20,
                                mbes=False, usbl_std_m=(0.1, 0.1, 0.1), dvl_loss=[(50.0, 140.0)])
    cfg = NavConfig.model_validate({"sensor_profile": "low-cost", "method": "coop"})
    crash_ns, restart_ns = 115_000_000_000, 115_250_000_000

    def feed_coop(core, after_ns=-1, until_ns=None):
        """Sensor samples after after_ns; each fix delivered 0.1 s after its measurement."""
        out, fixes = [], iter(f for f in survey.fixes if f.sample_ns + 100_000_000 > after_ns)
        fix = next(fixes, None)
        for key, m in survey.messages:
            t = m.header.sample_ns
            if until_ns is not None and t > until_ns:
                break
            while fix is not None and fix.sample_ns + 100_000_000 <= t:
                out += core.handle("link", packet(fix, fix.sample_ns + 100_000_000), t)
                fix = next(fixes, None)
            if t > after_ns:
                out += core.handle(key.rsplit("/", 1)[-1], m, t)
        return out

    old = NavCore(cfg)
    feed_coop(old, until_ns=crash_ns)
    snapshot = old.checkpoint()
    assert {"graph_pose", "graph_pose_cov"} <= set(snapshot)

    def first_pose_after_restart(state):
        core = NavCore(cfg)
        core.resume_from(state)
        out = feed_coop(core, after_ns=restart_ns, until_ns=restart_ns + 3_000_000_000)
        pose = next(m for key, m in out if key.endswith("/pose"))
        p = np.array([pose.pose.position.x, pose.pose.position.y, pose.pose.position.z])
        err = float(np.linalg.norm(p - survey.truth_at(pose.header.sample_ns)[0]))
        return core, err, np.sqrt(np.diag(np.reshape(pose.covariance, (6, 6)))[:2])

    resumed, err, std_xy = first_pose_after_restart(snapshot)
    ins_only = {k: v for k, v in snapshot.items() if not k.startswith("graph_")}
    _, err_ins_start, std_ins_start = first_pose_after_restart(ins_only)  # a checkpoint of the filter alone
    assert resumed.counters["graph_resumed"] == 1 and "at its estimate" in resumed.warnings()[-1][1]
    assert err_ins_start > 1.0  # the INS drift over a minute without bottom lock, which the fixes had removed
    assert err < 0.3 and err < 0.2 * err_ins_start, (err, err_ins_start)
    # ...and the covariance is the old graph's, not the filter's (both large here: without bottom lock the
    # dead reckoning's velocity error is a bias, so its covariance grows fast between the fixes).
    assert np.all(std_xy < 0.5 * std_ins_start), (std_xy, std_ins_start)
    # The resumed graph goes on taking fixes.
    feed_coop(resumed, after_ns=restart_ns + 3_000_000_000)
    assert resumed.counters["usbl:used"] > 25
