"""coopnav/recording_reader.py reads a recording in mcap's own log-time order: the same messages, the same order
(ties too) as mcap's iter_messages(log_time_order=True), over chunks whose times overlap."""

import io

import numpy as np
import pytest
from mcap.reader import make_reader

from coopnav.recording import RecordingWriter
from coopnav.recording_reader import ordered_messages

TOPICS = ("sim/clock", "uuv/sensors/ahrs", "uuv/nav/ins/pose", "link/transmissions")
TYPES = ("coopnav.v1.Clock", "coopnav.v1.AhrsSample", "coopnav.v1.NavPose", "coopnav.v1.LinkTransmission")


def recording(compression: str, n: int = 3000, seed: int = 3) -> bytes:
    """Messages in arrival order whose log times run up to 2 s behind (as a lock-step system's do), many on the
    same nanosecond, in small chunks (so that chunks overlap in time)."""
    rng = np.random.default_rng(seed)
    buf = io.BytesIO()
    w = RecordingWriter(buf, chunk_size=4096, compression=compression)
    for k in range(n):
        topic = int(rng.integers(len(TOPICS)))
        t = max(0, k * 10_000_000 - int(rng.integers(0, 200)) * 10_000_000)  # 0.01 s grid: ties
        w.write(TOPICS[topic], TYPES[topic], rng.bytes(int(rng.integers(0, 300))), t)
    w.metadata("scenario", {"name": "x", "toml": ""})
    w.finish()
    return buf.getvalue()


def mcaps_order(data: bytes, topics=None) -> list[tuple]:
    reader = make_reader(io.BytesIO(data))
    return [(c.topic, s.name if s else "", m.log_time, m.data)
            for s, c, m in reader.iter_messages(topics=topics, log_time_order=True)]  # fmt: skip


@pytest.mark.parametrize("compression", ["zstd", "none"])
def test_the_same_messages_in_the_same_order_as_mcaps_reader(compression):
    data = recording(compression)
    ours = list(ordered_messages(io.BytesIO(data)))
    theirs = mcaps_order(data)
    assert len(ours) == 3000 and ours == theirs
    times = [t for _, _, t, _ in ours]
    assert times == sorted(times) and len(set(times)) < 0.8 * len(times)  # in order, with many ties
    assert len(make_reader(io.BytesIO(data)).get_summary().chunk_indexes) > 20  # the merge had work to do
    picked = list(ordered_messages(io.BytesIO(data), ["uuv/sensors/ahrs", "link/transmissions"]))
    assert picked == mcaps_order(data, ["uuv/sensors/ahrs", "link/transmissions"]) and 0 < len(picked) < 3000
    assert list(ordered_messages(io.BytesIO(data), ["no/such/topic"])) == []


def test_a_file_without_a_summary_is_refused():
    data = recording("zstd", n=50)
    cut = data[: len(data) // 2]  # a writer killed mid-run: no summary, no chunk index
    with pytest.raises(ValueError):
        list(ordered_messages(io.BytesIO(cut)))


def test_the_analysis_reads_only_its_topics_and_counts_every_message(tmp_path):
    from coopnav.analysis.reader import load_run
    from coopnav.schemas import msgs

    path = tmp_path / "run.mcap"
    with open(path, "wb") as f:
        w = RecordingWriter(f, chunk_size=4096)
        for k in range(200):
            t = k * 100_000_000
            clock = msgs.Clock(sim_time_ns=t)
            clock.header.stamp_ns = t
            w.write_msg("sim/clock", clock)  # not a topic of the report: skipped, counted
            if k % 10 == 0:
                event = msgs.SupervisorEvent(node="sim", event="restart" if k == 50 else "start")
                event.header.stamp_ns = t
                w.write_msg("sys/events", event)
        w.finish()
    run = load_run(path)
    assert run.indexed and run.messages == 220 and run.topics == {"sim/clock": 200, "sys/events": 20}
    assert [(e.node, e.event, e.header.stamp_ns) for e in run.supervision] == [("sim", "restart", 5_000_000_000)]
