"""NavCore end to end on a synthetic survey: ins vs coop, outputs, late/out-of-order fixes via the link."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from coopnav import schemas
from coopnav.acoustic import usbl_fix
from coopnav.schemas import msgs
from services.uuv_nav import synthetic
from services.uuv_nav.config import NavConfig
from services.uuv_nav.core import NavCore
from services.uuv_nav.messages import INPUTS, inputs_for


@pytest.fixture(scope="module")
def survey():
    return synthetic.generate(duration_s=200.0, seed=11, sensor_profile="low-cost", leg_s=80, turn_s=40,
                              usbl_std_m=(0.1, 0.1, 0.1), mbes_beams=64, terrain_size_m=400.0)


@pytest.fixture(scope="module")
def clean_runs(survey):
    return {m: run(survey, m) for m in ("ins", "coop")}


def packet(fix, t_ns):
    p = msgs.AcousticPacket(source="usv", kind=usbl_fix.KIND, payload=usbl_fix.encode(fix), tx_ns=t_ns)
    p.header.stamp_ns = t_ns
    return p


def run(survey, method, delay_s=0.0, swap_pairs=False):
    core = NavCore(NavConfig.model_validate({"sensor_profile": "low-cost", "method": method}))
    fixes = list(survey.fixes)
    if swap_pairs:
        for i in range(0, len(fixes) - 1, 2):
            fixes[i], fixes[i + 1] = fixes[i + 1], fixes[i]
    arrivals = [(f.sample_ns + int((delay_s + (1.0 if swap_pairs else 0.0)) * 1e9) + 100_000_000, f) for f in fixes]
    return core, feed(core, survey, arrivals)


def feed(core, survey, arrivals) -> list:
    """The survey's sensor messages in time order, each fix delivered (as a link packet) at its arrival time."""
    out, fi = [], 0
    for key, m in survey.messages:
        t = m.header.sample_ns
        while fi < len(arrivals) and arrivals[fi][0] <= t:
            out += core.handle("link", packet(arrivals[fi][1], arrivals[fi][0]), arrivals[fi][0])
            fi += 1
        out += core.handle(key.rsplit("/", 1)[1], m, t)
    return out


def ate(survey, out):
    traj = [m for k, m in out if k.endswith("/keyframes")][-1]
    e = [np.linalg.norm([kf.pose.position.x - survey.truth_at(kf.stamp_ns)[0][0],
                         kf.pose.position.y - survey.truth_at(kf.stamp_ns)[0][1],
                         kf.pose.position.z - survey.truth_at(kf.stamp_ns)[0][2]]) for kf in traj.keyframes]
    return float(np.sqrt(np.mean(np.square(e)))), traj


def test_coop_well_below_ins_and_all_outputs_present(survey, clean_runs):
    _, out_ins = clean_runs["ins"]
    core, out_coop = clean_runs["coop"]
    ate_ins, traj_ins = ate(survey, out_ins)
    ate_coop, traj = ate(survey, out_coop)
    assert len(traj.keyframes) == len(traj_ins.keyframes) == 4  # X0 + one per 60 s
    assert ate_coop < 0.5 * ate_ins and ate_coop < 0.15, (ate_coop, ate_ins)
    kinds = {k.split("/", 3)[3] for k, _ in out_coop}
    assert kinds == {"pose", "keyframes", "loop_closures", "usbl_factors", "submaps", "viz/pose", "viz/submap", "viz/loops"}
    # every registration tried is drawn: a line between its two keyframes, kept if accepted, 30 s if not
    loops = [m for k, m in out_coop if k.endswith("/loop_closures")]
    drawn = [e for k, m in out_coop if k.endswith("/viz/loops")
             for e in schemas.decode("foxglove.SceneUpdate", m.encode()).entities]  # fmt: skip
    assert [e.id for e in drawn] == [f"loop/{ev.target_index}/{ev.source_index}" for ev in loops]
    for e, ev in zip(drawn, loops, strict=True):
        assert e.lifetime.ToNanoseconds() == (0 if ev.accepted else 30_000_000_000) and len(e.lines[0].points) == 2
        assert {kv.key: kv.value for kv in e.metadata} == {"reason": ev.reason}
    used = [m for k, m in out_coop if k.endswith("usbl_factors") and m.status == "used"]
    assert len(used) > 0.9 * len(survey.fixes) and traj.usbl_factors == len(used)
    poses = [m for k, m in out_coop if k.endswith("/pose")]
    assert len(poses) > 15 * 200 and all(len(p.covariance) == 36 for p in poses[-5:])
    # Reported pose covariance covers the corrected pose error at the end.
    last = poses[-1]
    p_true, _ = survey.truth_at(last.header.sample_ns)
    err = np.array([last.pose.position.x, last.pose.position.y, last.pose.position.z]) - p_true
    assert np.all(np.abs(err) < 4 * np.sqrt(np.diag(np.reshape(last.covariance, (6, 6)))[:3]))
    assert core.all_counters().get("usbl:gated", 0) < 0.05 * len(survey.fixes)


def test_late_and_out_of_order_fixes_applied_at_their_measured_times(survey, clean_runs):
    core, out = run(survey, "coop", delay_s=2.5, swap_pairs=True)
    used = [m for k, m in out if k.endswith("usbl_factors") and m.status == "used"]
    assert len(used) > 0.9 * len(survey.fixes)
    assert min(m.latency_s for m in used) > 2.5  # all arrived late
    g = core.graph
    fix_times = {f.sample_ns // 1_000_000 for f in survey.fixes}
    node_ms = [t // 1_000_000 for t, k in zip(g.times, g.keys, strict=True) if chr(gtsam.Symbol(k).chr()) == "u"]
    assert node_ms == sorted(node_ms) and set(node_ms) <= fix_times  # nodes at measured times, in time order
    assert len(g.edge_index) == len(g.keys) - 1
    ate_late, _ = ate(survey, out)
    assert ate_late < 1.5 * ate(survey, clean_runs["coop"][1])[0] + 0.02


def test_a_pose_rate_thins_the_poses_to_its_grid_and_changes_no_estimate(survey):
    def poses_and_keyframes(rate_hz):
        core = NavCore(NavConfig.model_validate({"sensor_profile": "low-cost", "method": "terrain",
                                                 "pose_rate_hz": rate_hz}))
        out = feed(core, survey, [])
        poses = [m for k, m in out if k.endswith("/pose") and "viz" not in k]
        kfs = [[(kf.index, kf.pose.position.x, kf.pose.position.y) for kf in m.keyframes]
               for k, m in out if k.endswith("/keyframes")]
        return poses, kfs

    every, kfs_every = poses_and_keyframes(0.0)
    thinned, kfs_thinned = poses_and_keyframes(5.0)
    assert kfs_thinned == kfs_every and kfs_every
    period = 200_000_000
    times = [p.header.sample_ns for p in thinned]
    grid = [next(p for p in every if p.header.sample_ns >= g) for g in range(0, times[-1] + 1, period)
            if g >= every[0].header.sample_ns - period]  # the first sample at or after each multiple
    assert times == sorted({p.header.sample_ns for p in grid})
    assert abs(len(every) - 4 * len(thinned)) <= 4  # 20 Hz -> 5 Hz
    same = {p.header.sample_ns: p for p in every}
    assert all(p.pose == same[p.header.sample_ns].pose for p in thinned)  # the same estimate, fewer of them


def test_only_coop_subscribes_to_the_acoustic_link():
    assert inputs_for("coop") == INPUTS
    for method in ("ins", "terrain"):
        keys = set(inputs_for(method))
        assert keys == set(INPUTS) - {"uuv/link/rx", "uuv/link/horizon"}
        assert {"uuv/sensors/ahrs", "uuv/sensors/mbes"} <= keys


def test_methods_other_than_coop_ignore_fixes(survey):
    core, out = run(survey, "terrain")
    assert core.all_counters()["usbl_fix_ignored"] >= len(survey.fixes) - 1  # the last arrives after the end
    assert not [m for k, m in out if k.endswith("usbl_factors")]
