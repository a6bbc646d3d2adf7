"""CPU of the smaller services' cores fed a recording in one process: the rest of "the same work
without the bus" that system_bench.py compares the whole system with.

    /work/venv/bin/python tools/bench/cores_cost.py RUN.mcap

system_bench.py's work without the bus is the simulator core and the three navigation cores.
These are the other cores with a pure API, fed the recording's own inputs in log-time order
(decoding not timed; CPU is time.process_time() around the core calls only):
  recorder   every recorded message written again into an MCAP in memory (RecorderCore)
  autopilot  the mission upload from the ground station, then its navigation source and the DVL
             (ControlStepper over AutopilotCore, as the service wires them)
  follower   the USV's GNSS, AHRS, USBL pings and fixes (FollowerStepper over FollowerCore)
  usbl       the USV's GNSS, AHRS and USBL measurements -> fixes (UsblCore)
Left out: the acoustic link (its model costs ~15 us a packet, ~330 packets per 300 s; the
truth bookkeeping is in its shell) and the MAVLink gateway (frames relayed to UDP).
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import time
import tomllib
from functools import partial
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from coopnav import geometry, mavlink  # noqa: E402
from coopnav.acoustic import usbl_measurement  # noqa: E402
from coopnav.config import ScenarioMeta  # noqa: E402
from coopnav.geoframe import GeoFrame, geo_frame  # noqa: E402
from coopnav.recording import iter_records, read_metadata  # noqa: E402
from services.recorder.core import RecorderCore  # noqa: E402
from services.usv_follower.config import FollowerConfig  # noqa: E402
from services.usv_follower.core import FollowerCore  # noqa: E402
from services.usv_follower.stepper import FollowerStepper  # noqa: E402
from services.usv_follower.tracker import Fix  # noqa: E402
from services.usv_usbl.__main__ import make_core, sample_time  # noqa: E402
from services.usv_usbl.config import UsblServiceConfig  # noqa: E402
from services.usv_usbl.core import Measurement  # noqa: E402
from services.uuv_autopilot.__main__ import nav_state  # noqa: E402
from services.uuv_autopilot.config import AutopilotConfig  # noqa: E402
from services.uuv_autopilot.core import AutopilotCore  # noqa: E402
from services.uuv_autopilot.stepper import ControlStepper  # noqa: E402


def timed(calls) -> float:
    """CPU seconds of running every prepared zero-argument call."""
    c0 = time.process_time()
    for call in calls:
        call()
    return time.process_time() - c0


def recorder_cost(path: str) -> float:
    records = list(iter_records(path))
    core = RecorderCore(io.BytesIO())
    return timed(
        [partial(core.handle, r.key, r.type_name, r.data, r.log_time_ns) for r in records] + [core.finish]
    )


def autopilot_cost(path: str, meta: dict, geo: GeoFrame) -> float:
    cfg = AutopilotConfig.model_validate(json.loads(meta["config/uuv_autopilot"]["json"]))
    core = AutopilotCore(cfg, geo, mavlink.load_key(cfg.signing_key))
    stepper = ControlStepper(core, causal=cfg.dvl_order == "causal")
    calls = []
    for r in iter_records(path, {"uuv/mavlink/in/gcs", cfg.nav_source, "uuv/sensors/dvl"}):
        m = r.decode()
        if r.key == "uuv/mavlink/in/gcs":
            calls.append(partial(core.on_mavlink, m.data))
        elif r.key == "uuv/sensors/dvl":
            t = m.header.sample_ns or m.header.stamp_ns
            calls.append(partial(stepper.on_dvl, t, m.bottom_lock, m.altitude_m))
        else:
            t = m.header.sample_ns or m.header.stamp_ns
            calls.append(partial(stepper.on_pose, t, nav_state(m)))
    cost = timed(calls)
    if core.mode == "idle":
        raise SystemExit(f"{path}: the autopilot replay never left idle (mission upload not replayed)")
    return cost


def follower_cost(path: str, meta: dict) -> float:
    stepper = FollowerStepper(
        FollowerCore(FollowerConfig.model_validate(json.loads(meta["config/usv_follower"]["json"])))
    )
    calls = []
    for r in iter_records(path, {"usv/sensors/gnss", "usv/sensors/ahrs", "usv/sensors/usbl", "usv/usbl/fix"}):
        m = r.decode()
        t = m.header.sample_ns or m.header.stamp_ns
        if r.key == "usv/sensors/gnss":
            calls.append(partial(stepper.on_gnss, t, m.position_map.x, m.position_map.y, m.valid))
        elif r.key == "usv/sensors/ahrs":
            roll, pitch, yaw = geometry.quat_to_euler(geometry.quat(m.orientation))
            calls.append(partial(stepper.on_ahrs, t, yaw, m.angular_velocity.z, roll, pitch))
        elif r.key == "usv/sensors/usbl":
            expect = usbl_measurement.usable(
                m.valid, m.slant_range_m, m.horizontal_angle_rad, m.vertical_angle_rad
            )
            calls.append(partial(stepper.on_ping, t, expect))
        else:
            fix = Fix(t / 1e9, m.position.x, m.position.y, m.position.z, m.slant_range_m)
            calls.append(partial(stepper.on_fix, t, fix))
    return timed(calls)


def usbl_cost(path: str, meta: dict) -> float:
    core = make_core(UsblServiceConfig.model_validate(json.loads(meta["config/usv_usbl"]["json"])))
    calls = []
    for r in iter_records(path, {"usv/sensors/gnss", "usv/sensors/ahrs", "usv/sensors/usbl"}):
        m, t = r.decode(), r.log_time_ns
        if r.key == "usv/sensors/gnss" and m.valid:
            calls.append(partial(core.add_gnss, sample_time(m), geometry.vec(m.position_map)))
        elif r.key == "usv/sensors/ahrs":
            calls.append(partial(core.add_ahrs, sample_time(m), geometry.quat(m.orientation)))
        elif r.key == "usv/sensors/usbl" and m.valid:
            meas = Measurement(m.ping_id, sample_time(m), m.slant_range_m, m.horizontal_angle_rad,
                               m.vertical_angle_rad, released_ns=m.header.stamp_ns)  # fmt: skip
            calls.append(partial(core.add_measurement, meas))
        calls.append(partial(core.poll, t))
    return timed(calls)


def costs(path: str) -> dict[str, float]:
    meta = read_metadata(path)
    geo = geo_frame(ScenarioMeta.model_validate(tomllib.loads(meta["scenario"]["toml"])["scenario"]))
    return {  # by node id, as in a run's cpu.json
        "recorder": recorder_cost(path),
        "uuv_autopilot": autopilot_cost(path, meta, geo),
        "usv_follower": follower_cost(path, meta),
        "usv_usbl": usbl_cost(path, meta),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mcap")
    args = ap.parse_args()
    for name, s in costs(args.mcap).items():
        print(f"  {name:14s} core {s:6.2f} CPU s")


if __name__ == "__main__":
    main()
