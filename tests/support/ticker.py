"""A small real clock-source process for the platform tests (stands in for services/sim).

Publishes sim/clock each step, sim/status at 1 Hz and a DepthSample at 5 Hz on
uuv/sensors/depth, honours lock-step like the simulator, and can crash once on
purpose (`crash_at_s` with a `crash_marker` file) to exercise restart policies.
"""

from __future__ import annotations

import os
import sys
import time

from pydantic import Field

from coopnav.config import StrictModel
from coopnav.lockstep import LockstepGate
from coopnav.node import Node, ServiceSpec
from coopnav.schemas import msgs
from coopnav.service_main import run_service


class TickerConfig(StrictModel):
    step_hz: float = Field(50.0, gt=0)
    crash_at_s: float = -1.0
    crash_marker: str = ""
    stall_warn_s: float = Field(10.0, gt=0)  # the lock-step's status while it waits, as the simulator's
    wait_for: list[str] = []  # lock-step nodes from the start (coopnav.lockstep `expected`)
    step_sleep_s: float = Field(0.0, ge=0)  # wall time slept per step: a run that lasts long enough to watch


SPEC = ServiceSpec(
    name="sim",
    side="sim",
    config=TickerConfig,
    publishes=("sim/clock", "sim/status", "uuv/sensors/depth"),
    clock_source=True,
    description=__doc__,
)


def setup(node: Node) -> None:
    cfg: TickerConfig = node.config
    meta = node.scenario.scenario
    gate = LockstepGate(node.session, node.id, stall_warn_s=cfg.stall_warn_s, expected=cfg.wait_for)
    step_ns = int(1e9 / cfg.step_hz)
    end_ns = int(meta.duration_s * 1e9)
    state = {"t": 0, "wall0": None, "done": False}

    def step() -> None:
        if state["done"]:
            node.poll(timeout=0.05)
            return
        if state["wall0"] is None:
            deadline = time.monotonic() + 30.0
            while not set(cfg.wait_for) <= gate.alive() and time.monotonic() < deadline:  # as the simulator
                node.stop_event.wait(0.02)  # does: no clock before the nodes it waits for are seen alive
            state["wall0"] = time.perf_counter()
        t = state["t"] + step_ns
        gate.wait(t, node.stop_event, on_stall=lambda: node.publish(
            "sim/status", msgs.SimStatus(waiting_for=gate.last_waited_for)))
        state["t"] = t
        node.set_time(t)
        if cfg.crash_at_s >= 0 and t >= cfg.crash_at_s * 1e9 and not os.path.exists(cfg.crash_marker):
            open(cfg.crash_marker, "w").close()
            os._exit(3)
        if (t // step_ns) % max(1, int(cfg.step_hz / 5)) == 0:
            node.publish("uuv/sensors/depth", msgs.DepthSample(depth_m=t / 1e9, std_m=0.2))
        node.publish("sim/clock", msgs.Clock(sim_time_ns=t))
        if t % 1_000_000_000 == 0 or t >= end_ns:
            rtf = (t / 1e9) / max(1e-9, time.perf_counter() - state["wall0"])
            node.publish("sim/status", msgs.SimStatus(real_time_factor=rtf, finished=t >= end_ns))
            state["done"] = t >= end_ns
        node.poll()
        if cfg.step_sleep_s:
            time.sleep(cfg.step_sleep_s)

    node.spin = lambda: _loop(node, step)  # the clock source drives its own loop
    node.on_stop(gate.close)


def _loop(node: Node, step) -> None:
    while not node.stop_event.is_set():
        step()


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup))
