"""Multi-process: router + the real simulator process; this test is a lock-step consumer.

The simulator waits for the probe to be alive (wait_for), runs at speed max without
outrunning it, publishes every sensor stream at its rate, rejects and counts bad
commands, raises the command-timeout failsafe, ends at the duration with
SimStatus.finished once the probe has reported the end (not only come within the lock-step's lag of
it), then publishes nothing more; SIGTERM -> exit 0 within 2 s.
"""

import math
import queue
import signal
import subprocess
import sys
import time
from collections import Counter

import pytest

from coopnav import bus, schemas
from coopnav.schemas import msgs
from tests.conftest import put_msg as put

pytestmark = pytest.mark.system
DURATION_S = 6
END_REPORT_DELAY_S = 1.0  # wall seconds the probe holds back its report of the end




def test_sim_process_publishes_sensor_streams_in_lockstep_and_stops_on_sigterm(router, tmp_path):
    samples: queue.SimpleQueue = queue.SimpleQueue()
    with bus.open_session(router) as session:
        token = session.liveliness().declare_token("sys/alive/probe")
        sub = session.declare_subscriber(
            "**",
            lambda s: samples.put(
                (str(s.key_expr), bus.type_from_encoding(s.encoding), s.payload.to_bytes())
            ),
        )
        sim = subprocess.Popen(
            [sys.executable, "-m", "services.sim", "--router", router, "--scenario", "paper-low",
             "--set", f"duration_s={DURATION_S}", "--set", 'speed="max"', "--set", 'wait_for=["probe"]',
             "--set", "terrain.size_m=300", "--set", "terrain.origin_north_m=-150",
             "--set", "terrain.origin_east_m=-150", "--set", f'export_dir="{tmp_path}"'],
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            counts, events, clocks, statuses = Counter(), [], [], []
            truth_samples = 0
            sim_counters: dict = {}
            sent_bad = sent_good = False
            last_report = -(10**10)
            finished_wall = end_reported_wall = end_report_due = None
            deadline = time.monotonic() + 90
            while time.monotonic() < deadline:
                if finished_wall is not None and time.monotonic() - finished_wall > 1.0:
                    break
                if end_report_due is not None and time.monotonic() >= end_report_due and end_reported_wall is None:
                    put(session, "sys/status/probe", msgs.NodeStatus(node="probe", processed_ns=clocks[-1], lockstep=True), clocks[-1])
                    end_reported_wall = time.monotonic()
                try:
                    key, type_name, payload = samples.get(timeout=0.1)
                except queue.Empty:
                    continue
                counts[key] += 1
                msg = schemas.decode(type_name, payload) if type_name else None
                if key == "sim/clock":
                    t = msg.sim_time_ns
                    clocks.append(t)
                    if t == DURATION_S * 10**9:  # the end: reported late, as a background node that lags
                        end_report_due = time.monotonic() + END_REPORT_DELAY_S
                    elif t - last_report >= 100_000_000:  # report progress like a lock-step node
                        last_report = t
                        put(session, "sys/status/probe", msgs.NodeStatus(node="probe", processed_ns=t, lockstep=True), t)
                    if t >= 2 * 10**9 and not sent_bad:
                        sent_bad = True
                        for sp in ([math.nan, 0.0, 0.0], [0.2, 0.2], [0.1, 3.0, 0.0]):
                            put(session, "uuv/cmd/thrusters", msgs.ThrusterCommand(setpoints=sp), t)
                    if t >= 3 * 10**9 and not sent_good:
                        sent_good = True
                        put(session, "uuv/cmd/thrusters", msgs.ThrusterCommand(setpoints=[0.3, 0.3, 0.2]), t)
                elif key == "sim/truth/uuv":
                    truth_samples += len(msg.sample_ns)
                elif key == "uuv/failsafe":
                    events.append(msg)
                elif key == "sys/status/sim":
                    sim_counters = dict(msg.counters)
                elif key == "sim/status":
                    statuses.append(msg)
                    if msg.finished:
                        finished_wall = time.monotonic()
                        clocks_at_finish = len(clocks)
            assert finished_wall is not None, "simulator never finished"
            assert end_reported_wall is not None and finished_wall > end_reported_wall  # it waited for the probe
            assert len(clocks) == clocks_at_finish  # idle after the end: no more clock ticks
            assert clocks == sorted(clocks) and clocks[-1] == DURATION_S * 10**9
            # ground truth at physics rate, in one series per vehicle per clock period
            assert counts["sim/truth/uuv"] == counts["sim/truth/usv"] == 10 * DURATION_S
            assert truth_samples == 50 * DURATION_S
            assert counts["sim/clock"] == 10 * DURATION_S  # rates.clock_hz
            rates = {"uuv/sensors/ahrs": 20, "uuv/sensors/dvl": 5, "uuv/sensors/depth": 5, "uuv/sensors/gnss": 1,
                     "uuv/sensors/mbes": 5, "usv/sensors/gnss": 5, "usv/sensors/ahrs": 10}  # fmt: skip
            for key, hz in rates.items():
                assert counts[key] == hz * DURATION_S, key
            assert counts["usv/sensors/usbl"] >= DURATION_S - 1
            assert counts["sim/terrain"] == 1 and counts["sim/viz/scene"] == 1 and counts["sim/viz/tf"] > 0
            assert (tmp_path / "terrain.npz").exists()
            assert sim_counters.get("rejected_cmd:uuv") == 3
            reasons = [(e.active, e.reason) for e in events]
            assert (True, "command_timeout") in reasons and (False, "recovered") in reasons
            assert max(e.rejected_commands for e in events) == 3
            assert statuses[-1].steps == 50 * DURATION_S
        finally:
            t0 = time.monotonic()
            sim.send_signal(signal.SIGTERM)
            try:
                rc = sim.wait(timeout=5)
            except subprocess.TimeoutExpired:
                sim.kill()
                raise
            elapsed = time.monotonic() - t0
            sub.undeclare()
            token.undeclare()
        stderr = sim.stderr.read()
        assert rc == 0, stderr[-2000:]
        assert elapsed < 2.0
        assert "probe" in stderr  # the wait_for log names the node


def test_sim_paces_to_a_real_time_factor_and_rejects_a_corrupt_gebco_file(router, tmp_path):
    bad = tmp_path / "bad.nc"
    bad.write_bytes(b"\x89HDF not really" * 20)
    proc = subprocess.run(
        [sys.executable, "-m", "services.sim", "--router", router, "--set", 'terrain.source="gebco"',
         "--set", f'terrain.gebco_path="{bad}"'],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 2
    errors = [ln for ln in proc.stderr.splitlines() if "error" in ln.lower()]
    assert len(errors) == 1 and "not a readable NetCDF" in errors[0], proc.stderr[-1000:]

    statuses: queue.SimpleQueue = queue.SimpleQueue()
    with bus.open_session(router) as session:
        sub = session.declare_subscriber(
            "sim/status", lambda s: statuses.put(schemas.decode("coopnav.v1.SimStatus", s.payload.to_bytes()))
        )
        sim = subprocess.Popen(
            [sys.executable, "-m", "services.sim", "--router", router, "--set", "duration_s=3", "--set", "speed=10",
             "--set", "terrain.size_m=200", "--set", "terrain.origin_north_m=-100",
             "--set", "terrain.origin_east_m=-100"],
            stderr=subprocess.DEVNULL,
        )  # fmt: skip
        try:
            last = None
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not (last and last.finished):
                try:
                    last = statuses.get(timeout=0.5)
                except queue.Empty:
                    continue
            assert last is not None and last.finished
            assert last.real_time_factor == pytest.approx(10.0, rel=0.15)
            assert last.wall_time_s >= 0.29
        finally:
            sim.send_signal(signal.SIGTERM)
            assert sim.wait(timeout=5) == 0
            sub.undeclare()
