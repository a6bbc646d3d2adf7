"""The live view (services/foxglove_bridge): bus samples to Foxglove's WebSocket protocol, one channel per key
with the recording's protobuf schema, log times in sim time, the viewer's clock on sim time; the core alone with
a sink that keeps what it is given, then the SDK's server read by a WebSocket client as Foxglove reads it."""

from __future__ import annotations

import asyncio
import base64
import json
import logging
import re
import struct
from types import SimpleNamespace

import pytest
import websockets
from google.protobuf import descriptor_pb2

from coopnav import schemas
from coopnav.config import EXIT_CONFIG
from services.foxglove_bridge.__main__ import FoxgloveBridgeConfig, FoxgloveSink, setup
from services.foxglove_bridge.core import LiveView

S = 1_000_000_000
STATUS = "coopnav.v1.NodeStatus"


class KeptSink:
    def __init__(self):
        self.channels, self.logged, self.times, self.statuses, self.params = [], [], [], [], []

    def channel(self, key, type_name, schema_data):
        self.channels.append((key, type_name, schema_data))
        return key

    def log(self, channel, payload, log_time_ns):
        self.logged.append((channel, payload, log_time_ns))

    def time(self, now_ns):
        self.times.append(now_ns)

    def status(self, level, text):
        self.statuses.append((level, text))

    def parameters(self, values):
        self.params.append(values)


def status(node: str, stamp_ns: int) -> bytes:
    m = schemas.msgs.NodeStatus(node=node, processed_ns=stamp_ns)
    m.header.stamp_ns = stamp_ns
    return m.SerializeToString()


def test_each_key_is_one_channel_with_its_schema_and_each_message_its_own_sim_stamp():
    sink = KeptSink()
    view = LiveView(sink)
    view.handle("sys/status/a", STATUS, status("a", 3 * S), now_ns=5 * S)
    view.handle("sys/status/b", STATUS, status("b", 4 * S), now_ns=5 * S)
    view.handle("sys/status/a", STATUS, status("a", 6 * S), now_ns=6 * S)
    scene = schemas.foxglove_class("foxglove.SceneUpdate")().encode()
    view.handle("sim/viz/scene", "foxglove.SceneUpdate", scene, now_ns=7 * S)  # its own time type: the node's
    view.handle("some/key", "", b"\x01", now_ns=7 * S)  # not in the topic table: counted, not shown
    assert [(k, t) for k, t, _ in sink.channels] == [("sys/status/a", STATUS), ("sys/status/b", STATUS),
                                                     ("sim/viz/scene", "foxglove.SceneUpdate")]  # fmt: skip
    fds = descriptor_pb2.FileDescriptorSet.FromString(sink.channels[0][2])
    assert any(m.name == "NodeStatus" for f in fds.file for m in f.message_type)
    assert [(k, t) for k, _, t in sink.logged] == [("sys/status/a", 3 * S), ("sys/status/b", 4 * S),
                                                   ("sys/status/a", 6 * S), ("sim/viz/scene", 7 * S)]  # fmt: skip
    assert sink.logged[2][1] == status("a", 6 * S) and view.unknown_type == 1 and view.sent == 4


def test_max_rate_keeps_at_most_so_many_messages_per_simulated_second_on_each_key():
    sink = KeptSink()
    view = LiveView(sink, max_rate_hz=2.0)
    for k in range(20):  # 10 Hz on two keys for 2 s
        for key in ("sys/status/a", "sys/status/b"):
            view.handle(key, STATUS, status(key, k * S // 10), now_ns=k * S // 10)
    sent = [t for key, _, t in sink.logged if key == "sys/status/a"]
    assert sent == [0, S // 2, S, 3 * S // 2] and view.thinned == 32 and view.sent == 8
    view.handle("sys/status/a", STATUS, status("a", S), now_ns=2 * S)  # earlier than the last one sent: shown
    assert sink.logged[-1][2] == S


def test_an_event_key_s_latest_message_is_sent_again_to_a_viewer_that_subscribes_later():
    sink = KeptSink()
    view = LiveView(sink)
    for k in (1, 2):
        config = schemas.msgs.NodeConfig(node="sim", config_json=f'{{"k": {k}}}')
        config.header.stamp_ns = k * S
        view.handle("sys/config/sim", "coopnav.v1.NodeConfig", config.SerializeToString(), now_ns=k * S)
    view.handle("sys/status/a", STATUS, status("a", 3 * S), now_ns=3 * S)  # periodic: the next one will come
    assert view.replay("sys/config/sim") and not view.replay("sys/status/a") and not view.replay("never/seen")
    (again,) = sink.logged[3:]
    assert again == ("sys/config/sim", config.SerializeToString(), 2 * S)  # the latest, with its own log time


def _failsafe(vehicle: str, active: bool, reason: str, t_s: float) -> bytes:
    m = schemas.msgs.FailsafeEvent(vehicle=vehicle, active=active, reason=reason)
    m.header.stamp_ns = round(t_s * S)
    return m.SerializeToString()


def _event(node: str, event: str, t_s: float, exit_code: int = 0, detail: str = "") -> bytes:
    m = schemas.msgs.SupervisorEvent(node=node, event=event, exit_code=exit_code, detail=detail)
    m.header.stamp_ns = round(t_s * S)
    return m.SerializeToString()


def test_failsafes_and_processes_that_crash_or_are_lost_are_status_notices_besides_their_messages():
    sink = KeptSink()
    view = LiveView(sink)
    for fs in [("uuv", True, "command_timeout", 1.04), ("uuv", False, "recovered", 3.12),  # every start: no news
               ("uuv", True, "command_timeout", 12.3), ("uuv", False, "recovered", 13.0)]:  # fmt: skip
        view.handle("uuv/failsafe", "coopnav.v1.FailsafeEvent", _failsafe(*fs), 0)
    view.handle("usv/failsafe", "coopnav.v1.FailsafeEvent", _failsafe("usv", True, "battery_cutoff", 99.0), 0)
    for event in ("start", "ready", "crash", "restart", "lost", "give_up"):
        view.handle("sys/events", "coopnav.v1.SupervisorEvent", _event("uuv_nav-ins", event, 20.0, exit_code=-9,
                                                                       detail="3 restarts" if event == "give_up" else ""), 0)  # fmt: skip
    assert sink.statuses == [
        ("warning", "12.3 s: UUV failsafe (command_timeout): thrusters zeroed"),
        ("info", "13.0 s: UUV failsafe cleared (recovered)"),
        ("error", "99.0 s: USV battery cut off: the vehicle is dark"),
        ("warning", "20.0 s: uuv_nav-ins crash (exit -9)"),
        ("warning", "20.0 s: uuv_nav-ins lost"),
        ("error", "20.0 s: uuv_nav-ins give up: 3 restarts"),
    ]
    assert view.notices == 6 and len(sink.logged) == 11  # the messages themselves go too


def test_the_viewer_clock_follows_sim_time_each_period():
    sink = KeptSink()
    view = LiveView(sink, time_period_s=0.5)
    for k in range(1, 31):  # the clock's 10 Hz ticks for 3 s
        view.on_clock(k * S // 10)
    assert sink.times == [S // 10 + k * S // 2 for k in range(6)]


async def _read_as_foxglove(port: int, view: LiveView) -> tuple[dict, list, list]:
    """Connect, wait for the advertisement of what `view` is given, subscribe to all, read the frames: the
    latched config, a status, the clock."""
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]) as ws:
        info = json.loads(await asyncio.wait_for(ws.recv(), 5))
        view.handle("sys/status/a", STATUS, status("a", 3 * S), now_ns=3 * S)  # before anyone subscribed: unseen
        config = schemas.msgs.NodeConfig(node="a")
        config.header.stamp_ns = 2 * S
        view.handle("sys/config/a", "coopnav.v1.NodeConfig", config.SerializeToString(), now_ns=3 * S)  # latched
        advertised = json.loads(await asyncio.wait_for(ws.recv(), 5))
        while len(advertised["channels"]) < 2:
            advertised["channels"] += json.loads(await asyncio.wait_for(ws.recv(), 5))["channels"]
        subscriptions = [{"id": 10 + c["id"], "channelId": c["id"]} for c in advertised["channels"]]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
        frames = [await asyncio.wait_for(ws.recv(), 5)]  # the config, sent again on the subscription
        for _ in range(50):  # until the server has taken the subscription
            view.handle("sys/status/a", STATUS, status("a", 4 * S), now_ns=4 * S)
            try:
                frames.append(await asyncio.wait_for(ws.recv(), 0.1))
                break
            except TimeoutError:
                continue
        view.on_clock(9 * S)
        frames.append(await asyncio.wait_for(ws.recv(), 5))
        return info, advertised["channels"], frames


def test_foxglove_reads_the_channels_schemas_messages_and_sim_time_from_the_server():
    sink = FoxgloveSink(FoxgloveBridgeConfig(port=0))  # any free port
    view = LiveView(sink)
    sink.view = view
    try:
        info, channels, frames = asyncio.run(_read_as_foxglove(sink.server.port, view))
    finally:
        sink.stop()
    assert info["op"] == "serverInfo" and "time" in info["capabilities"]
    channel, config_channel = sorted(channels, key=lambda c: c["topic"] != "sys/status/a")
    _, subscription, log_time = struct.unpack_from("<BIQ", frames[0])
    assert (subscription, log_time) == (10 + config_channel["id"], 2 * S)
    assert schemas.decode("coopnav.v1.NodeConfig", frames[0][13:]).node == "a"
    assert (channel["topic"], channel["encoding"], channel["schemaName"], channel["schemaEncoding"]) == (
        "sys/status/a", "protobuf", STATUS, "protobuf")  # fmt: skip
    assert base64.b64decode(channel["schema"]) == schemas.file_descriptor_set_for(STATUS)
    message, clock = frames[-2:]
    opcode, subscription, log_time = struct.unpack_from("<BIQ", message)
    assert (opcode, subscription, log_time) == (1, 10 + channel["id"], 4 * S)  # MessageData
    decoded = schemas.decode(STATUS, message[13:])
    assert decoded.node == "a" and decoded.header.stamp_ns == 4 * S
    assert struct.unpack("<BQ", clock) == (2, 9 * S)  # Time


async def _status_as_foxglove(port: int, view: LiveView) -> dict:
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]) as ws:
        await asyncio.wait_for(ws.recv(), 5)  # serverInfo
        for fs in [("uuv", False, "recovered", 3.1), ("uuv", True, "command_timeout", 5.0)]:
            view.handle("uuv/failsafe", "coopnav.v1.FailsafeEvent", _failsafe(*fs), 0)
        while True:
            frame = await asyncio.wait_for(ws.recv(), 5)
            if isinstance(frame, str) and json.loads(frame)["op"] == "status":
                return json.loads(frame)


def test_foxglove_gets_a_notice_as_a_status_operation():  # the first (the start's recovery) is none
    sink = FoxgloveSink(FoxgloveBridgeConfig(port=0))
    try:
        status = asyncio.run(_status_as_foxglove(sink.server.port, LiveView(sink)))
    finally:
        sink.stop()
    assert status["message"] == "5.0 s: UUV failsafe (command_timeout): thrusters zeroed" and status["level"] == 1


def _config(node: str, config: dict, t_s: float) -> bytes:
    m = schemas.msgs.NodeConfig(node=node, config_json=json.dumps(config))
    m.header.stamp_ns = round(t_s * S)
    return m.SerializeToString()


def test_each_node_s_config_is_a_parameter_per_leaf_updated_when_it_changes():
    sink = KeptSink()
    view = LiveView(sink)
    autopilot = {"cruise_speed_mps": 1.0, "heading": {"kp": 2.5, "ki": 0.02}, "sysid": 1, "radio": None,
                 "legs": [[0.0, 1.0], [2.0, 3.0]], "gains": [1, 2.5]}  # fmt: skip
    view.handle("sys/config/uuv_autopilot", "coopnav.v1.NodeConfig", _config("uuv_autopilot", autopilot, 0.0), 0)
    assert sink.params[0] == {"uuv_autopilot.cruise_speed_mps": 1.0, "uuv_autopilot.heading.kp": 2.5,
                              "uuv_autopilot.heading.ki": 0.02, "uuv_autopilot.sysid": 1,
                              "uuv_autopilot.legs": "[[0.0, 1.0], [2.0, 3.0]]", "uuv_autopilot.gains": [1.0, 2.5]}
    autopilot["heading"]["kp"] = 3.0  # a PARAM_SET: the node publishes its config again
    view.handle("sys/config/uuv_autopilot", "coopnav.v1.NodeConfig", _config("uuv_autopilot", autopilot, 60.0), 0)
    assert sink.params[1] == {"uuv_autopilot.heading.kp": 3.0}  # only what changed
    assert view.params.get(["uuv_autopilot.heading.kp", "nope"]) == {"uuv_autopilot.heading.kp": 3.0}
    assert len(view.params.get([])) == 6


async def _parameters_as_foxglove(port: int) -> tuple[dict, dict, dict]:
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]) as ws:
        info = json.loads(await asyncio.wait_for(ws.recv(), 5))
        await ws.send(json.dumps({"op": "getParameters", "parameterNames": [], "id": "all"}))
        await ws.send(json.dumps({"op": "setParameters", "id": "set",
                                  "parameters": [{"name": "sim.physics_hz", "value": 100.0}]}))  # fmt: skip
        replies = {}
        while not {"all", "set", "status"} <= set(replies):
            op = json.loads(await asyncio.wait_for(ws.recv(), 5))
            replies[op.get("id", op["op"])] = op
        assert replies["status"]["message"].startswith("parameters are read-only here")
        return info, replies["all"], replies["set"]


def test_foxglove_reads_the_configs_as_parameters_and_a_set_is_refused_with_a_notice():
    sink = FoxgloveSink(FoxgloveBridgeConfig(port=0))
    view = LiveView(sink)
    sink.view = view
    view.handle("sys/config/sim", "coopnav.v1.NodeConfig", _config("sim", {"physics_hz": 50.0, "seed": 7}, 0.0), 0)
    try:
        info, every, after_set = asyncio.run(_parameters_as_foxglove(sink.server.port))
    finally:
        sink.stop()
    assert "parameters" in info["capabilities"]
    assert {p["name"]: p["value"] for p in every["parameters"]} == {"sim.physics_hz": 50.0, "sim.seed": 7}
    assert [(p["name"], p["value"]) for p in after_set["parameters"]] == [("sim.physics_hz", 50.0)]  # unchanged


def test_a_port_in_use_ends_the_service_with_one_line_saying_so_as_a_bad_config(capsys):
    first = FoxgloveSink(FoxgloveBridgeConfig(port=0))
    port = first.server.port
    node = SimpleNamespace(config=FoxgloveBridgeConfig(port=port), log=logging.getLogger("test"))
    try:
        with pytest.raises(SystemExit) as end:
            setup(node)
    finally:
        first.stop()
    assert end.value.code == EXIT_CONFIG  # not restarted: the supervisor fails the run with this line
    assert re.fullmatch(f"foxglove_bridge: cannot serve on 127.0.0.1:{port}: .*in use.*\n",
                        capsys.readouterr().err), "one line on stderr"


def test_coopnav_up_names_where_the_live_view_serves():
    from coopnav.config import load_scenario
    from coopnav.run_overrides import apply_run_overrides
    from coopnav.up import live_view_address

    assert live_view_address(load_scenario("paper-high")) is None  # declared, not enabled
    assert live_view_address(apply_run_overrides(load_scenario("paper-high"), foxglove_port=8801)) == "ws://localhost:8801"
    anywhere = apply_run_overrides(load_scenario("paper-high"), foxglove_port=0, sets=["foxglove_bridge.host=10.0.0.5"])
    assert live_view_address(anywhere) == "ws://10.0.0.5 on a free port (logs/foxglove_bridge.log)"
