"""Autonomy / MAVLink costs: signed pack, verified parse, a 500-item mission upload, control steps.

    python tools/bench/autonomy_bench.py
"""

from __future__ import annotations

import time

from coopnav import mission as M
from coopnav.geoframe import TangentPlane
from coopnav.mavlink import MavlinkCodec, mavlink2
from coopnav.mission_upload import MissionUpload
from services.usv_follower.config import FollowerConfig
from services.usv_follower.core import FollowerCore
from services.usv_follower.tracker import Fix
from services.uuv_autopilot.config import AutopilotConfig
from services.uuv_autopilot.control import NavState
from services.uuv_autopilot.core import AutopilotCore

KEY = bytes(range(32))
GEO = TangentPlane((37.5, 129.5))


def per_call_us(fn, n: int) -> float:
    t = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t) / n * 1e6


def main() -> None:
    gcs, rx = MavlinkCodec(255, 190, KEY, 1), MavlinkCodec(1, 1, KEY, 0)
    cmd = gcs.mav.command_long_encode(1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    print(f"signed pack            {per_call_us(lambda: gcs.pack(cmd), 20000):7.1f} us/frame")
    frames = [gcs.pack(cmd) for _ in range(20000)]
    it = iter(frames)
    print(f"parse + verify         {per_call_us(lambda: rx.parse(next(it)), 20000):7.1f} us/frame")

    core = AutopilotCore(AutopilotConfig(), GEO, KEY)
    items = M.renumber([M.waypoint(0, *GEO.to_geodetic(i * 2.0, (i % 2) * 40.0), 20.0) for i in range(500)])
    t = time.perf_counter()
    up = MissionUpload(gcs.mav, 1, items)
    out = gcs.pack(up.last)
    while up.result is None:
        out = b"".join(gcs.pack(n) for n in (up.on_message(m) for m in gcs.parse(core.on_mavlink(out))) if n)
    print(f"500-item upload        {(time.perf_counter() - t) * 1e3:7.1f} ms (in process, result {up.result})")

    core.armed, core.mode = True, "mission"
    k = [0]

    def ap_step():
        k[0] += 1
        core.on_nav(NavState(k[0] * 0.1, k[0] * 0.1, 0.3, 20.0, 0, 0, 0.01, 1.0, 0.0, 0.0, 0.0))
        core.control(k[0] * 0.1)

    print(f"autopilot control step {per_call_us(ap_step, 5000):7.1f} us")
    fo = FollowerCore(FollowerConfig())
    j = [0]

    def fo_step():
        j[0] += 1
        t = j[0] * 0.1
        fo.on_gnss(t, t * 0.9, 0.0)
        fo.on_ahrs(0.0, 0.0)
        if j[0] % 10 == 0:
            fo.on_fix(Fix(t, t + 15.0, 0.0, 40.0, 43.0))
        fo.control(t)

    print(f"follower control step  {per_call_us(fo_step, 5000):7.1f} us")


if __name__ == "__main__":
    main()
