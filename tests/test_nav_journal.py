"""A restarted terrain or coop process rebuilds its pose graph from the journal the old one kept."""

from __future__ import annotations

import shutil
from types import SimpleNamespace

import numpy as np
import pytest
from gtsam.symbol_shorthand import X

from coopnav.config import Scenario
from services.uuv_nav import journal, resume, synthetic
from services.uuv_nav.config import NavConfig
from services.uuv_nav.core import KEYFRAMES, NavCore
from services.uuv_nav.lie import pose
from services.uuv_nav.state_files import keep_state
from tests.test_nav_core import packet

CFG = NavConfig.model_validate({"sensor_profile": "low-cost", "method": "coop"})
SCENARIO = Scenario.model_validate({"scenario": {"name": "journal-test", "seed": 3}})
CRASH_NS = 151_000_000_000  # after keyframe 2 (keyframes every 60 s from ~6 s), 1 s after a checkpoint
FIX_DELAY_NS = 100_000_000


@pytest.fixture(scope="module")
def survey():
    return synthetic.generate(duration_s=230.0, seed=11, sensor_profile="low-cost", leg_s=80, turn_s=40,
                              usbl_std_m=(0.1, 0.1, 0.1), mbes_beams=64, terrain_size_m=400.0)


@pytest.fixture(scope="module")
def crashed(survey, tmp_path_factory):
    """The old process run up to the crash once for the module: (its core, its run dir's state/). Tests take a copy
    of the files (take_state); the core is only read."""
    run_dir = tmp_path_factory.mktemp("crashed")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("COOPNAV_RUN_DIR", str(run_dir))
        old = NavCore(CFG)
        run_process(old, survey, fake_node(), until_ns=CRASH_NS)
    return old, run_dir / "state"


def take_state(crashed, run_dir, monkeypatch) -> None:
    """run_dir as the old process left it at the crash, and the run dir of the processes started from here."""
    shutil.copytree(crashed[1], run_dir / "state")
    monkeypatch.setenv("COOPNAV_RUN_DIR", str(run_dir))


def fake_node(instance: str = "coop"):
    timers = []
    node = SimpleNamespace(config=CFG, instance=instance, scenario=SCENARIO, timers=timers, warnings=[], counts=[],
                           log=SimpleNamespace(info=lambda *a: None, warning=lambda *a: node.warnings.append(a)),
                           every=lambda period, fn: timers.append(fn), count=lambda tag: node.counts.append(tag),
                           warn_once=lambda tag, text: node.warnings.append(text), on_stop=lambda fn: None)
    return node


def run_process(core: NavCore, survey, node, after_ns: int = -1, until_ns: int = 1 << 62, at=(1 << 62, None)) -> list:
    """What the shell does with the survey's samples in (after_ns, until_ns]: handle each, append the journal,
    the checkpoint after each keyframe and every 2 s (node.timers); each fix delivered 0.1 s after it.
    at = (t_ns, fn): fn(core) before the first sample at or after t_ns."""
    kept = keep_state(node, core, f"uuv_nav-{node.instance}")
    out, fixes = [], [f for f in survey.fixes if after_ns < f.sample_ns + FIX_DELAY_NS <= until_ns]
    next_checkpoint_ns = (after_ns // 2_000_000_000 + 1) * 2_000_000_000
    for key, m in survey.messages:
        t = m.header.sample_ns
        if not after_ns < t <= until_ns:
            continue
        if t >= at[0]:
            at[1](core)
            at = (1 << 62, None)
        if t >= next_checkpoint_ns:
            node.timers[0](t)
            next_checkpoint_ns += 2_000_000_000
        while fixes and fixes[0].sample_ns + FIX_DELAY_NS <= t:
            fix = fixes.pop(0)
            out += core.handle("link", packet(fix, fix.sample_ns + FIX_DELAY_NS), t)
        n_keyframes = len(core.keyframes)
        out += core.handle(key.rsplit("/", 1)[-1], m, t)
        if kept.unsaved():
            kept.append_journal()
        if len(core.keyframes) != n_keyframes:
            kept.write_checkpoint()
    return out


def graph_poses(core: NavCore) -> dict[int, np.ndarray]:
    return {kf.index: core.graph.pose(X(kf.index)) for kf in core.keyframes}


def test_a_restarted_coop_process_replays_its_journal_into_the_graph_it_had(survey, tmp_path, monkeypatch):
    monkeypatch.setenv("COOPNAV_RUN_DIR", str(tmp_path))
    def close_a_loop(core):
        """A loop closure between keyframes 0 and 2 at their true relative pose (the synthetic survey's submaps
        do not overlap enough for registration): the journal keeps loop closures too."""
        T = [pose(*survey.truth_at(kf.t_ns)[::-1]) for kf in core.keyframes[:3]]
        assert core.graph_call("add_loop_closure", 0, 2, np.linalg.inv(T[0]) @ T[2], np.eye(6) * 1e4)

    old = NavCore(CFG)
    run_process(old, survey, fake_node(), until_ns=CRASH_NS, at=(CRASH_NS - 6_000_000_000, close_a_loop))
    at_crash = graph_poses(old)
    fixes_at_crash, loops_at_crash = old.graph.n_usbl, old.graph.n_loops
    state_dir = tmp_path / "state"
    assert (state_dir / "uuv_nav-coop.journal").stat().st_size > 50_000  # two submaps' points, ~140 fixes

    # The old process died 1 s after its last checkpoint (at 150 s): what it added since is cut off.
    new = NavCore(CFG)
    node = fake_node()
    published = run_process(new, survey, node, after_ns=CRASH_NS)
    assert new.counters["graph_replayed"] == 1 and not node.warnings[:-1]
    assert "the pose graph taken up from its journal (3 keyframes, 2 submaps, 1 loop closures" in new.warnings()[-1][1]
    # Every keyframe of the old graph is in the new one where the old one had it (the fixes of the last
    # second before the crash, cut off with the journal, moved them by millimetres at most).
    replayed = graph_poses(new)
    assert set(at_crash) <= set(replayed)
    assert max(np.linalg.norm(replayed[k][:3, 3] - at_crash[k][:3, 3]) for k in at_crash) < 0.01
    assert new.graph.n_loops == loops_at_crash and new.graph.n_usbl > fixes_at_crash
    assert new.counters["usbl:used"] > 60  # new fixes go into the old graph
    # One trajectory, numbered on without a gap, from the first keyframe of the old process.
    last = [m for key, m in published if key == KEYFRAMES][-1]
    assert [kf.index for kf in last.keyframes] == list(range(len(last.keyframes))) and len(last.keyframes) == 4
    errors = [np.linalg.norm([kf.pose.position.x, kf.pose.position.y, kf.pose.position.z]
                             - survey.truth_at(kf.stamp_ns)[0]) for kf in last.keyframes]
    assert max(errors) < 0.3


def test_without_its_journal_a_restarted_process_starts_the_graph_at_its_estimate(survey, crashed, tmp_path,
                                                                                  monkeypatch):
    take_state(crashed, tmp_path, monkeypatch)
    journal_file, checkpoint_file = tmp_path / "state" / "uuv_nav-coop.journal", tmp_path / "state" / "uuv_nav-coop.ckpt"
    whole, checkpoint = journal_file.read_bytes(), checkpoint_file.read_bytes()
    for damaged, why in ((b"", "is not a coopnav journal"), (whole[:-4000], "bytes, its checkpoint names")):
        journal_file.write_bytes(damaged)
        checkpoint_file.write_bytes(checkpoint)  # the one the old process left (the last restart wrote others)
        new, node = NavCore(CFG), fake_node()
        run_process(new, survey, node, after_ns=CRASH_NS, until_ns=CRASH_NS + 5_000_000_000)
        assert why in str(node.warnings[0][1]) and "graph journal not used" in node.warnings[0][0]
        assert node.counts == ["journal_not_used"]
        assert not new.counters["graph_replayed"] and new.counters["graph_resumed"] == 1
        assert new.index_offset == 3 and len(new.keyframes) == 1  # a new graph, numbered on from the old one's


def test_the_journal_file_keeps_whole_records_of_its_own_run(tmp_path):
    path = tmp_path / "state" / "x.journal"
    j = journal.Journal(path, "run/seed 1")
    j.append([("start", 1, np.eye(4)), ("add_keyframe", (1, 2), {"depth": None}, [])])
    mark = j.size
    j.append([("keyframe", 1, 2, np.eye(4), True, None)])
    j.close()
    assert [e[0] for e in journal.read(path, "run/seed 1", mark)] == ["start", "add_keyframe"]
    assert len(journal.read(path, "run/seed 1", path.stat().st_size)) == 3
    with pytest.raises(ValueError, match="another run's journal"):
        journal.read(path, "run/seed 2", mark)
    data = path.read_bytes()
    path.write_bytes(data[:mark] + b"\x05" + data[mark + 1 :])  # a damaged record after the mark
    with pytest.raises(ValueError, match="damaged record at byte"):
        journal.read(path, "run/seed 1", len(data))
    assert len(journal.read(path, "run/seed 1", mark)) == 2  # the part a checkpoint names is still whole
    # A restarted process carries on after the part it replayed: what came after is cut off.
    j = journal.Journal(path, "run/seed 1", keep_bytes=mark)
    j.append([("end",)])
    j.close()
    assert [e[0] for e in journal.read(path, "run/seed 1", path.stat().st_size)] == ["start", "add_keyframe", "end"]


def test_a_journal_that_cannot_be_replayed_leaves_the_graph_to_start_at_its_estimate(survey, crashed, tmp_path,
                                                                                     monkeypatch):
    take_state(crashed, tmp_path, monkeypatch)
    state = crashed[0].checkpoint()
    new = NavCore(CFG)
    path = tmp_path / "state" / "uuv_nav-coop.journal"
    entries = journal.read(path, "journal-test/seed 3", path.stat().st_size)
    new.resume_from(state, [*entries[:5], ("no_such_call", (), {}, None)])  # a journal of another code version
    for key, m in survey.messages:
        if CRASH_NS < m.header.sample_ns <= CRASH_NS + 3_000_000_000:
            new.handle(key.rsplit("/", 1)[-1], m, m.header.sample_ns)
    assert new.counters["journal_replay_failed"] == 1 and new.counters["graph_resumed"] == 1
    assert "could not be replayed (AttributeError" in dict(new.warnings())["journal_replay_failed"]
    assert new.index_offset == 3 and len(new.keyframes) == 1  # a new graph, numbered on from the old one's


def test_a_journal_with_a_second_graph_replays_the_graph_the_process_had_last(crashed, tmp_path, monkeypatch):
    """A restarted process whose replay did not happen (its checkpoint too old) starts a new graph in the same
    journal; the next restart must take up that one, not both."""
    take_state(crashed, tmp_path, monkeypatch)
    old = crashed[0]
    path = tmp_path / "state" / "uuv_nav-coop.journal"
    entries = journal.read(path, "journal-test/seed 3", path.stat().st_size)
    once, twice = NavCore(CFG), NavCore(CFG)
    resume.replay(once, entries)
    resume.replay(twice, entries + entries)
    assert len(twice.keyframes) == len(once.keyframes) == len(old.keyframes) and set(twice.submaps) == set(old.submaps)
    assert twice.graph.n_usbl == once.graph.n_usbl == old.graph.n_usbl
    assert all(np.allclose(twice.graph.pose(X(k.index)), old.graph.pose(X(k.index)), atol=1e-9) for k in old.keyframes)


def test_a_restarted_process_takes_up_the_submap_it_was_assembling(survey, crashed, tmp_path, monkeypatch):
    """The pings since the latest keyframe (ping_log.py) go into the next keyframe's submap with the new
    process's own: before, that submap held only the pings after the restart (here the last 29 s of its 60)."""
    monkeypatch.setenv("COOPNAV_RUN_DIR", str(tmp_path / "whole"))
    whole = NavCore(CFG)
    run_process(whole, survey, fake_node())
    take_state(crashed, tmp_path / "restarted", monkeypatch)
    new = NavCore(CFG)
    run_process(new, survey, fake_node(), after_ns=CRASH_NS)
    assert new.counters["submap_resumed"] == 1
    k = max(new.submaps)  # the first keyframe the new process closed: its submap spans the restart
    assert k == 3 and new.keyframes[-1].index == 3
    a, b = whole.submaps[k], new.submaps[k]
    assert b.t_start_ns == a.t_start_ns < CRASH_NS - 20_000_000_000
    # the pings of the last second before the crash, after the old process's last checkpoint, are cut off
    assert a.num_pings - 10 <= b.num_pings < a.num_pings
    assert abs(b.num_points - a.num_points) < 0.03 * a.num_points
    np.testing.assert_allclose(b.centroid_local, a.centroid_local, atol=0.5)


def test_a_submap_file_of_another_submap_is_not_taken_up(tmp_path):
    from services.uuv_nav import ping_log

    log = ping_log.PingLog(tmp_path / "n.submap", "run/seed 1")
    log.start(5)
    log.append(np.ones((4, 3)))
    log.append(np.zeros((0, 3)))
    size = log.size
    log.append(np.ones((2, 3)))
    log.close()
    pings = ping_log.read(tmp_path / "n.submap", "run/seed 1", 5, size)
    assert [p.shape for p in pings] == [(4, 3), (0, 3)] and pings[0].sum() == 12
    for run, t, limit, why in (("run/seed 2", 5, size, "another run's submap"), ("run/seed 1", 6, size, "another submap"),
                               ("run/seed 1", 5, size + 10_000, "bytes, its checkpoint names")):
        with pytest.raises(ValueError, match=why):
            ping_log.read(tmp_path / "n.submap", run, t, limit)
