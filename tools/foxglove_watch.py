"""Watch a run's live view as Foxglove would (its WebSocket protocol, foxglove.sdk.v1), without Foxglove: connect
to the bridge (`coopnav up --foxglove PORT`), subscribe to every channel it advertises, and print per key the
messages, their rate over the viewer's clock (sim time) and the schema, and each navigation method's live error
against truth (RMS and max horizontal, mean NEES), and the server's notices, at the end (--seconds, or Ctrl-C).

    python tools/foxglove_watch.py --port 8765 --seconds 30
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import struct
import threading
import time
from dataclasses import dataclass, field

import websockets

from coopnav.schemas import msgs

NavError = msgs.NavError

SUBPROTOCOL = "foxglove.sdk.v1"


@dataclass
class Watched:
    channels: dict[int, dict] = field(default_factory=dict)  # advertised, by id
    messages: list[tuple[str, int, bytes]] = field(default_factory=list)  # (key, log time ns, payload)
    times: list[tuple[float, int]] = field(default_factory=list)  # (wall monotonic s, the server's sim time ns)
    statuses: list[tuple[int, str]] = field(default_factory=list)  # the server's notices: (level 0 info .. 2 error, text)
    parameters: dict[str, object] = field(default_factory=dict)  # the server's parameters (the nodes' configs)


async def watch(port: int, stop: threading.Event, seen: Watched, connect_for_s: float = 120.0,
                host: str = "127.0.0.1") -> bool:  # fmt: skip
    """Until `stop` or the server closes; False if no server came within connect_for_s."""
    deadline = time.monotonic() + connect_for_s
    while True:  # the bridge starts with the run
        try:
            ws = await websockets.connect(f"ws://{host}:{port}", subprotocols=[SUBPROTOCOL], max_size=None)
            break
        except OSError:
            if time.monotonic() > deadline or stop.is_set():
                return False
            await asyncio.sleep(0.2)
    async with ws:
        asked_s = 0.0  # parameters asked for every 2 s: nodes publish their configs as they start
        while not stop.is_set():
            if time.monotonic() - asked_s > 2.0:
                await ws.send(json.dumps({"op": "getParameters", "parameterNames": [], "id": "all"}))
                asked_s = time.monotonic()
            try:
                frame = await asyncio.wait_for(ws.recv(), 0.5)
            except TimeoutError:
                continue
            except websockets.ConnectionClosed:
                break
            if isinstance(frame, str):
                op = json.loads(frame)
                if op["op"] == "advertise":
                    for c in op["channels"]:
                        seen.channels[c["id"]] = c
                    subscriptions = [{"id": c["id"], "channelId": c["id"]} for c in op["channels"]]
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
                elif op["op"] == "status":
                    seen.statuses.append((op["level"], op["message"]))
                elif op["op"] == "parameterValues":
                    seen.parameters.update({p["name"]: p.get("value") for p in op["parameters"]})
            elif frame[0] == 1:  # MessageData: u8 opcode, u32 subscription (= the channel's id), u64 log time
                _, sub, log_ns = struct.unpack_from("<BIQ", frame)
                seen.messages.append((seen.channels[sub]["topic"], log_ns, frame[13:]))
            elif frame[0] == 2:  # Time: u8 opcode, u64 the server's time
                seen.times.append((time.monotonic(), struct.unpack("<BQ", frame)[1]))
    return True


def summary(seen: Watched) -> str:
    span_s = (seen.times[-1][1] - seen.times[0][1]) / 1e9 if len(seen.times) > 1 else 0.0
    counts: dict[str, int] = {}
    for key, _, _ in seen.messages:
        counts[key] = counts.get(key, 0) + 1
    schema = {c["topic"]: c["schemaName"] for c in seen.channels.values()}
    lines = [f"{len(schema)} channels, {len(seen.messages)} messages over {span_s:.1f} s of sim time"]
    for key in sorted(schema):
        rate = f"{counts.get(key, 0) / span_s:7.1f} /s" if span_s else ""
        lines.append(f"{key:40s} {counts.get(key, 0):7d} {rate}  {schema[key]}")
    for key in sorted(k for k in schema if schema[k] == "coopnav.v1.NavError"):
        errors = [NavError.FromString(p) for k, _, p in seen.messages if k == key]
        if errors:
            rms = math.sqrt(sum(e.horizontal_m**2 for e in errors) / len(errors))
            nees = [e.horizontal_nees for e in errors if e.horizontal_sigma_m > 0]
            lines.append(f"{key}: horizontal RMS {rms:.3f} m, max {max(e.horizontal_m for e in errors):.3f} m"
                         + (f", mean NEES {sum(nees) / len(nees):.2f} (2 if consistent)" if nees else ""))
    lines += [f"notice ({('info', 'warning', 'error')[level]}): {text}" for level, text in seen.statuses]
    nodes = sorted({name.split(".", 1)[0] for name in seen.parameters})
    lines.append(f"{len(seen.parameters)} parameters (the nodes' configs) of {len(nodes)} nodes: {', '.join(nodes)}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--port", type=int, default=8765)
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--seconds", type=float, default=0.0, help="stop after this much wall time (0: at Ctrl-C)")
    args = ap.parse_args()
    stop, seen = threading.Event(), Watched()
    if args.seconds:
        threading.Timer(args.seconds, stop.set).start()
    try:
        asyncio.run(watch(args.port, stop, seen, host=args.host))
    except KeyboardInterrupt:
        pass
    print(summary(seen))


if __name__ == "__main__":
    main()
