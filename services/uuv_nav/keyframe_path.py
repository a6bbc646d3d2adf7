"""The keyframe path of NavCore: a keyframe closed every submap period, its submap registered against
the older ones nearby (loop closures), and the stored point sets bounded.

A mixin of NavCore (core.py): it uses the core's INS front end, graph, submap builder, registrar and
journal hook (graph_call), and adds the keyframe bookkeeping the journal replay (resume.py) repeats.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from gtsam.symbol_shorthand import X

from coopnav.geometry import set_vec
from coopnav.schemas import msgs

from . import messages as M
from .lie import inv
from .messages import LOOPS, SUBMAPS, VIZ_LOOPS, VIZ_SUBMAP
from .submaps import Submap


@dataclass
class KeyframeInfo:
    index: int
    t_ns: int
    T_ins: np.ndarray
    msg: object = None  # its last trajectory entry (msgs.Keyframe) and the optimised pose it holds
    msg_key: bytes = b""


class KeyframePath:
    def _close_keyframe(self, out) -> None:
        t0 = time.perf_counter()
        g = self.graph
        k = len(self.keyframes)
        t, T_ins = self.ins.keyframe()
        sm = self.builder.close(k, t, T_ins)
        e = self.ins.ekf
        added = self.graph_call("add_keyframe", k, t, odo=self.ins.history.relative,
                                depth=(float(e.p[2]), float(np.sqrt(e.P[2, 2]))), ahrs_yaw=self.ins.ahrs_yaw_at(t))
        kept = sm if added and sm.num_points >= self.cfg.submap.min_points else None
        if self.journal is not None:
            self.journal.append(("keyframe", k, t, T_ins, added, kept))
        self.keyframe_closed(k, t, T_ins, added, kept)
        if not added:  # GTSAM could not take it: forget keyframe k and its submap; the next keyframe reuses k
            self.counters["keyframe_dropped"] += 1
            return
        if kept is not None and self.method in ("terrain", "coop"):
            self._register(sm, out)
        self.bound_memory()
        self.last_keyframe_ms = (time.perf_counter() - t0) * 1e3
        T_opt = g.pose(X(k))
        info = msgs.SubmapInfo(method=self.method, index=k + self.index_offset, keyframe_ns=t, num_points=sm.num_points)
        set_vec(info.centroid, sm.centroid_map(T_opt))
        M.set_pose(info.keyframe_pose, T_opt)
        out.append((SUBMAPS, info))
        if self.cfg.publish_submap_clouds and sm.num_points:
            out.append((VIZ_SUBMAP, M.viz_cloud(t, T_opt, sm.points)))
        self._after_graph_update(out)

    def keyframe_closed(self, k: int, t_ns: int, T_ins: np.ndarray, added: bool, submap: Submap | None) -> None:
        """The keyframe bookkeeping after the graph took X(k) (or refused it: added False)."""
        self._next_keyframe_ns = t_ns + int(self.cfg.submap.assemble_duration_s * 1e9)
        if not added:
            return
        self.keyframes.append(KeyframeInfo(k, t_ns, T_ins))
        if submap is not None:
            self.submaps[k] = submap

    def candidates(self, sm: Submap) -> list[int]:
        """Older submaps (not the predecessor) whose centroid is within the search radius, nearest first."""
        g = self.graph
        c_new = sm.centroid_map(g.pose(X(sm.index)))
        found = []
        for j, other in self.submaps.items():
            if j >= sm.index - 1 or other.points is None:
                continue
            d = float(np.linalg.norm(other.centroid_map(g.pose(X(j))) - c_new))
            if d <= self.cfg.registration.search_radius_m:
                found.append((d, j))
        return [j for _, j in sorted(found)[: self.cfg.registration.max_candidates]]

    def _register(self, sm: Submap, out) -> None:
        g = self.graph
        drawn = []  # (attempt, T_target, T_source) as the graph had them: the lines of viz/loops
        for j in self.candidates(sm):
            T_target, T_source = g.pose(X(j)), g.pose(X(sm.index))
            T_prior = inv(T_target) @ T_source
            a = self.registrar.register(self.submaps[j], sm, T_prior)
            S_prior = g.relative_covariance(X(j), X(sm.index))
            self.registrar.decide(a, T_prior, S_prior, sm.num_points, self.submaps[j].num_points,
                                  self.cfg.submap.min_points)
            self.counters[f"loop:{a.reason}"] += 1
            if a.accepted and not self.graph_call("add_loop_closure", j, sm.index, a.T, a.information):
                self.counters["loop:graph_dropped"] += 1
            out.append((LOOPS, M.loop_event(self.method, a, self.registrar.backend.name, self.index_offset)))
            drawn.append((a, T_target, T_source))
        if drawn:
            out.append((VIZ_LOOPS, M.viz_loops(sm.t_keyframe_ns, drawn, self.index_offset)))

    def bound_memory(self) -> None:
        stored = [j for j, s in self.submaps.items() if s.points is not None]
        for j in stored[: max(0, len(stored) - self.cfg.submap.max_stored_submaps)]:
            self.submaps[j].points = None
            self.registrar.forget(j)
