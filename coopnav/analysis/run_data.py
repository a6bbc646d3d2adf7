"""What the analysis takes from a recording (RunData, one MethodData per navigation method), and the helpers
that read a graph estimate's series out of its measurement events. Filled by coopnav.analysis.reader."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field

import numpy as np

from coopnav.analysis.autopilot import AutopilotLog
from coopnav.analysis.config_changes import ConfigHistory
from coopnav.analysis.gcs_view import GcsView
from coopnav.analysis.metrics import Trajectory
from coopnav.analysis.pointcloud import Cloud
from coopnav.recording import recorded_config

METHODS = ("ins", "terrain", "coop")
POSE_DECIMATION_S = 0.5  # online NavPose samples kept at most every 0.5 s (plots only)


@dataclass
class MethodData:
    name: str
    keyframes: Trajectory = field(default_factory=Trajectory.empty)  # final optimised trajectory
    keyframe_index: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    ins_keyframes: Trajectory = field(default_factory=Trajectory.empty)  # dead-reckoned pose at each keyframe
    trajectory_updates: int = 0
    graph_loop_closures: int = 0  # from the last KeyframeTrajectory
    graph_usbl_factors: int = 0
    graph_owtt_ranges: int = 0  # one-way travel time ranges in the graph (acoustic_aiding owtt / both)
    loop_closures: list = field(default_factory=list)  # LoopClosureEvent
    usbl_factors: list = field(default_factory=list)  # UsblFactorEvent
    range_factors: list = field(default_factory=list)  # RangeFactorEvent
    pose_t: list = field(default_factory=list)  # online NavPose, decimated
    pose_p: list = field(default_factory=list)
    pose_cov_xy: list = field(default_factory=list)  # (xx, xy, yx, yy) m^2 of the poses kept: their north-east covariance
    current: list = field(default_factory=list)  # (t s, north, east m/s, their 1-sigmas) of the poses kept (NavPose v2)
    submap_infos: list = field(default_factory=list)  # SubmapInfo, every one published
    clouds: list[Cloud] = field(default_factory=list)  # every submap cloud published
    last_trajectory_bytes: bytes = b""
    # the last trajectory of each earlier graph: a navigation process restarted from its checkpoint starts
    # a new graph, numbering its keyframes on from the old one's (services/uuv_nav/checkpoint.py)
    earlier_trajectories: list[bytes] = field(default_factory=list)
    first_keyframe_index: int = -1  # of the last trajectory
    last_trajectory_s: float = float("nan")  # sim time of the trajectory analysed

    @property
    def pose(self) -> Trajectory:
        n = len(self.pose_t)
        return Trajectory(np.array(self.pose_t), np.array(self.pose_p).reshape(n, 3), np.zeros((n, 4)))


def estimate_series(events: list, ident, time_s, value, std) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time s, value, 1-sigma) in time order of a graph estimate each measurement's event reports (the OWTT
    range bias, the USBL range scale; a vector one, the USBL mounting error, as tuples: (N, k) arrays), from the
    last event of each measurement (ident(e)). An estimate always has a sigma > 0: events of an older schema
    version (no such fields) read 0 for both, and an event whose graph estimated nothing NaN; both are left out."""
    final = {ident(e): e for e in events}
    rows = sorted((time_s(e), value(e), std(e)) for e in final.values()
                  if np.all(np.isfinite(value(e))) and np.all(np.asarray(std(e)) > 0))
    if not rows:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    t, v, s = (np.array(c) for c in zip(*rows, strict=True))
    return t, v, s


def final_estimate(series: tuple[np.ndarray, np.ndarray, np.ndarray], prefix: str, count_key: str = "") -> dict:
    """{prefix_final, prefix_final_std} (and count_key: how many measurements carried it) of an
    estimate_series, from its last value; {} if it is empty."""
    t, v, s = series
    if not len(t):
        return {}
    return {f"{prefix}_final": float(v[-1]), f"{prefix}_final_std": float(s[-1])} | ({count_key: len(t)} if count_key else {})


@dataclass
class RunData:
    path: str
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    truth: Trajectory = field(default_factory=Trajectory.empty)
    usv_truth: Trajectory = field(default_factory=Trajectory.empty)
    truth_current: list = field(default_factory=list)  # (t s, north, east m/s) at the UUV, every POSE_DECIMATION_S
    terrain: object = None  # coopnav.v1.TerrainGrid
    transmissions: list = field(default_factory=list)  # LinkTransmission
    usbl: list = field(default_factory=list)  # (ping time ns, valid, slant range m) of usv/sensors/usbl
    energy: dict = field(default_factory=dict)  # vehicle -> [(t s, propulsion J, hotel J, propulsion W)] of sim/energy/<vehicle>
    battery: dict = field(default_factory=dict)  # vehicle -> its last <vehicle>/sensors/battery (BatterySample)
    cutoff_s: dict = field(default_factory=dict)  # vehicle -> when its battery's cut-off left it dark (sim/energy dark_ns)
    autopilot: AutopilotLog = field(default_factory=AutopilotLog)  # the UUV autopilot's modes and STATUSTEXTs
    gcs: GcsView = field(default_factory=GcsView)  # what a ground station heard of the UUV
    operator: list = field(default_factory=list)  # OperatorCommand of sys/operator/commands (a scripted operator)
    node_counters: dict = field(default_factory=dict)  # node -> its last sys/status counters (modem_frames.ENDS' nodes)
    configs: ConfigHistory = field(default_factory=ConfigHistory)  # sys/config/*: what changed while it ran
    usbl_fixes: list = field(default_factory=list)  # (ping time ns, position (3,) m map, covariance (9,) m^2) of usv/usbl/fix
    mbes: list = field(default_factory=list)  # coverage.Ping of every uuv/sensors/mbes ping (finite returns)
    methods: dict[str, MethodData] = field(default_factory=dict)
    topics: dict[str, int] = field(default_factory=dict)  # key -> messages
    messages: int = 0
    indexed: bool = True  # read through a complete summary/index
    problems: list[str] = field(default_factory=list)
    supervision: list = field(default_factory=list)  # SupervisorEvent that say a node did not run through
    derived: dict = field(default_factory=dict)  # figures computed once from the data, shared by report and plots

    @property
    def scenario_name(self) -> str:
        return self.metadata.get("scenario", {}).get("name", "") or self.scenario.get("scenario", {}).get(
            "name", ""
        )

    @property
    def scenario(self) -> dict:
        text = self.metadata.get("scenario", {}).get("toml", "")
        try:
            return tomllib.loads(text) if text else {}
        except tomllib.TOMLDecodeError:
            return {}

    @property
    def sensor_grade(self) -> str:
        return self.scenario.get("scenario", {}).get("sensor_profile", "")

    def node_config(self, node: str) -> dict:
        """A node's effective config as recorded (config/<node> metadata); {} when absent or unreadable."""
        return recorded_config(self.metadata, node)
