"""The live view of a whole run: `coopnav up --foxglove PORT` of the short mission at 6x real time, and a client
reading the bridge as Foxglove does (foxglove.sdk.v1): the simulator's 3D scene and transforms, the vehicles'
sensors and the navigation's poses are advertised with their schemas and arrive stamped in sim time, and the
viewer's clock runs on sim time, not wall time; a viewer that connects later still gets the seafloor's scene
(published once, at the start: latched), and each estimate's error against truth comes on a channel of its own."""

from __future__ import annotations

import asyncio
import subprocess
import sys
import threading

import pytest

from coopnav import schemas
from tests.conftest import ROOT
from tests.test_gateway import free_port
from tests.test_mission_end_e2e import short_mission_scenario

sys.path.insert(0, str(ROOT / "tools"))
from foxglove_watch import Watched, summary, watch  # noqa: E402 - tools/foxglove_watch.py


@pytest.mark.system
def test_a_run_is_watched_live_with_its_schemas_in_sim_time(tmp_path):
    port, stop = free_port(), threading.Event()
    seen, late = Watched(), Watched()
    watcher = threading.Thread(target=lambda: asyncio.run(watch(port, stop, seen)), daemon=True)
    watcher.start()

    def watch_late() -> None:
        while not stop.is_set() and not (seen.times and seen.times[-1][1] > 12e9):
            stop.wait(0.1)
        asyncio.run(watch(port, stop, late))

    late_watcher = threading.Thread(target=watch_late, daemon=True)
    late_watcher.start()
    try:
        r = subprocess.run(
            [sys.executable, "-m", "coopnav.cli", "up", "--scenario", str(short_mission_scenario(tmp_path)),
             "--out", str(tmp_path / "run"), "--port", str(free_port()), "--quiet", "--no-analyze",
             "--foxglove", str(port), "--set", 'scenario.speed="6"', "--set", "scenario.duration_s=30"],
            capture_output=True, text=True, timeout=300, cwd=ROOT,
        )  # fmt: skip
    finally:
        stop.set()
        watcher.join(timeout=10)
        late_watcher.join(timeout=10)
    assert r.returncode == 0, r.stderr[-3000:]
    topics = {c["topic"]: c for c in seen.channels.values()}
    for key, type_name in [("sim/viz/scene", "foxglove.SceneUpdate"), ("sim/viz/tf", "foxglove.FrameTransforms"),
                           ("uuv/sensors/dvl", "coopnav.v1.DvlSample"), ("uuv/nav/ins/viz/pose", "foxglove.PoseInFrame"),
                           ("sim/clock", "coopnav.v1.Clock")]:  # fmt: skip
        assert topics[key]["schemaName"] == type_name and topics[key]["encoding"] == "protobuf", sorted(topics)
    dvl = [(t, p) for k, t, p in seen.messages if k == "uuv/sensors/dvl"]
    assert len(dvl) > 50
    assert all(schemas.decode("coopnav.v1.DvlSample", p).header.stamp_ns == t for t, p in dvl)  # sim-time stamps
    (first_wall, first_sim), (last_wall, last_sim) = seen.times[0], seen.times[-1]
    assert last_sim > 25e9 and last_sim - first_sim > 3 * 1e9 * (last_wall - first_wall)  # ~6x: sim, not wall
    assert "uuv/sensors/dvl" in summary(seen)
    errors = [schemas.decode("coopnav.v1.NavError", p) for k, _, p in seen.messages if k == "live/uuv/nav/ins/error"]
    assert len(errors) > 100 and max(e.horizontal_m for e in errors) < 5.0  # the INS against truth, live
    assert topics["live/uuv/nav/ins/error"]["schemaName"] == "coopnav.v1.NavError"
    assert seen.parameters["uuv_autopilot.cruise_speed_mps"] > 0 and "sim.physics_hz" in seen.parameters  # configs
    assert late.times and late.times[0][1] > 12e9  # connected 12 s of sim time after the start
    fixes = {f.ping_id: f for f in (schemas.decode("coopnav.v1.UsblFix", p) for k, _, p in seen.messages
                                     if k == "usv/usbl/fix")}  # fmt: skip
    drawn = [schemas.decode("foxglove.SceneUpdate", p).entities[0] for k, _, p in seen.messages if k == "usv/usbl/viz/fix"]
    assert len(drawn) > 10 and topics["usv/usbl/viz/fix"]["schemaName"] == "foxglove.SceneUpdate"
    for e in drawn:  # each fix drawn where it is, with its ray from the transceiver
        fix = fixes[int({kv.key: kv.value for kv in e.metadata}["ping_id"])]
        at = e.spheres[0].pose.position
        assert (at.x, at.y, at.z) == (fix.position.x, fix.position.y, fix.position.z)
        assert (e.lines[0].points[0].x, e.lines[0].points[0].y) == (fix.usv_position.x, fix.usv_position.y)
    fates = {(t.direction, t.seq, t.fate): t for t in (schemas.decode("coopnav.v1.LinkTransmission", p)
                                                       for k, _, p in seen.messages if k == "link/transmissions")}
    lines = [e for k, _, p in seen.messages if k == "link/viz" for e in schemas.decode("foxglove.SceneUpdate", p).entities]
    assert len(lines) > 10
    for e in lines:  # each transmission drawn between the modems, as long as its slant range (within the levers)
        direction, seq, fate = e.id.split("/")
        t = fates[(direction, int(seq), fate)]
        a, b = e.lines[0].points
        assert abs(((a.x - b.x) ** 2 + (a.y - b.y) ** 2 + (a.z - b.z) ** 2) ** 0.5 - t.range_m) < 5.0
    scene = [p for k, _, p in late.messages if k == "sim/viz/scene"]
    assert scene and scene[0] == next(p for k, _, p in seen.messages if k == "sim/viz/scene")
