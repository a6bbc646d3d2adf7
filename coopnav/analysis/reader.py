"""Read what the analysis needs from a coopnav recording, tolerating damage.

A finished MCAP is read through its index; one without a summary (killed
writer, recovered or truncated file) is read record by record with
mcap.stream_reader.StreamReader until the bytes run out, and the report says so.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from coopnav import schemas
from coopnav.analysis.coverage import Ping
from coopnav.analysis.metrics import Trajectory
from coopnav.analysis.modem_frames import STATUS_TOPICS
from coopnav.analysis.pointcloud import decode_cloud
from coopnav.analysis.run_data import POSE_DECIMATION_S, MethodData, RunData
from coopnav.recording_reader import ordered_messages
from coopnav.truth import TruthColumns

MCAP_MAGIC = b"\x89MCAP0\r\n"


class RecordingError(Exception):
    """The file cannot be analysed at all (one readable line)."""


def _pose_arrays(pose) -> tuple[list[float], list[float]]:
    p, q = pose.position, pose.orientation
    return [p.x, p.y, p.z], [q.w, q.x, q.y, q.z]


# Supervisor events that mean a node did not run from start to end (the others: start, ready, stop)
INTERRUPTION_EVENTS = ("exit", "crash", "restart", "give_up", "lost", "rejoined")


class _Collector:
    """Turns (topic, type, log time, payload) records into RunData."""

    def __init__(self, run: RunData):
        self.run = run
        self.gt = TruthColumns()  # the UUV's ground truth
        self.usv = TruthColumns()
        self._pose_last: dict[str, float] = {}
        self._bad: dict[str, list] = {}  # topic -> [undecodable messages, where the first was]
        self._routes: dict = {}  # topic -> its reader (route), found once
        self._exact = {
            "sim/truth/uuv": self._truth, "sim/truth/usv": self._truth, "uuv/autopilot/status": self._autopilot_status,
            "uuv/mavlink/out": self._frames, "usv/mavlink/relayed": self._frames, "usv/mavlink/out": self._frames,
            "sys/operator/commands": self._append("operator"), "sim/terrain": self._terrain,
            "link/transmissions": self._append("transmissions"), "sys/events": self._event, "usv/sensors/usbl": self._usbl,
            "usv/usbl/fix": self._usbl_fix, "uuv/sensors/mbes": self._mbes_topic,
            **{topic: self._node_status for topic in STATUS_TOPICS},
        }  # fmt: skip

    def method(self, name: str) -> MethodData:
        m = self.run.methods.get(name)
        if m is None:
            m = self.run.methods[name] = MethodData(name)
        return m

    def handle(self, topic: str, type_name: str, log_time_ns: int, data: bytes) -> None:
        run = self.run
        run.messages += 1
        run.topics[topic] = run.topics.get(topic, 0) + 1
        route = self.route(topic)
        if route is None:
            return
        try:
            route(topic, type_name, log_time_ns, data)
        except Exception as e:  # a corrupt payload costs one message, never the report
            first = self._bad.setdefault(topic, [0, f"{log_time_ns * 1e-9:.3f} s, {type(e).__name__}"])
            first[0] += 1

    def route(self, topic: str):
        """The method that reads `topic`'s messages; None for a topic the report does not use (not read)."""
        r = self._routes.get(topic, False)
        if r is False:
            parts = topic.split("/")
            r = self._routes[topic] = self._exact.get(topic) or (
                self._energy if parts[:2] == ["sim", "energy"] and len(parts) == 3
                else self._battery if len(parts) == 3 and parts[1:] == ["sensors", "battery"]
                else self._nav_topic if len(parts) >= 4 and parts[:2] == ["uuv", "nav"]
                else self._config if len(parts) == 3 and parts[:2] == ["sys", "config"]
                else None)  # fmt: skip
        return r

    def _truth(self, topic: str, type_name: str, log_time_ns: int, data: bytes) -> None:
        (self.gt if topic.endswith("uuv") else self.usv).add(schemas.decode(type_name, data), log_time_ns)

    def _energy(self, topic: str, type_name: str, log_time_ns: int, data: bytes) -> None:
        vehicle, e = topic.split("/")[2], schemas.decode(type_name, data)
        t = (e.header.stamp_ns or log_time_ns) * 1e-9
        self.run.energy.setdefault(vehicle, []).append((t, e.propulsion_energy_j, e.hotel_energy_j, e.propulsion_power_w))
        if e.dark_ns:
            self.run.cutoff_s[vehicle] = e.dark_ns * 1e-9

    def _battery(self, topic: str, type_name: str, log_time_ns: int, data: bytes) -> None:
        self.run.battery[topic.split("/")[0]] = schemas.decode(type_name, data)  # log time order: the last one stays

    def _node_status(self, topic: str, type_name: str, log_time_ns: int, data: bytes) -> None:
        m = schemas.decode(type_name, data)
        self.run.node_counters[m.node] = dict(m.counters)  # log time order: the last one stays

    def _config(self, topic: str, type_name: str, log_time_ns: int, data: bytes) -> None:
        m = schemas.decode(type_name, data)
        self.run.configs.on_config(m.node or topic.split("/")[2], m.config_json, log_time_ns / 1e9)

    def _autopilot_status(self, topic: str, type_name: str, log_time_ns: int, data: bytes) -> None:
        m = schemas.decode(type_name, data)
        self.run.autopilot.on_status(m, (m.header.stamp_ns or log_time_ns) / 1e9)

    def _frames(self, topic: str, type_name: str, log_time_ns: int, data: bytes) -> None:
        m = schemas.decode(type_name, data)
        t_s = (m.header.stamp_ns or log_time_ns) / 1e9
        if topic == "uuv/mavlink/out":
            self.run.autopilot.on_frames(m.data, t_s)
        self.run.gcs.on_frames(topic, m.data, t_s)

    def _append(self, to: str):
        def read(topic: str, type_name: str, log_time_ns: int, data: bytes) -> None:
            getattr(self.run, to).append(schemas.decode(type_name, data))

        return read

    def _terrain(self, topic: str, type_name: str, log_time_ns: int, data: bytes) -> None:
        self.run.terrain = schemas.decode(type_name, data)

    def _event(self, topic: str, type_name: str, log_time_ns: int, data: bytes) -> None:
        ev = schemas.decode(type_name, data)
        if ev.event in INTERRUPTION_EVENTS:
            self.run.supervision.append(ev)

    def _usbl(self, topic: str, type_name: str, log_time_ns: int, data: bytes) -> None:
        m = schemas.decode(type_name, data)
        self.run.usbl.append((m.header.sample_ns or m.header.stamp_ns, m.valid, m.slant_range_m))

    def _usbl_fix(self, topic: str, type_name: str, log_time_ns: int, data: bytes) -> None:
        f = schemas.decode(type_name, data)
        self.run.usbl_fixes.append((f.header.sample_ns, (f.position.x, f.position.y, f.position.z), tuple(f.covariance)))

    def _mbes_topic(self, topic: str, type_name: str, log_time_ns: int, data: bytes) -> None:
        self._mbes(schemas.decode(type_name, data), log_time_ns)

    def _nav_topic(self, topic: str, type_name: str, log_time_ns: int, data: bytes) -> None:
        parts = topic.split("/")
        self._nav(parts[2], "/".join(parts[3:]), type_name, log_time_ns, data)

    def _nav(self, name: str, leaf: str, type_name: str, log_time_ns: int, data: bytes) -> None:
        if leaf == "keyframes":
            m = self.method(name)
            m.trajectory_updates += 1
            traj = schemas.decode(type_name, data)
            first = traj.keyframes[0].index if traj.keyframes else 0
            if m.last_trajectory_bytes and first > m.first_keyframe_index:  # a new graph after a restart
                m.earlier_trajectories.append(m.last_trajectory_bytes)
            m.first_keyframe_index = first
            m.last_trajectory_bytes = data  # the last one holds the final optimised trajectory
            m.last_trajectory_s = log_time_ns * 1e-9
        elif leaf == "pose":
            msg = schemas.decode(type_name, data)
            t = (msg.header.sample_ns or msg.header.stamp_ns or log_time_ns) * 1e-9
            m = self.method(name)
            if t - self._pose_last.get(name, -1e18) >= POSE_DECIMATION_S:
                self._pose_last[name] = t
                m.pose_t.append(t)
                m.pose_p.append(_pose_arrays(msg.pose)[0])
                C = msg.covariance  # NavPose order: map x, y, z, then roll, pitch, yaw
                m.pose_cov_xy.append((C[0], C[1], C[6], C[7]) if len(C) == 36 else (np.nan,) * 4)
                S = msg.current_covariance
                if len(S) == 4:
                    m.current.append((t, msg.current.x, msg.current.y, max(S[0], 0.0) ** 0.5, max(S[3], 0.0) ** 0.5))
        elif leaf == "loop_closures":
            self.method(name).loop_closures.append(schemas.decode(type_name, data))
        elif leaf == "usbl_factors":
            self.method(name).usbl_factors.append(schemas.decode(type_name, data))
        elif leaf == "range_factors":
            self.method(name).range_factors.append(schemas.decode(type_name, data))
        elif leaf == "submaps":
            self.method(name).submap_infos.append(schemas.decode(type_name, data))
        elif leaf == "viz/submap":
            self.method(name).clouds.append(decode_cloud(schemas.decode(type_name, data), log_time_ns))

    def _mbes(self, msg, log_time_ns: int) -> None:
        a = np.array(msg.beam_angles_rad, dtype=np.float32)
        r = np.array(msg.ranges_m, dtype=np.float32)
        if a.shape != r.shape:
            raise ValueError("beam angles and ranges differ in length")
        ok = np.isfinite(a) & np.isfinite(r) & (r > 0)
        if msg.max_range_m > 0:
            ok &= r <= msg.max_range_m
        t = (msg.header.sample_ns or msg.header.stamp_ns or log_time_ns) * 1e-9
        self.run.mbes.append(Ping(t, a[ok], r[ok]))

    def _truth_current(self, series) -> None:
        """The UUV's ocean current every POSE_DECIMATION_S of its samples (in their order), where a message had it."""
        last = -1e18
        for t_ns, c in zip(series.t_ns.tolist(), series.current_map.tolist(), strict=True):
            t = t_ns * 1e-9
            if t - last >= POSE_DECIMATION_S and c[0] == c[0]:  # not NaN: the message had it
                last = t
                self.run.truth_current.append((t, c[0], c[1]))

    def finish(self) -> RunData:
        run = self.run
        for topic, (n, first) in self._bad.items():
            run.problems.append(f"{topic}: {n} undecodable message(s) skipped (first at {first})")
        uuv = self.gt.samples("uuv")
        self._truth_current(uuv)
        run.truth = _truth_trajectory(uuv)
        run.usv_truth = _truth_trajectory(self.usv.samples("usv"))
        run.transmissions = final_fates(run.transmissions)
        for m in run.methods.values():
            _finish_method(m)
        return run


def final_fates(transmissions: list) -> list:
    """Each transmission's last word: a "dark_in_flight" record (its receiver went dark while it was on its way)
    replaces the delivered or duplicate record of the same packet and delivery time."""
    dark = {(t.direction, t.seq, t.rx_ns) for t in transmissions if t.fate == "dark_in_flight"}
    if not dark:
        return transmissions
    return [t for t in transmissions if t.fate == "dark_in_flight" or (t.direction, t.seq, t.rx_ns) not in dark]


def _truth_trajectory(s) -> Trajectory:
    """A vehicle's ground truth (TruthSamples) as a Trajectory, straight from its arrays."""
    return Trajectory(s.t_ns * 1e-9, s.position, s.quat_wxyz).sorted_unique() if len(s) else Trajectory.empty()


def _trajectory(rows) -> Trajectory:
    """rows: (t s, position 3, quaternion wxyz 4) each, a list or an (n, 8) array."""
    if not len(rows):
        return Trajectory.empty()
    a = np.array(rows, dtype=float)
    return Trajectory(a[:, 0], a[:, 1:4], a[:, 4:8]).sorted_unique()


def _finish_method(m: MethodData) -> None:
    if not m.last_trajectory_bytes:
        return
    graphs = [schemas.msgs.KeyframeTrajectory.FromString(b) for b in [*m.earlier_trajectories, m.last_trajectory_bytes]]
    m.graph_loop_closures = sum(g.loop_closures for g in graphs)
    m.graph_usbl_factors = sum(g.usbl_factors for g in graphs)
    m.graph_owtt_ranges = sum(g.owtt_ranges for g in graphs)
    kfs = []
    for g, later in zip(graphs, [*graphs[1:], None], strict=True):  # each graph's, up to where the next begins
        end = min((k.stamp_ns for k in later.keyframes), default=None) if later is not None else None
        kfs += [k for k in g.keyframes if end is None or k.stamp_ns < end]
    kfs.sort(key=lambda k: k.stamp_ns)
    rows, ins_rows = [], []
    for k in kfs:
        p, q = _pose_arrays(k.pose)
        rows.append((k.stamp_ns * 1e-9, *p, *q))
        if k.HasField("ins_pose"):
            ip, iq = _pose_arrays(k.ins_pose)
            ins_rows.append((k.stamp_ns * 1e-9, *ip, *iq))
    m.keyframes = _trajectory(rows)
    m.keyframe_index = np.array([k.index for k in kfs], dtype=int)
    m.ins_keyframes = _trajectory(ins_rows)


def _check_magic(path: Path) -> None:
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    if path.is_dir():
        raise RecordingError(f"{path}: is a directory, expected an MCAP recording")
    with open(path, "rb") as f:
        head = f.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        raise RecordingError(f"{path}: not an MCAP file (bad magic bytes)")


def _read_indexed(path: Path, col: _Collector) -> None:
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            raise ValueError("no summary section")
        for md in reader.iter_metadata():
            col.run.metadata[md.name] = dict(md.metadata)
        stats = summary.statistics
        topics = {c.topic for c in summary.channels.values()}
        read = [t for t in topics if col.route(t) is not None] if stats is not None else None  # the rest is skipped
        for topic, schema_name, log_time, data in ordered_messages(f, read, summary):
            col.handle(topic, schema_name, log_time, data)
        if stats is not None:  # what was not read counted all the same
            col.run.messages = stats.message_count
            col.run.topics = {summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items()}


def _read_stream(path: Path, col: _Collector) -> None:
    """Record by record, as far as the bytes go (no summary needed)."""
    schemas_by_id: dict[int, str] = {}
    channels: dict[int, tuple[str, int]] = {}
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f).records:
                if isinstance(rec, Message):
                    topic, sid = channels.get(rec.channel_id, ("", 0))
                    if topic:
                        col.handle(topic, schemas_by_id.get(sid, ""), rec.log_time, rec.data)
                elif isinstance(rec, Schema):
                    schemas_by_id[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    channels[rec.id] = (rec.topic, rec.schema_id)
                elif isinstance(rec, Metadata):
                    col.run.metadata[rec.name] = dict(rec.metadata)
        except Exception as e:  # the end of a truncated file: keep what was read
            col.run.problems.append(
                f"recording ends early ({type(e).__name__}); analysed the {col.run.messages} messages before it"
            )


def load_run(path: str | Path) -> RunData:
    """Everything the report needs, from the recording alone."""
    path = Path(path)
    if path.is_dir() and (path / "run.mcap").exists():  # a run directory
        path = path / "run.mcap"
    _check_magic(path)
    col = _Collector(RunData(str(path)))
    try:
        _read_indexed(path, col)
        return col.finish()
    except Exception as e:
        reason = type(e).__name__
    col = _Collector(RunData(str(path), indexed=False))
    col.run.problems.append(f"no usable summary/index ({reason}: file not finished?); read record by record")
    _read_stream(path, col)
    return col.finish()
