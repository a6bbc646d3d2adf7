"""Foxglove bridge: the bus live in Foxglove (its WebSocket protocol: "Open connection" ws://HOST:PORT), as
foxglove_bridge serves a ROS graph. Every key the recorder records (`keyexpr`) is a channel with the same
protobuf schema, the viewer's clock is sim time; off the command path, and off by default (`coopnav up
--foxglove`, or nodes.foxglove_bridge.enabled)."""

from __future__ import annotations

import sys

import foxglove
from foxglove import Parameter, ParameterType
from foxglove.websocket import ServerListener, StatusLevel
from pydantic import Field

from coopnav.config import EXIT_CONFIG, StrictModel
from coopnav.node import Node, ServiceSpec
from coopnav.service_main import run_service
from services.foxglove_bridge.config_params import READ_ONLY
from services.foxglove_bridge.core import LiveView

STATUS_LEVELS = {"info": StatusLevel.Info, "warning": StatusLevel.Warning, "error": StatusLevel.Error}


class FoxgloveBridgeConfig(StrictModel):
    host: str = Field("127.0.0.1", description="address the WebSocket server binds (0.0.0.0: every interface)")
    port: int = Field(8765, ge=0, le=65535, description="its TCP port (Foxglove's default; 0: any free one, logged)")
    keyexpr: str = Field("**", description="what to show (a Zenoh key expression)")
    max_rate_hz: float = Field(0.0, ge=0, description="at most this many messages per simulated second on each "
                                                      "key (0: every one)")  # fmt: skip
    time_period_s: float = Field(0.1, gt=0, description="send the viewer sim time this often (sim seconds)")
    nav_errors: bool = Field(True, description="send each navigation pose's error against the simulator's truth "
                                               "(live/uuv/nav/<method>/error, to the viewer only)")  # fmt: skip
    backlog: int = Field(4096, gt=0, description="messages held per viewer that reads slower than the run sends "
                                                 "(the oldest go first)")  # fmt: skip


SPEC = ServiceSpec(
    name="foxglove_bridge",
    side="sys",
    config=FoxgloveBridgeConfig,
    publishes=("sys/status/{node}", "sys/config/{node}"),
    subscribes=("**",),
    description=__doc__,
)


def _parameters(values: dict[str, object]) -> list[Parameter]:
    return [Parameter(k, value=v, type=ParameterType.Float64 if isinstance(v, float) else None)
            for k, v in values.items()]  # fmt: skip


class FoxgloveSink:
    """LiveView's sink on foxglove-sdk's WebSocket server (a context of its own: nothing else logs to it). The
    owner sets `view` (a LiveView): the server's thread asks it for latched messages when a viewer subscribes and
    for parameter values."""

    def __init__(self, cfg: FoxgloveBridgeConfig):
        self.view: LiveView | None = None
        self.context = foxglove.Context()
        self.server = foxglove.start_server(name="coopnav", host=cfg.host, port=cfg.port, context=self.context,
                                            capabilities=[foxglove.Capability.Time, foxglove.Capability.Parameters],
                                            server_listener=_Listener(self), message_backlog_size=cfg.backlog)

    def channel(self, key: str, type_name: str, schema_data: bytes) -> foxglove.Channel:
        schema = foxglove.Schema(name=type_name, encoding="protobuf", data=schema_data)
        return foxglove.Channel(key, schema=schema, message_encoding="protobuf", context=self.context)

    def log(self, channel: foxglove.Channel, payload: bytes, log_time_ns: int) -> None:
        channel.log(payload, log_time=log_time_ns)

    def time(self, now_ns: int) -> None:
        self.server.broadcast_time(now_ns)

    def status(self, level: str, text: str) -> None:
        self.server.publish_status(text, STATUS_LEVELS[level])

    def parameters(self, values: dict[str, object]) -> None:
        self.server.publish_parameter_values(_parameters(values))

    def stop(self) -> None:
        self.server.stop()


class _Listener(ServerListener):
    """The server's callbacks (on its own thread): a subscription gets the latched message again; parameters are
    the nodes' configs, read-only."""

    def __init__(self, sink: FoxgloveSink):
        self.sink = sink

    def on_subscribe(self, client, channel) -> None:
        if self.sink.view is not None:
            self.sink.view.replay(channel.topic)

    def on_get_parameters(self, client, param_names, request_id=None) -> list[Parameter]:
        return _parameters(self.sink.view.params.get(param_names)) if self.sink.view is not None else []

    def on_set_parameters(self, client, parameters, request_id=None) -> list[Parameter]:
        self.sink.status("warning", READ_ONLY)
        return self.on_get_parameters(client, [p.name for p in parameters], request_id)  # unchanged


def setup(node: Node) -> None:
    cfg: FoxgloveBridgeConfig = node.config
    try:
        sink = FoxgloveSink(cfg)
    except RuntimeError as e:  # the SDK's FoxgloveError: a port in use, an address not ours
        # A setting to change, not a fault a restart mends: exit as a bad config does (not restarted).
        print(f"foxglove_bridge: cannot serve on {cfg.host}:{cfg.port}: {e}", file=sys.stderr)
        raise SystemExit(EXIT_CONFIG) from None
    view = LiveView(sink, cfg.max_rate_hz, cfg.time_period_s, cfg.nav_errors)
    sink.view = view
    node.log.info("Foxglove live view on ws://%s:%d (Open connection -> Foxglove WebSocket)", cfg.host,
                  sink.server.port)  # fmt: skip

    def on_sample(key: str, type_name: str, payload: bytes) -> None:
        view.handle(key, type_name, payload, node.now_ns)

    def counters(now_ns: int) -> None:
        node.counters.update({"sent": view.sent, "thinned": view.thinned, "unknown_type": view.unknown_type,
                              "channels": view.channels, "notices": view.notices, "malformed": view.malformed,
                              "nav_error_no_truth": view.errors.no_truth if view.errors else 0})  # fmt: skip

    node.subscribe_raw(cfg.keyexpr, on_sample, only=True)
    node.on_clock(view.on_clock)
    node.every(1.0, counters)
    node.on_stop(sink.stop)


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
