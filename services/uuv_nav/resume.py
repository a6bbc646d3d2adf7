"""How a restarted terrain or coop process takes up its pose graph: the journal replayed, bridged to the filter.

The old process noted every change to its graph in the journal (journal.py, NavCore.graph_call) and
wrote with each checkpoint the INS motion from the graph's latest node to the checkpoint (`bridge`).
The new process's filter resumes from the checkpoint; at its first INS step the journal's entries
up to that checkpoint are replayed (`replay`: the same calls with the same odometry answers, so the
same graph), and the bridge goes in front of its pose history, so the next keyframe's INS edge
from the old latest node spans the restart. Nothing published is replayed: the graph only learns
again what it knew.
"""

from __future__ import annotations

import time

import numpy as np


def bridge(core) -> dict:
    """Checkpoint fields: the INS motion (pose, [phi, rho] covariance) from the graph's latest node to the
    latest INS sample, normally the checkpoint's time (the simulator stamps DVL and depth at AHRS times)."""
    t_latest, _ = core.graph.latest()
    h = core.ins.history
    T, S = h.relative(t_latest, h.t_last)
    return {"bridge_from_ns": np.int64(t_latest), "bridge_T": T, "bridge_S": S}


def replay_pending(core) -> bool:
    """At the first INS step of a restarted process: the old graph again if the filter resumed from the
    checkpoint the journal goes with (True), else nothing (a graph from before would not fit a filter that
    aligned afresh)."""
    entries, state = core.pending_replay
    core.pending_replay = None
    if not core.ins.counters["resumed_from_checkpoint"] or "bridge_from_ns" not in state:
        return False
    started = time.process_time()
    try:
        replay(core, entries)
    except Exception as e:  # noqa: BLE001 - a journal that cannot be replayed must not fail every restart
        _forget_graph(core)
        core.index_offset = int(state.get("next_keyframe_index", 0))
        core.counters["journal_replay_failed"] += 1
        core.replay_failure = f"{type(e).__name__}: {' '.join(str(e).split())[:200]}"
        return False
    t0, t1 = int(state["bridge_from_ns"]), int(state["t_ns"])
    if t1 > t0:
        core.ins.history.prepend_bridge(t0, t1, state["bridge_T"], state["bridge_S"])
    core.counters["graph_replayed"] += 1
    g = core.graph
    core.replayed = (f"the pose graph taken up from its journal ({len(core.keyframes)} keyframes, {len(core.submaps)} "
                     f"submaps, {g.n_loops} loop closures, {g.n_usbl} fixes; {len(entries)} entries replayed in "
                     f"{time.process_time() - started:.2f} CPU s)") if g is not None else ""
    return g is not None


def replay(core, entries: list) -> None:
    """Rebuild the core's graph, keyframes and submaps from journal entries (NavCore.journal)."""
    journal, core.journal = core.journal, None  # what is replayed is in the journal already
    try:
        for entry in entries:
            if entry[0] == "start":  # a later start: a process whose replay did not happen began a new graph
                _forget_graph(core)
                core.start_graph(*entry[1:])
            elif entry[0] == "keyframe":
                core.keyframe_closed(*entry[1:])
                core.bound_memory()
            else:
                name, args, kwargs, answers = entry
                if answers is not None:  # the odometry the call asked for, in the order it asked
                    given = iter(answers)
                    kwargs = {**kwargs, "odo": lambda t1, t2, given=given: next(given)}
                getattr(core.graph, name)(*args, **kwargs)
        if core.graph is not None:
            core.latest_marginal_from_graph()
    finally:
        core.journal = journal


def _forget_graph(core) -> None:
    """No graph, keyframes or submaps: as before the first INS step."""
    core.graph, core.keyframes, core.submaps = None, [], {}
