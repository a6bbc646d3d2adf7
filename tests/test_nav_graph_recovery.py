"""PoseGraph survives a failed iSAM2 update: rebuilt from the kept factors, retried once, else dropped.

Failures are forced two ways: a wrapper around gtsam.ISAM2 that, like GTSAM, puts the update into the
graph and then raises (for updates creating a chosen variable); and genuinely degenerate input that
makes GTSAM itself raise (a NaN INS edge with the configured QR; a zero-information edge with Cholesky).
"""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import U, X

from services.uuv_nav import graph as graph_mod
from services.uuv_nav.config import GraphConfig, RegistrationConfig
from services.uuv_nav.graph import NotInGraph, PoseGraph

from .test_nav_graph import LEVER, S, drifting_odometry, fix_at, truth

KF_S = 60
REAL_ISAM2 = gtsam.ISAM2


class PoisonedISAM2:
    """A real ISAM2 whose next `times` updates that insert `key` are applied and then raise."""

    key: int = 0
    times: int = 0

    def __init__(self, params):
        self._isam = REAL_ISAM2(params)

    def update(self, *args):
        cls = type(self)
        if args and cls.times > 0 and args[1].exists(cls.key):
            cls.times -= 1
            self._isam.update(*args)  # GTSAM has taken the factors when elimination fails
            raise RuntimeError(f"Indeterminate linear system detected near variable {gtsam.Symbol(cls.key)} (injected)")
        return self._isam.update(*args)

    def __getattr__(self, name):
        return getattr(self._isam, name)


@pytest.fixture
def poison(monkeypatch):
    def arm(key: int, times: int) -> None:
        PoisonedISAM2.key, PoisonedISAM2.times = key, times
        monkeypatch.setattr(graph_mod.gtsam, "ISAM2", PoisonedISAM2)

    return arm


def new_graph(cfg=None) -> PoseGraph:
    g = PoseGraph(cfg or GraphConfig(), RegistrationConfig(), LEVER)
    g.initialize(0, truth(0), np.diag([1e-8] * 3 + [1e-4] * 3))
    return g


def mission(g: PoseGraph, odo, keyframe_s=(60, 120, 180, 240, 300), fixes_s=(30, 150, 210, 270)):
    """Keyframes with fixes in between, then a late fix at 90 s that splits the X(1)-X(2) INS edge."""
    results, t_prev = [], 0
    for k, t_s in enumerate(keyframe_s, start=1):
        results.append(g.add_keyframe(k, t_s * S, odo, depth=(20.0, 0.05)))
        for f_s in (f for f in fixes_s if t_prev < f <= t_s):
            g.add_usbl_fix(f_s * S, f_s, *fix_at(f_s * S), t_s * S, odo, 0)
        t_prev = t_s
    late = g.add_usbl_fix(90 * S, 90, *fix_at(90 * S), 200 * S, odo, 0)  # delivered at 200 s (age gate 120 s)
    return results, late


def max_pose_difference(a: PoseGraph, b: PoseGraph) -> float:
    assert a.keys == b.keys and a.times == b.times
    return max(np.abs(a.pose(k) - b.pose(k)).max() for k in a.keys)


def kept_factors_match_isam(g: PoseGraph) -> bool:
    fg = g.isam.getFactorsUnsafe()
    live = {i for i in range(fg.size()) if fg.exists(i)}
    return live == set(g._factors) and all(fg.at(i).keys() == g._factors[i].keys() for i in live)


def test_injected_failure_is_rebuilt_and_retried_and_matches_a_graph_that_never_failed(poison):
    odo = drifting_odometry()
    ref = new_graph()
    _, ref_late = mission(ref, odo)
    poison(X(3), times=1)
    g = new_graph()
    added, late = mission(g, odo)
    assert all(added) and late.status == ref_late.status == "used" and late.node == U(4)
    c = g.counters
    assert c["graph_update_failed"] == 1 and c["graph_rebuilt"] == 1 and c["graph_retry_used"] == 1
    assert c["graph_factors_dropped"] == 0
    assert "RuntimeError" in g.failures[0] and "x3" in g.failures[0]
    # The late fix removed the X(1)-X(2) edge by its remapped index: same graph as the reference.
    assert (X(1), X(2)) not in g.edge_index and (X(1), U(4)) in g.edge_index and (U(4), X(2)) in g.edge_index
    assert len(g.edge_index) == len(g.keys) - 1
    assert kept_factors_match_isam(g)
    assert max_pose_difference(g, ref) < 1e-3
    for t, k in zip(g.times, g.keys, strict=True):
        assert np.linalg.norm(g.pose(k)[:3, 3] - truth(t)[:3, 3]) < 0.3


def test_update_failing_again_on_retry_is_dropped_and_the_graph_carries_on(poison):
    odo = drifting_odometry()
    poison(U(1), times=2)  # the fix at 150 s creates U(1): fails, and fails again on the retry
    g = new_graph()
    added, late = mission(g, odo)
    assert all(added) and late.status == "used"
    assert g.counters["graph_update_failed"] == 2 and g.counters["graph_rebuilt"] == 2
    assert g.counters["graph_factors_dropped"] == 3  # INS edge in, INS edge out, transponder factor
    assert 150 * S not in g.times and (X(2), X(3)) in g.edge_index
    assert g.n_usbl == 4 and len(g.edge_index) == len(g.keys) - 1 and kept_factors_match_isam(g)
    # Equal to a graph that never saw that fix (its U keys shifted by one: compare by time).
    ref = new_graph()
    mission(ref, odo, fixes_s=(30, 210, 270))
    for t, k in zip(g.times, g.keys, strict=True):
        k_ref = ref.keys[ref.times.index(t)]
        assert np.abs(g.pose(k) - ref.pose(k_ref)).max() < 1e-3


def test_nan_ins_edge_makes_gtsam_raise_and_the_keyframe_is_dropped():
    """Genuinely degenerate: NaN INS motion; with QR (the configured factorization) GTSAM raises at the
    back-substitution after the update, and again on the retry."""
    odo_ok = drifting_odometry()

    def odo(t1, t2):
        T, Sig = odo_ok(t1, t2)
        if t2 == 180 * S:
            T = T.copy()
            T[0, 3] = np.nan
        return T, Sig

    g = new_graph(GraphConfig(factorization="QR"))
    for k, t_s in enumerate((60, 120), start=1):
        assert g.add_keyframe(k, t_s * S, odo, depth=(20.0, 0.05))
    assert not g.add_keyframe(3, 180 * S, odo, depth=(20.0, 0.05))
    assert g.counters["graph_update_failed"] == 2 and g.counters["graph_factors_dropped"] == 2
    assert "Indeterminant" in g.failures[0] or "Indeterminate" in g.failures[0]
    assert g.keys == [X(0), X(1), X(2)]
    with pytest.raises(NotInGraph):
        g.pose(X(3))
    # The next keyframe reuses the index (as NavCore does) and chains from X(2).
    assert g.add_keyframe(3, 240 * S, odo, depth=(20.0, 0.05))
    assert g.add_usbl_fix(200 * S, 1, *fix_at(200 * S), 240 * S, odo, 0).status == "used"
    assert g.keys == [X(0), X(1), X(2), U(0), X(3)] and kept_factors_match_isam(g)
    ref = new_graph()
    for k, t_s in enumerate((60, 120, 240), start=1):
        ref.add_keyframe(k, t_s * S, odo_ok, depth=(20.0, 0.05))
    ref.add_usbl_fix(200 * S, 1, *fix_at(200 * S), 240 * S, odo_ok, 0)
    assert max_pose_difference(g, ref) < 1e-3


def test_zero_information_edge_with_cholesky_is_saved_by_the_weak_prior():
    """Genuinely degenerate for Cholesky: an INS edge that says nothing about translation, no depth factor."""
    odo_ok = drifting_odometry()

    def odo(t1, t2):
        T, Sig = odo_ok(t1, t2)
        if t2 == 180 * S:
            Sig = np.diag([1e-8] * 3 + [np.inf] * 3)  # zero translation information
        return T, Sig

    g = new_graph(GraphConfig(factorization="CHOLESKY", depth_factor=False))
    assert all(g.add_keyframe(k, t_s * S, odo) for k, t_s in enumerate((60, 120, 180), start=1))
    assert g.counters["graph_update_failed"] == 1 and g.counters["graph_retry_used"] == 1
    assert g.counters["graph_factors_dropped"] == 0
    # X(3) is held by the weak prior at its INS guess; a fix then pins it and later keyframes follow.
    assert g.add_usbl_fix(180 * S, 1, *fix_at(180 * S), 190 * S, odo, 0).status == "used"
    assert g.add_keyframe(4, 240 * S, odo)
    assert np.linalg.norm(g.pose(X(3))[:3, 3] - truth(180 * S)[:3, 3]) < 0.3
    assert np.linalg.norm(g.pose(X(4))[:3, 3] - truth(240 * S)[:3, 3]) < 0.5


def test_navcore_drops_a_keyframe_gtsam_rejects_and_keeps_navigating(poison):
    from services.uuv_nav import synthetic

    from .test_nav_core import ate, run

    survey = synthetic.generate(duration_s=190.0, seed=11, sensor_profile="low-cost", leg_s=80, turn_s=40,
                                usbl_std_m=(0.1, 0.1, 0.1), mbes_beams=32, terrain_size_m=300.0)
    _, clean = run(survey, "coop")
    poison(X(2), times=2)
    core, out = run(survey, "coop")
    c = core.all_counters()
    assert c["graph_update_failed"] == 2 and c["keyframe_dropped"] == 1 and c["graph_factors_dropped"] >= 1
    assert core.warnings()[0][0] == "graph_update_failed" and "x2" in core.warnings()[0][1]
    # Keyframe bookkeeping follows the graph: indices 0..n-1, the same times, one trajectory entry each.
    g = core.graph
    assert [kf.index for kf in core.keyframes] == list(range(len(core.keyframes)))
    assert [(kf.t_ns, X(kf.index)) for kf in core.keyframes] == g.keyframe_keys()
    err, traj = ate(survey, out)
    err_clean, traj_clean = ate(survey, clean)
    assert len(traj.keyframes) == len(core.keyframes) == len(traj_clean.keyframes) - 1
    assert c["usbl:used"] > 0 and err < 2 * err_clean + 0.05
