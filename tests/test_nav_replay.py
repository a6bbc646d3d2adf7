"""Replay: a recording's sensor streams through real uuv_nav processes over the bus reproduce the estimates."""

from __future__ import annotations

import os
import re
import signal
import threading
import time

import pytest

from coopnav.acoustic import usbl_fix
from coopnav.recording import RecordingWriter, iter_records
from coopnav.schemas import msgs
from services.uuv_nav import synthetic
from services.uuv_nav.config import NavConfig
from services.uuv_nav.core import NavCore

SCENARIO = """[scenario]
name = "nav-replay-test"
seed = 3
duration_s = 130
sensor_profile = "high-cost"
[nodes.uuv_nav-coop.config]
method = "coop"
[nodes.uuv_nav-ins.config]
method = "ins"
"""


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A run's recording: clock, UUV sensors, USBL fixes on uuv/link/rx, ground truth, scenario metadata."""
    s = synthetic.generate(duration_s=130.0, seed=3, sensor_profile="high-cost", leg_s=60, turn_s=30,
                           mbes_beams=64, terrain_size_m=400.0)
    events = [(m.header.sample_ns, 1, k, m) for k, m in s.messages]
    for t in range(0, 131_000_000_000, 20_000_000):
        c = msgs.Clock(sim_time_ns=t)
        c.header.stamp_ns = t
        events.append((t, 0, "sim/clock", c))
    for i, f in enumerate(s.fixes):
        t = f.sample_ns + 150_000_000
        p = msgs.AcousticPacket(seq=i, source="usv", kind=usbl_fix.KIND, payload=usbl_fix.encode(f), tx_ns=f.sample_ns)
        p.header.stamp_ns = t
        events.append((t, 2, "uuv/link/rx", p))
    for i in range(0, len(s.t_ns), 10):
        g = msgs.GroundTruth(vehicle="uuv")
        g.header.stamp_ns = int(s.t_ns[i])
        g.pose.position.x, g.pose.position.y, g.pose.position.z = (float(v) for v in s.p[i])
        events.append((int(s.t_ns[i]), 3, "sim/truth/uuv", g))
    events.sort(key=lambda e: (e[0], e[1]))
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    with open(path, "wb") as f:
        w = RecordingWriter(f)
        w.metadata("scenario", {"name": "nav-replay-test", "toml": SCENARIO})
        for t, _, key, m in events:
            m.header.stamp_ns = m.header.stamp_ns or t
            w.write_msg(key, m, t)
        w.finish()
    return str(path)


def in_process(recording: str, method: str):
    """The same records through NavCore directly, with now = the latest sim/clock (what the node does)."""
    core = NavCore(NavConfig.model_validate({"sensor_profile": "high-cost", "method": method, "ordered_inputs": "all"}))
    kinds = {"uuv/sensors/ahrs": "ahrs", "uuv/sensors/dvl": "dvl", "uuv/sensors/depth": "depth",
             "uuv/sensors/gnss": "gnss", "uuv/sensors/mbes": "mbes", "uuv/link/rx": "link"}
    now, out = 0, []
    for r in iter_records(recording):
        if r.key == "sim/clock":
            now = max(now, r.decode().sim_time_ns)
        elif r.key in kinds:
            out += core.handle(kinds[r.key], r.decode(), now)
    return out


def final_keyframes(records):
    """Keyframes of the last trajectory published (by publisher sequence number: log times can tie)."""
    last = max(records, key=lambda m: m.header.seq) if records[0].header.seq else records[-1]
    return [(kf.index, kf.stamp_ns, kf.pose.position.x, kf.pose.position.y, kf.pose.position.z)
            for kf in last.keyframes]


def test_a_replay_publishes_only_the_inputs_its_methods_take():
    from coopnav.replay import replayed_inputs

    channels = {k: "t" for k in ("sim/clock", "uuv/sensors/ahrs", "uuv/sensors/mbes", "uuv/link/rx",
                                 "uuv/link/horizon", "uuv/sensors/unknown")}
    assert set(replayed_inputs(channels, ["ins"])) == {"sim/clock", "uuv/sensors/ahrs", "uuv/sensors/mbes"}
    assert set(replayed_inputs(channels, ["terrain", "coop"])) == set(channels) - {"uuv/sensors/unknown"}


@pytest.mark.system
def test_replay_reproduces_the_estimates(recording, tmp_path):
    from coopnav.replay import replay

    out1, out2 = str(tmp_path / "a.mcap"), str(tmp_path / "b.mcap")
    s1 = replay(recording, out1, ["ins", "coop"])
    replay(recording, out2, ["coop"])
    assert s1["inputs"] > 5000 and s1["outputs"] > 2000

    def load(path, key):
        return [r.decode() for r in iter_records(path, {key})]

    coop1, coop2 = load(out1, "uuv/nav/coop/keyframes"), load(out2, "uuv/nav/coop/keyframes")
    ins1 = load(out1, "uuv/nav/ins/keyframes")
    direct = [m for k, m in in_process(recording, "coop") if k.endswith("/keyframes")]
    assert len(coop1) == len(coop2) == len(direct)  # no estimate lost on the bus
    assert len(final_keyframes(coop1)) == 3 and coop1[-1].usbl_factors > 100
    # Replaying twice, and the core fed directly, give identical estimates: inputs are merged in sample-time
    # order (services/uuv_nav/merge.py), so the bus's arrival order across keys does not matter.
    assert final_keyframes(coop1) == final_keyframes(coop2) == final_keyframes(direct)
    assert final_keyframes(ins1) != final_keyframes(coop1)
    poses1, poses2 = load(out1, "uuv/nav/coop/pose"), load(out2, "uuv/nav/coop/pose")
    assert len(poses1) == len(poses2) > 20 * 120
    p1, p2 = (max(p, key=lambda m: m.header.seq).pose.position for p in (poses1, poses2))
    assert (p1.x, p1.y, p1.z) == (p2.x, p2.y, p2.z)
    # Ground truth is copied file-to-file so the replay can be analysed on its own.
    assert len(load(out1, "sim/truth/uuv")) > 1000


def test_replay_refuses_a_file_that_is_not_a_finished_recording_with_one_line(recording, tmp_path):
    import subprocess
    import sys

    from tests.conftest import ROOT

    def replay_cli(path):
        return subprocess.run([sys.executable, "-m", "coopnav.cli", "replay", str(path), "--method", "ins"],
                              capture_output=True, text=True, timeout=120, cwd=ROOT)

    not_mcap = tmp_path / "notes.mcap"
    not_mcap.write_text("not a recording")
    r = replay_cli(not_mcap)
    assert r.returncode == 2 and r.stderr.strip() == f"error: {not_mcap}: not an MCAP file (bad magic)"
    cut = tmp_path / "cut.mcap"  # what a killed writer leaves: no footer
    with open(recording, "rb") as f:
        cut.write_bytes(f.read(200_000))
    r = replay_cli(cut)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "unfinished recording" in r.stderr and f"coopnav mcap recover {cut}" in r.stderr
    assert not cut.with_suffix(".replay.mcap").exists()


def nav_pids(router: str) -> list[int]:
    """uuv_nav processes started on this router (their command lines name it)."""
    pids = []
    for d in os.listdir("/proc"):
        try:
            argv = open(f"/proc/{d}/cmdline", "rb").read().split(b"\0")
        except (OSError, ValueError):
            continue
        if b"services.uuv_nav" in argv and router.encode() in argv:
            pids.append(int(d))
    return pids


@pytest.mark.system
@pytest.mark.parametrize("fault", ["hangs", "dies"])
def test_a_replay_whose_nav_process_hangs_or_dies_fails_naming_it_and_keeps_the_logs(recording, tmp_path, router,
                                                                                    fault):
    from coopnav.replay import replay

    out = tmp_path / "r.mcap"
    faulted_at = []

    def progress(sim_ns):  # the replay's own thread, between two inputs: once it is under way
        if not faulted_at and sim_ns > 20e9:
            (pid,) = nav_pids(router)
            os.kill(pid, signal.SIGSTOP if fault == "hangs" else signal.SIGKILL)
            faulted_at.append(sim_ns)

    result = {}

    def run():
        try:
            result["summary"] = replay(recording, str(out), ["ins"], router_endpoint=router, progress=progress,
                                       stall_timeout_s=3.0)
        except RuntimeError as e:
            result["error"] = str(e)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(120)
    for pid in nav_pids(router):  # only if the replay failed to clean up
        os.kill(pid, signal.SIGKILL)
    assert not t.is_alive(), "the replay hung"
    assert faulted_at and "summary" not in result
    err = result["error"]
    if fault == "hangs":  # stopped, its session's lease expires: the gate would stop waiting for it
        assert "uuv_nav-ins left the bus (no liveliness)" in err, err
    else:
        assert "uuv_nav-ins exited (code -9)" in err, err
    logs = tmp_path / "r.logs"
    assert f"(logs in {logs})" in err and (logs / "uuv_nav-ins.log").stat().st_size > 0
    # What was estimated before the fault is a finished recording.
    assert any(True for _ in iter_records(str(out), {"uuv/nav/ins/pose"}))


def test_the_replay_watchdog_fails_a_replay_that_stands_still_naming_whom_it_waits_for(tmp_path):
    from coopnav.replay import _Watchdog

    class Proc:  # a live process that never exits by itself
        returncode = None

        def __init__(self):
            self.signals = []

        def poll(self):
            return self.returncode

        def send_signal(self, sig):
            self.signals.append(sig)
            self.returncode = -sig

        def kill(self):
            self.returncode = -9

    class Gate:  # the ins navigation reported 12.5 s and then nothing more
        last_waited_for = "uuv_nav-ins"

        def processed(self):
            return {"uuv_nav-ins": 12_500_000_000}

        def is_alive(self, node):
            return True

    procs, stop = {"router": Proc(), "uuv_nav-ins": Proc()}, threading.Event()
    with _Watchdog(1.0, procs, Gate(), stop, tmp_path) as dog:
        dog.inputs, dog.sim_ns = 100, 13_000_000_000
        assert stop.wait(10.0)
    assert re.fullmatch(r"the replay has not advanced past 13\.00 s of sim time for [12] s of wall time; it waits for "
                        rf"uuv_nav-ins, which has processed 12\.50 s \(logs in {re.escape(str(tmp_path))}\)", dog.failure)
    assert all(p.signals == [signal.SIGTERM] for p in procs.values())  # stopped, so a hung one dumps its stacks

    procs, stop = {"uuv_nav-ins": Proc()}, threading.Event()
    with _Watchdog(1.0, procs, Gate(), stop, tmp_path) as dog:  # progress keeps it quiet
        for i in range(15):
            dog.inputs = i
            time.sleep(0.2)
    assert dog.failure is None and not stop.is_set()


def test_a_recording_from_before_water_track_is_replayed_with_the_filter_it_ran(tmp_path):
    from coopnav.replay import _layout_of

    def recording_with(version: int | None) -> str:
        path = tmp_path / f"v{version}.mcap"
        with open(path, "wb") as f:
            w = RecordingWriter(f)
            if version is not None:
                m = msgs.DvlSample(bottom_lock=True)
                m.header.version = version
                w.write_msg("uuv/sensors/dvl", m, 1)
            w.finish()
        return str(path)

    assert _layout_of(recording_with(1)) == ["ekf.water_track=false"]  # DvlSample v1: no current states
    assert _layout_of(recording_with(2)) == [] and _layout_of(recording_with(None)) == []
