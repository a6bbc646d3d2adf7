"""The navigation's state on disk (the shell's side): the filter's checkpoint, the graph's journal
and the submap being assembled.

A restarted process takes up what the old one kept (checkpoint.py, journal.py, ping_log.py): the
checkpoint every `checkpoint.period_s` of sim time and after each keyframe; the journal and the
pings of the open submap (terrain and coop) as they come, each checkpoint naming how many of their
bytes it goes with. A file that cannot be written is counted as `state_write_failed` and warned
once; a journal that cannot be written is given up (the checkpoints then name none, and a restart
starts the graph at its estimate), and so is a ping file (a restart then starts the submap afresh).
"""

from __future__ import annotations

import numpy as np

from coopnav import runstate

from . import checkpoint, journal, ping_log
from .core import NavCore


class KeptState:
    """What keep_state set up: write_checkpoint() (after a keyframe), append_journal() (after a handled input
    that changed the graph or the open submap)."""

    def __init__(self, node, core: NavCore, path, journal_path, pings_path=None):
        self.node, self.core, self.path, self.journal_path = node, core, path, journal_path
        self.pings_path = pings_path
        self.writer: journal.Journal | None = None
        self.pings: ping_log.PingLog | None = None
        self.kept_bytes = 0  # of the old journal, replayed

    def take_up(self, state: dict) -> None:
        entries = None
        if self.journal_path is not None and "journal_bytes" in state:
            try:
                entries = journal.read(self.journal_path, runstate.run_key(self.node.scenario),
                                       int(state["journal_bytes"]))
                self.kept_bytes = int(state["journal_bytes"])
            except (OSError, ValueError) as e:
                self.node.count("journal_not_used")
                self.node.log.warning("graph journal not used (%s): the graph starts again at its estimate", e)
        if entries is not None:
            self._take_up_pings(state)
        self.core.resume_from(state, entries)

    def _take_up_pings(self, state: dict) -> None:
        """The open submap's pings, for a graph that comes back from the journal."""
        if self.pings_path is None or "submap_bytes" not in state:
            return
        try:
            t_start = int(state["submap_t_start_ns"])
            pings = ping_log.read(self.pings_path, runstate.run_key(self.node.scenario), t_start, int(state["submap_bytes"]))
        except (OSError, ValueError) as e:
            self.node.count("submap_not_used")
            self.node.log.warning("submap pings not used (%s): the submap starts again", e)
            return
        self.core.pending_submap = (t_start, pings)

    def open_journal(self) -> None:
        try:
            self.writer = journal.Journal(self.journal_path, runstate.run_key(self.node.scenario), self.kept_bytes)
        except OSError as e:
            self._failed(self.journal_path, e)
            return
        self.core.journal = []
        self.node.on_stop(self.writer.close)

    def unsaved(self) -> bool:
        """Graph changes or pings of the open submap not yet in their files."""
        return bool(self.core.journal or self.core.builder.log)

    def open_ping_log(self) -> None:
        self.pings = ping_log.PingLog(self.pings_path, runstate.run_key(self.node.scenario))
        self.core.builder.log = []
        self.node.on_stop(self.pings.close)

    def append_journal(self) -> None:
        """The graph's changes and the open submap's pings since the last call, to their files."""
        if self.pings is not None and self.core.builder.log:
            self._append_pings()
        if self.writer is None:
            return
        try:
            self.writer.append(self.core.journal)
            self.core.journal.clear()
        except OSError as e:  # the journal on disk now ends short of the graph: give it up
            self._failed(self.journal_path, e)
            self.writer, self.core.journal = None, None

    def _append_pings(self) -> None:
        log = self.core.builder.log
        try:
            for entry in log:
                if isinstance(entry, tuple):  # ("start", t_ns): a new submap
                    self.pings.start(entry[1])
                else:
                    self.pings.append(entry)
            log.clear()
        except OSError as e:
            self._failed(self.pings_path, e)
            self.pings.close()
            self.pings, self.core.builder.log = None, None

    def write_checkpoint(self, _now_ns: int = 0) -> None:
        if self.path is None:  # nothing kept (no run directory, or checkpoint.period_s = 0)
            return
        if self.unsaved():
            self.append_journal()
        state = self.core.checkpoint()
        if state is None:
            return
        if self.writer is not None:
            state["journal_bytes"] = np.int64(self.writer.size)
        if self.pings is not None and self.pings.t_start_ns is not None:
            state |= {"submap_bytes": np.int64(self.pings.size), "submap_t_start_ns": np.int64(self.pings.t_start_ns)}
        runstate.keep(self.node, self.path, lambda key: checkpoint.encode(state, key))

    def _failed(self, path, e: OSError) -> None:
        self.node.count("state_write_failed")
        self.node.warn_once("state_write_failed", f"cannot write the state {path}: {e}")


def keep_state(node, core: NavCore, node_id: str) -> KeptState:
    """Resume from what a previous process of this node kept, and keep this one's: the checkpoint every
    checkpoint.period_s of sim time and after each new keyframe (so a restarted process numbers its keyframes
    on from the last one published), and for terrain and coop the graph's journal."""
    cfg = node.config.checkpoint
    path = checkpoint.path_for(node_id) if cfg.period_s > 0 else None
    graph_kept = path is not None and core.method != "ins"
    kept = KeptState(node, core, path, journal.path_for(node_id) if graph_kept else None,
                     ping_log.path_for(node_id) if graph_kept else None)
    if path is None:
        return kept
    runstate.take_up(node, path, checkpoint.decode, kept.take_up)
    if kept.journal_path is not None:
        kept.open_journal()
        kept.open_ping_log()
    node.every(cfg.period_s, kept.write_checkpoint)
    return kept
