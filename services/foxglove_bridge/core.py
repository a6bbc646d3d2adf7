"""Live view core: bus samples to a Foxglove sink (no zenoh, no sockets; the shell gives it `now`).

Each key becomes one channel the first time it is seen, with its protobuf schema (the FileDescriptorSet the
recording carries, coopnav.schemas), so Foxglove decodes coopnav.v1.* as it decodes the MCAP, and its foxglove.*
scene, transforms, poses and point clouds draw in the 3D panel. A message's log time is its own sim-time stamp
(Header.stamp_ns; foxglove.* types carry their own: the node's sim time), as in the recording. The sink's clock
follows sim time (`time_period_s`), so Foxglove's timeline shows simulated seconds, not wall time, whatever the
run's speed. `max_rate_hz` (0: all) keeps at most that many messages per simulated second on each key: a run at
20x real time sends ~5000 messages a second of wall time, more than a browser draws. The latest message of each
event key (rate 0 in the topic table: the seafloor's scene, the configs, a submap, a failsafe) is kept and sent
again when a viewer subscribes to it, as a latched ROS topic is: a viewer that connects after the start still
gets the seafloor. With `nav_errors`, each navigation pose's error against the simulator's truth goes to the viewer
too, as live/uuv/nav/<method>/error (NavError; nav_error.py): never on the bus. A failsafe, or a process that
crashed, was lost or given up on, is also a status notice (notices.py); every node's config is a read-only
parameter (config_params.py), updated when a node publishes a changed one.
"""

from __future__ import annotations

from typing import Any, Protocol

from google.protobuf.message import DecodeError

from coopnav import schemas, topics
from coopnav.schemas import header_stamp_ns
from coopnav.truth import truth_samples

from .config_params import ConfigParams
from .nav_error import ERROR_TYPE, TRUTH_KEY, LiveErrors
from .notices import Notices

CONFIG_TYPE, TRUTH_TYPE, POSE_TYPE = "coopnav.v1.NodeConfig", "coopnav.v1.GroundTruthSeries", "coopnav.v1.NavPose"


class Sink(Protocol):
    def channel(self, key: str, type_name: str, schema_data: bytes) -> Any: ...

    def log(self, channel: Any, payload: bytes, log_time_ns: int) -> None: ...

    def time(self, now_ns: int) -> None: ...

    def status(self, level: str, text: str) -> None: ...

    def parameters(self, values: dict[str, object]) -> None: ...


class LiveView:
    def __init__(self, sink: Sink, max_rate_hz: float = 0.0, time_period_s: float = 0.1, nav_errors: bool = True):
        self.sink = sink
        self.errors = LiveErrors() if nav_errors else None
        self.min_gap_ns = round(1e9 / max_rate_hz) if max_rate_hz > 0 else 0
        self.time_period_ns = round(time_period_s * 1e9)
        self._channels: dict[str, Any] = {}
        self._last_ns: dict[str, int] = {}  # the log time of each key's latest message sent
        self._time_sent_ns: int | None = None
        self._latched: dict[str, tuple[Any, bytes, int]] = {}  # event key -> (channel, payload, log time)
        self._is_event: dict[str, bool] = {}
        self.sent = 0
        self.thinned = 0  # held back by max_rate_hz
        self.unknown_type = 0  # samples without a type in the topic table: not shown
        self._notices = Notices()
        self.params = ConfigParams()
        self.notices = 0  # status notices sent (failsafes, crashed or lost processes)
        self.malformed = 0  # messages the view could not decode for its parameters, notices or errors

    def handle(self, key: str, type_name: str, payload: bytes, now_ns: int) -> None:
        if not type_name:
            self.unknown_type += 1
            return
        self._show(key, type_name, payload, now_ns)
        try:  # what the view makes of it, from every message (thinned or not)
            self._derive(key, type_name, payload, now_ns)
        except (DecodeError, ValueError):
            self.malformed += 1

    def _show(self, key: str, type_name: str, payload: bytes, now_ns: int) -> None:
        stamp = None if type_name.startswith("foxglove.") else header_stamp_ns(payload)
        log_ns = stamp if stamp else now_ns
        last = self._last_ns.get(key)
        if self.min_gap_ns and last is not None and 0 <= log_ns - last < self.min_gap_ns:
            self.thinned += 1
            return
        channel = self._channels.get(key)
        if channel is None:
            channel = self._channels[key] = self.sink.channel(key, type_name, schemas.file_descriptor_set_for(type_name))
        self.sink.log(channel, payload, log_ns)
        self._last_ns[key] = log_ns
        self.sent += 1
        if self._event(key):
            self._latched[key] = (channel, payload, log_ns)

    def _derive(self, key: str, type_name: str, payload: bytes, now_ns: int) -> None:
        """Parameters from configs, notices from failsafes and supervisor events, errors from truth and poses."""
        if key.startswith("sys/config/") and type_name == CONFIG_TYPE:
            config = schemas.decode(type_name, payload)
            if changed := self.params.on_config(key.removeprefix("sys/config/"), config.config_json):
                self.sink.parameters(changed)
        if self._notices.wants(key) and (said := self._notices.notice(key, schemas.decode(type_name, payload))):
            self.sink.status(*said)
            self.notices += 1
        if self.errors is not None and self.errors.wants(key) and type_name in (TRUTH_TYPE, POSE_TYPE):
            msg = schemas.decode(type_name, payload)
            found = self.errors.on_truth(truth_samples(msg)) if key == TRUTH_KEY else self.errors.on_pose(msg)
            for error_key, error in found:
                self.handle(error_key, ERROR_TYPE, error.SerializeToString(), now_ns)

    def replay(self, key: str) -> bool:
        """A viewer subscribed to `key`: its latest message again if it is an event key (from the sink's thread:
        one dict read)."""
        latched = self._latched.get(key)
        if latched is not None:
            self.sink.log(*latched)
        return latched is not None

    def _event(self, key: str) -> bool:
        event = self._is_event.get(key)
        if event is None:
            try:
                event = self._is_event[key] = topics.lookup(key).rate_hz == 0
            except KeyError:
                event = self._is_event[key] = False
        return event

    def on_clock(self, now_ns: int) -> None:
        """Sim time advanced: the viewer's clock follows, every time_period_s of it."""
        if self._time_sent_ns is None or now_ns - self._time_sent_ns >= self.time_period_ns:
            self.sink.time(now_ns)
            self._time_sent_ns = now_ns

    @property
    def channels(self) -> int:
        return len(self._channels)
