"""Recorder: every key on the bus into one self-describing MCAP (log time = sim time)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from pydantic import Field

from coopnav import mcaptools
from coopnav.config import StrictModel
from coopnav.node import Node, ServiceSpec
from coopnav.service_main import run_service
from services.recorder.core import RecorderCore


class RecorderConfig(StrictModel):
    path: str = Field("run.mcap", description="output MCAP file")
    keyexpr: str = Field("**", description="what to record")
    flush_every: int = Field(200, gt=0, description="flush to the OS every N messages")
    flush_period_s: float = Field(1.0, gt=0, description="also flush every this much sim time")
    chunk_size: int = Field(64 * 1024, ge=4096, description="MCAP chunk size, bytes")


SPEC = ServiceSpec(
    name="recorder",
    side="sys",
    config=RecorderConfig,
    publishes=("sys/status/{node}", "sys/config/{node}"),
    subscribes=("**",),
    description=__doc__,
)


STOP_DRAIN_QUIET_S, STOP_DRAIN_MAX_S = 0.05, 1.0


def setup(node: Node) -> None:
    cfg: RecorderConfig = node.config
    path = Path(cfg.path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # A recorder restarted after a crash finds its predecessor's unfinished file: keep it.
    if (kept := mcaptools.set_aside_unfinished(path)) is not None:
        node.count("unfinished_recording_kept")
        node.log.warning("%s was unfinished (a recorder before this one stopped without closing it): kept as %s",
                         path, kept.name)
    stream = open(path, "wb")  # noqa: SIM115 - closed in on_stop
    core = RecorderCore(stream, flush_every=cfg.flush_every, chunk_size=cfg.chunk_size)
    sc = node.scenario
    toml_text = Path(sc.path).read_text() if sc.path else ""
    core.record_scenario(sc.scenario.name, toml_text)

    def on_sample(key: str, type_name: str, payload: bytes) -> None:
        if not type_name:
            node.count(f"unknown_type:{key}")
        core.handle(key, type_name, payload, node.now_ns)

    def on_stop() -> None:
        # The supervisor stops the recorder last, right after publishing the other nodes' stop events:
        # take what is still queued or on its way (until 50 ms pass without a sample), then finish.
        quiet_until = time.monotonic() + STOP_DRAIN_QUIET_S  # (poll's own wait ends at once when stopping)
        give_up = time.monotonic() + STOP_DRAIN_MAX_S  # a node still publishing must not hold the file open
        while time.monotonic() < min(quiet_until, give_up):
            if node.poll():
                quiet_until = time.monotonic() + STOP_DRAIN_QUIET_S
            else:
                time.sleep(0.005)
        core.finish()
        stream.close()
        node.log.info("wrote %d messages to %s", core.messages, path)

    node.subscribe_raw(cfg.keyexpr, on_sample, only=True)
    node.every(cfg.flush_period_s, lambda now_ns: core.flush())
    node.on_stop(on_stop)


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
