"""Recorder: self-describing MCAP, crash safety (SIGKILL + recover), header stamps."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

from mcap.reader import make_reader

from coopnav import bus, mcaptools
from coopnav.config import Scenario, StrictModel
from coopnav.node import Node, ServiceSpec
from coopnav.recording import iter_records
from coopnav.schemas import header_stamp_ns, msgs
from tests.conftest import ROOT, spawn, stop, wait_alive

CLOCK = ServiceSpec("sim", "sim", StrictModel, clock_source=True)


def publish_run(endpoint: str, n_steps: int) -> None:
    with bus.open_session(endpoint) as s:
        sim = Node(CLOCK, s, StrictModel(), Scenario())
        for k in range(1, n_steps + 1):
            sim.set_time(k * 20_000_000)
            sim.publish("uuv/sensors/depth", msgs.DepthSample(depth_m=float(k)))
            sim.publish("sim/clock", msgs.Clock(sim_time_ns=k * 20_000_000))
            if k % 100 == 0:
                time.sleep(0.01)


def publish_and_wait(endpoint: str, n_steps: int, node: str = "recorder", timeout: float = 20) -> None:
    """Publish n_steps of clock + depth, then wait until `node` reports it processed them."""
    seen = {"t": 0}

    def on(sample):
        st = msgs.NodeStatus.FromString(sample.payload.to_bytes())
        seen["t"] = max(seen["t"], st.processed_ns)

    with bus.open_session(endpoint) as s:
        sub = s.declare_subscriber(f"sys/status/{node}", on)
        time.sleep(0.2)
        publish_run(endpoint, n_steps)
        deadline = time.monotonic() + timeout
        while seen["t"] < n_steps * 20_000_000 and time.monotonic() < deadline:
            time.sleep(0.02)
        sub.undeclare()
    assert seen["t"] >= n_steps * 20_000_000


def test_sigkill_then_restart_then_recover_keeps_everything_before_the_last_flush(router, tmp_path):
    path = tmp_path / "run.mcap"
    rec = spawn(["-m", "services.recorder", "--scenario", "", "--set", f"path={path}", "--set", "flush_every=50"], router,
                tmp_path / "rec.log")
    assert "recorder" in wait_alive(router, {"recorder"})
    publish_and_wait(router, 1000)
    rec.send_signal(signal.SIGKILL)
    rec.wait()
    assert not mcaptools.info(path).complete  # no footer
    with open(path, "rb") as f:
        try:
            list(make_reader(f).iter_messages())
            seeking_reader_failed = False
        except Exception:
            seeking_reader_failed = True
    assert seeking_reader_failed
    # Restarted (as the launcher's restart policy does) on the same path: the unfinished file is kept.
    rec = spawn(["-m", "services.recorder", "--scenario", "", "--set", f"path={path}"], router, tmp_path / "rec2.log")
    wait_alive(router, {"recorder"})
    code, _ = stop(rec)
    kept = tmp_path / "run.mcap.1.partial"
    assert code == 0 and kept.exists() and mcaptools.finished(path) and not mcaptools.finished(kept)
    assert "kept as run.mcap.1.partial" in (tmp_path / "rec2.log").read_text()
    out = tmp_path / "recovered.mcap"
    r = subprocess.run([sys.executable, "-m", "coopnav.cli", "mcap", "recover", str(kept), "--out", str(out)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    depths = [rec.decode().depth_m for rec in iter_records(str(out), {"uuv/sensors/depth"})]
    # A contiguous prefix, missing at most what arrived after the last flush (<= flush_every).
    assert depths == [float(k) for k in range(1, len(depths) + 1)]
    assert len(depths) >= 1000 - 50


def test_sigterm_finishes_an_indexed_file_with_sim_log_times(router, tmp_path):
    path = tmp_path / "run.mcap"
    rec = spawn(["-m", "services.recorder", "--scenario", "", "--set", f"path={path}"], router)
    wait_alive(router, {"recorder"})
    publish_and_wait(router, 200)
    code, took = stop(rec)
    assert code == 0 and took < 2.0
    info = mcaptools.info(path)
    assert info.complete and info.channels["uuv/sensors/depth"] == ("coopnav.v1.DepthSample", 200)
    with open(path, "rb") as f:  # self-describing: a plain MCAP reader decodes it with the embedded schema
        from mcap_protobuf.decoder import DecoderFactory

        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = [(m.log_time, p.depth_m) for _, _, m, p in reader.iter_decoded_messages(topics=["uuv/sensors/depth"])]
    assert decoded[:3] == [(20_000_000, 1.0), (40_000_000, 2.0), (60_000_000, 3.0)]


def test_header_stamp_parser_matches_protobuf():
    for stamp in (1, 300, 2**40 + 7):
        m = msgs.NavPose(method="coop")
        m.header.stamp_ns = stamp
        m.header.frame_id = "map"
        m.pose.position.x = 1.0
        assert header_stamp_ns(m.SerializeToString()) == stamp
    assert header_stamp_ns(b"") is None
    assert header_stamp_ns(b"\x0a\x05\x08") is None  # truncated


def test_an_unfinished_recording_is_set_aside_under_the_first_free_name_and_a_finished_one_is_not(tmp_path):
    from coopnav.recording import RecordingWriter

    path = tmp_path / "run.mcap"
    assert mcaptools.set_aside_unfinished(path) is None  # nothing there
    path.write_bytes(b"")
    assert mcaptools.set_aside_unfinished(path) is None and path.exists()  # empty: nothing to keep
    with open(path, "wb") as f:
        w = RecordingWriter(f)
        w.write_msg("uuv/sensors/depth", msgs.DepthSample(depth_m=1.0), 1)
        w.finish()
    assert mcaptools.finished(path) and mcaptools.set_aside_unfinished(path) is None  # an earlier, finished run
    whole = path.read_bytes()
    for k in (1, 2):
        path.write_bytes(whole[: len(whole) // 2])  # cut mid-file, as a killed recorder leaves it
        assert not mcaptools.finished(path)
        assert mcaptools.set_aside_unfinished(path) == tmp_path / f"run.mcap.{k}.partial"
        assert not path.exists()
    assert (tmp_path / "run.mcap.1.partial").read_bytes() == whole[: len(whole) // 2]
