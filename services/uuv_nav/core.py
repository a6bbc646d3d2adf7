"""NavCore: one navigation method (ins | terrain | coop) over the UUV sensor streams.

  ins      the EKF alone; keyframes from the same odometry so trajectories compare
  terrain  + MBES submap registration loop closures
  coop     + loop closures + USBL absolute-position factors at their measured times

`handle(kind, msg, now_ns)` takes a sensor message (kind: ahrs | dvl | depth | gnss |
mbes | link) and returns the messages to publish as (topic template, message).  Inputs are
processed in sample-time order (merge.py), so results do not depend on bus arrival order.
Pure: no zenoh, no clock of its own; never sees ground truth.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
from gtsam.symbol_shorthand import X

from coopnav.acoustic import usbl_fix, usv_beacon
from coopnav.geoframe import GeoFrame, TrueNorth
from coopnav.geometry import set_vec
from coopnav.pacing import CommandGrid
from coopnav.schemas import msgs

from . import messages as M
from . import resume
from .config import NavConfig
from .graph import PoseGraph
from .history import compose
from .ins import InsFrontEnd, sample_ns
from .keyframe_path import KeyframeInfo, KeyframePath
from .merge import merger_for
from .messages import KEYFRAMES, POSE, RANGES, USBL, VIZ_POSE
from .owtt import range_from_packet
from .registration import Registrar
from .submaps import Submap, SubmapBuilder

VIZ_POSE_PERIOD_NS = 500_000_000


class NavCore(KeyframePath):
    def __init__(self, cfg: NavConfig, geo: GeoFrame | None = None):
        """geo: the map's frame (its north is grid north on a projected map; None: the tangent plane)."""
        self.cfg = cfg
        self.method = cfg.method
        self.ins = InsFrontEnd(cfg, defer_covariance=cfg.method == "ins",
                               true_north=TrueNorth(geo) if geo is not None else None)
        self.builder = SubmapBuilder(cfg.submap, cfg.geometry)
        self.registrar = Registrar(cfg.registration)
        self.merger = merger_for(cfg.ordered_inputs, cfg.method, cfg.link_delay_s)
        self.graph: PoseGraph | None = None
        self.keyframes: list[KeyframeInfo] = []
        self.submaps: dict[int, Submap] = {}
        self._pending_pings: list = []
        self._pending_fixes: list = []
        self._pending_ranges: list = []  # (owtt.OwttRange, delivery ns) waiting for the INS to reach their time
        self._next_keyframe_ns = 0
        self._latest_marginal = np.zeros((6, 6))
        self._last_viz_ns = -VIZ_POSE_PERIOD_NS
        # poses on the autopilot's kind of grid: the first sample at or after each multiple (None: every sample)
        self._pose_grid = CommandGrid(1.0 / cfg.pose_rate_hz) if cfg.pose_rate_hz > 0 else None
        self.counters: Counter[str] = Counter()
        self.last_keyframe_ms = 0.0
        self._resumed_from_ns = 0  # the checkpoint's time, for the log line
        self._resumed_estimate: dict | None = None  # the old graph's estimate in the checkpoint (terrain, coop)
        # The graph's journal (journal.py): None, or the entries noted since the shell last took them. The shell
        # enables it (terrain and coop, with checkpoints); a restarted process replays it (resume.py).
        self.journal: list | None = None
        self.pending_replay: tuple[list, dict] | None = None  # (entries, checkpoint) until the filter resumes
        self.pending_submap: tuple[int, list] | None = None  # (start ns, pings) an old process had assembled
        self.replayed = ""  # what the replay took up, for the log line
        self.replay_failure = ""  # why the journal could not be replayed, for the log line
        # Published keyframe and submap numbers are the graph's plus this: a process resumed from a
        # checkpoint numbers on from the old one's, so one run's numbers stay unique.
        self.index_offset = 0

    # ------------------------------------------------------------------ entry point
    def handle(self, kind: str, msg, now_ns: int = 0) -> list[tuple[str, object]]:
        """Queue one input; process every input the merge releases (in sample-time order)."""
        out: list[tuple[str, object]] = []
        if kind == "link_horizon":  # not an input: lets the merge release samples up to it
            if "link" in self.merger.awaited:
                for k, m in self.merger.mark("link", int(msg.through_ns)):
                    self._process(k, m, out)
            return out
        t = int(msg.header.stamp_ns) if kind == "link" else sample_ns(msg)
        if kind == "gnss":
            if msg.valid:
                self.merger.optional.discard("gnss")
            else:
                self.merger.optional.add("gnss")
        for k, m in self.merger.push(kind, t, msg):
            self._process(k, m, out)
        return out

    def flush(self) -> list[tuple[str, object]]:
        out: list[tuple[str, object]] = []
        for k, m in self.merger.flush():
            self._process(k, m, out)
        return out

    def _process(self, kind: str, msg, out) -> None:
        now_ns = self.ins.ekf.t_ns
        if kind == "ahrs":
            if self.ins.on_ahrs(msg):
                self._after_ins_step(out, now_ns)
        elif kind == "dvl":
            self.ins.on_dvl(msg)
        elif kind == "depth":
            self.ins.on_depth(msg)
        elif kind == "gnss":
            self.ins.on_gnss(msg)
        elif kind == "mbes":
            self._on_mbes(msg)
        elif kind == "link":
            self._on_link(msg, out)
        else:
            self.counters[f"unknown_input:{kind}"] += 1

    def all_counters(self) -> dict[str, int]:
        c = Counter(self.counters)
        c.update(self.ins.counters)
        c["rejected:mbes_beams"] = self.builder.projector.rejected_beams
        c["ekf_outliers"] = self.ins.ekf.rejected_outliers
        if self.graph is not None:
            c.update(self.graph.counters)  # graph_update_failed, graph_rebuilt, graph_retry_used, graph_factors_dropped
        return dict(c)

    def warnings(self) -> list[tuple[str, str]]:
        """(tag, text) of conditions the shell should log once (the core has no logger)."""
        out = [("graph_update_failed", text) for text in (self.graph.failures[:1] if self.graph else [])]
        if self.ins.counters["resumed_from_checkpoint"]:
            start = ("the pose graph starts again there at its estimate" if self.counters["graph_resumed"]
                     else "the pose graph starts again there")
            if self.replayed:
                start = self.replayed
            out.append(("resumed_from_checkpoint", f"resumed the filter from its checkpoint of "
                        f"{self._resumed_from_ns / 1e9:.2f} s sim time; {start}"))  # fmt: skip
        if self.replay_failure:
            out.append(("journal_replay_failed", f"the graph's journal could not be replayed ({self.replay_failure}): "
                        "the pose graph starts again at its estimate"))  # fmt: skip
        if self.ins.counters["checkpoint_not_used"]:
            out.append(("checkpoint_not_used", f"checkpoint of {self._resumed_from_ns / 1e9:.2f} s sim time not "
                        f"used: more than checkpoint.max_gap_s before the first sample"))  # fmt: skip
        return out

    # ------------------------------------------------------------------ checkpoint
    def checkpoint(self) -> dict | None:
        """What a restarted process resumes from (None until aligned): the filter's state and, for terrain and
        coop, the graph's estimate at the latest INS sample (_resumed_start)."""
        if not self.ins.aligned:
            return None
        state = {**self.ins.ekf.state(), "next_keyframe_index": np.int64(self.index_offset + len(self.keyframes))}
        if self.method != "ins" and self.graph is not None:
            T, S = self.graph_estimate()
            state |= {"graph_pose": T, "graph_pose_cov": S}
            if self.journal is not None:
                state |= resume.bridge(self)
        return state

    def resume_from(self, state: dict, journal: list | None = None) -> None:
        """A restarted process: carry on from a checkpoint at the first AHRS sample (InsFrontEnd._resume);
        journal: the graph's journal entries up to that checkpoint, replayed then (resume.py)."""
        self._resumed_from_ns = int(state["t_ns"])
        self.index_offset = int(state.get("next_keyframe_index", 0))
        self.ins.pending_resume = state
        if self.method != "ins" and "graph_pose" in state:
            self._resumed_estimate = {k: state[k] for k in ("t_ns", "graph_pose", "graph_pose_cov")}
        if journal is not None:
            self.pending_replay = (journal, state)

    # ------------------------------------------------------------------ inputs
    def _on_mbes(self, msg) -> None:
        if len(msg.beam_angles_rad) != len(msg.ranges_m) or len(msg.ranges_m) == 0:
            self.counters["rejected:mbes"] += 1
            return
        self._pending_pings.append(msg)

    def _on_link(self, msg, out) -> None:
        if msg.kind == usv_beacon.KIND:
            self._on_beacon(msg, out)
            return
        if msg.kind != usbl_fix.KIND:
            return
        if self.method != "coop" or self.cfg.acoustic_aiding == "owtt":
            self.counters["usbl_fix_ignored"] += 1
            return
        try:
            fix = usbl_fix.decode(msg.payload)
        except ValueError:
            self.counters["rejected:usbl_fix"] += 1
            return
        self.add_fix(fix, int(msg.header.stamp_ns), out)  # delivery time: deterministic, unlike the node clock

    def _on_beacon(self, msg, out) -> None:
        if self.method != "coop" or self.cfg.acoustic_aiding == "usbl":
            self.counters["usv_beacon_ignored"] += 1
            return
        r = range_from_packet(msg, self.cfg.owtt, float(self.ins.ekf.pose()[2, 3]))  # depth now ~ at the arrival
        if isinstance(r, str):
            self.counters[r] += 1
            return
        self._pending_ranges.append((r, int(msg.header.stamp_ns)))  # with its delivery time, like a fix
        self._drain_acoustic(out)

    def add_fix(self, fix: usbl_fix.UsblFixPayload, now_ns: int, out) -> None:
        """A USBL fix (transponder position in map, 3x3 covariance, measurement time)."""
        if not (np.all(np.isfinite(fix.position)) and np.all(np.isfinite(fix.covariance))):
            self.counters["rejected:usbl_fix"] += 1
            return
        self._pending_fixes.append((fix, now_ns))
        self._drain_acoustic(out)

    # ------------------------------------------------------------------ per INS step
    def _after_ins_step(self, out, now_ns: int) -> None:
        t = self.ins.ekf.t_ns
        if self.graph is None:
            self._start_graph()
        self._drain_pings()
        if t >= self._next_keyframe_ns:
            self._close_keyframe(out)
        self._drain_acoustic(out)
        self._publish_pose(out)

    def _start_graph(self) -> None:
        if self.pending_replay is not None and resume.replay_pending(self):  # a restart: the old graph again
            self._take_up_submap()
            return
        t, T = self.ins.keyframe()
        e = self.ins.ekf
        # The ins method's graph only reproduces the filter's poses: no AHRS heading smoothing there.
        offset = e.ahrs_offset() if self.method != "ins" else None
        T0, S0 = self._resumed_start(t) or (T, e.pose_xi_covariance())
        self.start_graph(t, T, T0, S0, offset, self.index_offset)
        self.builder.start(t)

    def _take_up_submap(self) -> None:
        """After the graph came back from the journal: the pings the old process had assembled since its
        latest keyframe (ping_log.py), or a new submap from now."""
        pending, self.pending_submap = self.pending_submap, None
        if pending is not None and self.keyframes and pending[0] == self.keyframes[-1].t_ns:
            self.builder.restore(*pending)
            self.counters["submap_resumed"] += 1
            self.replayed += f", with the {len(pending[1])} pings of the open submap"
        else:
            self.builder.start(self.ins.ekf.t_ns)

    def start_graph(self, t_ns: int, T_ins: np.ndarray, T0: np.ndarray, S0: np.ndarray, offset, index_offset: int):
        """The graph's first node X(0) at T0 (covariance S0; the INS pose there T_ins)."""
        if self.journal is not None:
            self.journal.append(("start", t_ns, T_ins, T0, S0, offset, index_offset))
        self.index_offset = index_offset
        lever = np.array(self.cfg.geometry.usbl_transponder.position_m)
        self.graph = PoseGraph(self.cfg.graph, self.cfg.registration, lever)
        self.graph.initialize(t_ns, T0, S0, ahrs_offset=offset)
        self._latest_marginal = self.graph.marginal(X(0))
        self.keyframes.append(KeyframeInfo(0, t_ns, T_ins))
        self._next_keyframe_ns = t_ns + int(self.cfg.submap.assemble_duration_s * 1e9)

    def graph_call(self, name: str, *args, **kwargs):
        """self.graph.<name>(*args, **kwargs), noted in the journal with the answers of its odometry (odo=)."""
        if self.journal is None:
            return getattr(self.graph, name)(*args, **kwargs)
        answers, odo = None, kwargs.get("odo")
        if odo is not None:
            answers = []

            def recorded(t1: int, t2: int, answers=answers):
                answers.append(odo(t1, t2))
                return answers[-1]

            kwargs["odo"] = recorded
        self.journal.append((name, args, {k: v for k, v in kwargs.items() if k != "odo"}, answers))
        return getattr(self.graph, name)(*args, **kwargs)

    def _resumed_start(self, t_ns: int) -> tuple[np.ndarray, np.ndarray] | None:
        """A restarted terrain or coop process whose filter resumed: the first node where the old graph's
        estimate at the checkpoint, carried on by the INS motion since, puts it (pose, [phi, rho] covariance).
        Starting at the INS pose instead would throw away what loop closures and fixes had corrected.
        (The estimate is at the latest INS sample before the checkpoint, normally at its time: the simulator
        stamps DVL and depth samples at AHRS sample times.)"""
        old, self._resumed_estimate = self._resumed_estimate, None
        if old is None or not self.ins.counters["resumed_from_checkpoint"]:
            return None
        since = self.ins.history.relative(int(old["t_ns"]), t_ns)  # the resumed history starts at the checkpoint
        self.counters["graph_resumed"] += 1
        return compose((old["graph_pose"], old["graph_pose_cov"]), since)

    def _drain_pings(self) -> None:
        h = self.ins.history
        keep = []
        for ping in self._pending_pings:
            t = sample_ns(ping)
            if t > h.t_last:
                keep.append(ping)
            elif t < max(h.t_first, self.builder.t_start_ns or 0):
                self.counters["stale:mbes"] += 1
            else:
                self.builder.add_ping(h.pose_at(t), ping.beam_angles_rad, ping.ranges_m, ping.max_range_m)
        self._pending_pings = keep

    def _drain_acoustic(self, out) -> None:
        """Fixes and ranges whose measurement time the INS has reached, into the graph (in arrival order)."""
        if self.graph is None:
            return
        keep = []
        for fix, now_ns in self._pending_fixes:
            if fix.sample_ns > self.ins.history.t_last:
                keep.append((fix, now_ns))  # measured after the INS time: wait for the INS
                continue
            if self.cfg.graph.usbl_range_scale and fix.line_of_sight is None:
                self.counters["usbl_fix_without_line_of_sight"] += 1  # enters unscaled: the USV sends v1 fixes
            extra = {}
            if self.cfg.graph.usbl_mounting_error:
                if fix.transceiver_rpy is None:
                    self.counters["usbl_fix_without_attitude"] += 1  # enters without the mounting error
                else:
                    extra["transceiver_rpy"] = fix.transceiver_rpy
            r = self.graph_call("add_usbl_fix", fix.sample_ns, fix.ping_id, fix.position, fix.covariance,
                                max(now_ns, self.ins.ekf.t_ns), odo=self.ins.history.relative,
                                t_oldest_odometry=self.ins.history.t_first, line_of_sight=fix.line_of_sight, **extra)
            self.counters[f"usbl:{r.status}"] += 1
            ev = msgs.UsblFactorEvent(method=self.method, measured_ns=fix.sample_ns, ping_id=fix.ping_id,
                                      status=r.status, mahalanobis=r.mahalanobis if np.isfinite(r.mahalanobis) else -1,
                                      latency_s=max(0, now_ns - fix.sample_ns) * 1e-9, range_scale=r.range_scale,
                                      range_scale_std=r.range_scale_std)
            set_vec(ev.position, fix.position)
            set_vec(ev.mounting_error, r.mounting_rad)
            set_vec(ev.mounting_error_std, r.mounting_std_rad)
            out.append((USBL, ev))
            if r.status == "used":
                self._after_graph_update(out)
        self._pending_fixes = keep
        waiting = []
        for rng, now_ns in self._pending_ranges:
            if rng.arrival_ns > self.ins.history.t_last:
                waiting.append((rng, now_ns))
                continue
            r = self.graph_call("add_owtt_range", rng.arrival_ns, (rng.emitted_ns,), rng.usv_position,
                                rng.usv_covariance, rng.range_m, rng.range_std_m, max(now_ns, self.ins.ekf.t_ns),
                                odo=self.ins.history.relative, t_oldest_odometry=self.ins.history.t_first)
            self.counters[f"owtt:{r.status}"] += 1
            ev = msgs.RangeFactorEvent(method=self.method, arrival_ns=rng.arrival_ns, emitted_ns=rng.emitted_ns,
                                       range_m=rng.range_m, status=r.status,
                                       mahalanobis=r.mahalanobis if np.isfinite(r.mahalanobis) else -1,
                                       latency_s=max(0, now_ns - rng.arrival_ns) * 1e-9, bias_m=r.bias_m,
                                       bias_std_m=r.bias_std_m, range_scale=r.range_scale,
                                       range_scale_std=r.range_scale_std)  # fmt: skip
            set_vec(ev.usv_position, rng.usv_position)
            out.append((RANGES, ev))
            if r.status == "used":
                self._after_graph_update(out)
        self._pending_ranges = waiting

    def latest_marginal_from_graph(self) -> None:
        self._latest_marginal = self.graph.marginal(self.graph.latest()[1])

    def _after_graph_update(self, out) -> None:
        g = self.graph
        self.latest_marginal_from_graph()
        traj = msgs.KeyframeTrajectory(method=self.method, loop_closures=g.n_loops, usbl_factors=g.n_usbl,
                                       owtt_ranges=g.n_ranges,
                                       update_ms=g.last_update_ms)
        traj.header.frame_id = "map"
        traj.header.sample_ns = self.ins.ekf.t_ns
        traj.keyframes.extend([self._keyframe_msg(kf, g.pose(X(kf.index))) for kf in self.keyframes])
        last = traj.keyframes[-1]
        last.position_covariance.extend(g.marginal(X(self.keyframes[-1].index))[3:, 3:].reshape(-1).tolist())
        out.append((KEYFRAMES, traj))

    def _keyframe_msg(self, kf: KeyframeInfo, T_opt: np.ndarray):
        """Keyframe entry of the trajectory; rebuilt only when the optimised pose changed (old keyframes
        mostly keep theirs: iSAM2 updates the estimates its new factors reach)."""
        key = T_opt.tobytes()
        if kf.msg_key != key:
            m = msgs.Keyframe(index=kf.index + self.index_offset, stamp_ns=kf.t_ns)
            M.set_pose(m.pose, T_opt)
            M.set_pose(m.ins_pose, kf.T_ins)
            kf.msg, kf.msg_key = m, key
        return kf.msg

    # ------------------------------------------------------------------ pose output
    def corrected_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(pose, NavPose-order covariance): latest optimised node composed with INS motion since."""
        e = self.ins.ekf
        if self.method == "ins" or self.graph is None:
            return e.pose(), e.pose_covariance()
        T, S = self.graph_estimate()
        return T, M.xi_to_navpose_cov(T, S)

    def graph_estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """The latest optimised node composed with the INS motion since, at the latest INS sample:
        (pose, [phi, rho] covariance)."""
        t_l, k_l = self.graph.latest()
        T_rel, Ad, S_rel = self.ins.history.relative_to_latest(t_l)
        return self.graph.pose(k_l) @ T_rel, Ad @ self._latest_marginal @ Ad.T + S_rel

    def _publish_pose(self, out) -> None:
        e = self.ins.ekf
        pose_due = self._pose_grid is None or self._pose_grid.due(e.t_ns)
        viz_due = e.t_ns - self._last_viz_ns >= VIZ_POSE_PERIOD_NS
        if not (pose_due or viz_due):
            return
        T, cov = self.corrected_pose()
        if pose_due:
            out.append((POSE, M.nav_pose(self.method, e.t_ns, T, cov, e.v, e.w, e.bottom_lock, e.current())))
        if viz_due:
            self._last_viz_ns = e.t_ns
            out.append((VIZ_POSE, M.viz_pose(e.t_ns, T)))
