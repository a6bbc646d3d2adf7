"""uuv_nav service shell: UUV sensor streams (+ USBL fixes over the acoustic link) -> navigation.

    python -m services.uuv_nav --scenario paper-high --instance coop [--method coop]

`--method M` is shorthand for `--set method=M` (and the instance name, if none given).
Never subscribes to ground truth.
"""

from __future__ import annotations

import sys

from coopnav import topics
from coopnav.geoframe import geo_frame
from coopnav.node import Node, ServiceSpec
from coopnav.service_main import run_service

from .config import NavConfig
from .messages import (
    INPUTS,
    KEYFRAMES,
    LOOPS,
    POSE,
    RANGES,
    SUBMAPS,
    USBL,
    VIZ_LOOPS,
    VIZ_POSE,
    VIZ_SUBMAP,
    inputs_for,
)

SPEC = ServiceSpec(
    name="uuv_nav",
    side="uuv",
    config=NavConfig,
    publishes=(POSE, KEYFRAMES, LOOPS, USBL, RANGES, SUBMAPS, VIZ_POSE, VIZ_SUBMAP, VIZ_LOOPS),
    subscribes=tuple(INPUTS),  # coop's; the other methods leave out the link (inputs_for)
    description="UUV navigation: INS EKF, MBES submap loop closures, iSAM2 pose graph with USBL fixes / OWTT ranges",
)


def setup(node: Node):
    # The estimation (gtsam, scipy, kiss-icp) is imported here, when the node runs: a launcher reads
    # SPEC alone (coopnav.launch.service_spec), and validating a scenario should not cost a second.
    from .core import NavCore
    from .state_files import keep_state

    if not node.instance:
        node.instance = node.config.method  # keys uuv/nav/<method>/...
    core = NavCore(node.config, geo_frame(node.scenario.scenario))

    kept = keep_state(node, core, topics.node_id(SPEC.name, node.instance))

    def handler(kind: str):
        def on_msg(msg) -> None:
            n_keyframes = len(core.keyframes)
            for template, out in core.handle(kind, msg, node.now_ns):
                node.publish(template, out)
            if kept.unsaved():
                kept.append_journal()
            if len(core.keyframes) != n_keyframes:
                kept.write_checkpoint()

        return on_msg

    for key, kind in inputs_for(node.config.method).items():
        node.subscribe(key, handler(kind))
    for template in SPEC.publishes:  # declared up front so the first estimates find their subscribers
        node.declare(template)

    def sync_counters(_now_ns: int) -> None:
        node.counters.update(core.all_counters())
        for tag, text in core.warnings():
            node.warn_once(tag, text)

    node.every(1.0, sync_counters)
    node.on_stop(lambda: sync_counters(node.now_ns))
    return core


def translate_method(argv: list[str]) -> list[str]:
    out, method, has_instance = [], None, False
    it = iter(argv)
    for a in it:
        if a == "--method":
            method = next(it, "")
        elif a.startswith("--method="):
            method = a.split("=", 1)[1]
        else:
            has_instance |= a == "--instance" or a.startswith("--instance=")
            out.append(a)
    if method:
        out += ["--set", f"method={method}"] + ([] if has_instance else ["--instance", method])
    return out


if __name__ == "__main__":
    sys.exit(run_service(SPEC, setup, translate_method(sys.argv[1:])))
