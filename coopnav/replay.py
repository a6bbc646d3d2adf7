"""Replay a recording's UUV sensor streams through uuv_nav processes and record the new estimates.

`replay(mcap_path, out_path, methods, router_endpoint)`:
  1. starts a router (unless an endpoint is given) and one `services.uuv_nav` process per
     method, configured from the recording's own scenario (metadata "scenario");
  2. publishes the recorded uuv/sensors/**, uuv/link/rx, uuv/link/horizon and sim/clock samples over the bus in
     recorded sim-time order, lock-stepped: before each sample at time t it waits (LockstepGate)
     until every nav process has processed t - max_lag, and at the end until they are done;
  3. records everything the nav processes publish on uuv/nav/** with an in-process
     RecordingWriter, plus the recording's ground truth (sim/truth/**, copied file to file, never
     over the bus) so the output can be analysed on its own.
The navigation is a real process on the bus exactly as in a live run, on recorded sim time.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import zenoh
from mcap.reader import make_reader

from coopnav import ROOT, bus, schemas, topics
from coopnav.lockstep import LockstepGate
from coopnav.recording import RecordingWriter, iter_records, read_metadata

INPUT_PREFIXES = ("uuv/sensors/", "uuv/link/rx", "uuv/link/horizon", "sim/clock")
COPY_PREFIXES = ("sim/truth/",)
METHODS = ("ins", "terrain", "coop")


def _spawn(argv: list[str], log_path: Path, endpoint: str) -> subprocess.Popen:
    env = dict(os.environ, COOPNAV_ROUTER=endpoint, PYTHONUNBUFFERED="1")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH", "")]))
    with open(log_path, "ab") as logf:
        return subprocess.Popen(argv, stdout=logf, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                                start_new_session=True)


def _stop(proc: subprocess.Popen, grace_s: float = 5.0) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def replayed_inputs(channels: dict[str, str], methods: list[str]) -> dict[str, str]:
    """The recorded input channels ({key: type}) some replayed method subscribes to, and the clock:
    a key nobody takes would never see a subscriber (only coop takes the link's keys)."""
    from services.uuv_nav.messages import inputs_for  # the service's own table of inputs per method

    used = set().union(*(inputs_for(m) for m in methods)) | {"sim/clock"}
    return {k: t for k, t in channels.items() if k in used}


def _channels(path: str, prefixes: tuple[str, ...]) -> dict[str, str]:
    """{key: type} of the recording's channels whose key starts with one of prefixes."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None:
        return {}
    return {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values() if c.topic.startswith(prefixes)}


class _Sink:
    """uuv/nav/** -> MCAP, log time = the message's sim stamp (thread-safe)."""

    def __init__(self, writer: RecordingWriter):
        self.writer = writer
        self.lock = threading.Lock()
        self.last_ns = 0
        self.count = 0

    def __call__(self, sample) -> None:
        key = str(sample.key_expr)
        type_name = bus.type_from_encoding(sample.encoding)
        payload = sample.payload.to_bytes()
        t = self.last_ns
        if type_name.startswith("coopnav."):
            try:
                t = int(schemas.decode(type_name, payload).header.stamp_ns) or t
            except Exception:
                return
        with self.lock:
            self.last_ns = max(self.last_ns, t)
            self.writer.write(key, type_name, payload, t)
            self.count += 1


def replay(mcap_path: str, out_path: str, methods=METHODS, router_endpoint: str | None = None,
           overrides: list[str] = (), max_lag_s: float = 1.0, ready_timeout_s: float = 60.0, log_dir: str | None = None,
           progress=None, settle_s: float = 1.0) -> dict:
    """Returns a summary {"inputs": n, "outputs": n, "wall_s": s}.

    max_lag_s must exceed the nodes' status period (0.25 s of processed time, coopnav.node): below
    it every wait lasts until a node's wall-clock status fallback (0.1 s made a 130 s replay take
    75 s instead of 6 s). It does not change the estimates (ordered_inputs = "all")."""
    methods = list(methods)
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ValueError(f"unknown method(s) {bad}; choose from {METHODS}")
    meta = read_metadata(mcap_path)  # raises NotMcap first for a file that is not a finished recording
    tmp = tempfile.TemporaryDirectory(prefix="coopnav-replay-")
    logs = Path(log_dir or tmp.name)
    logs.mkdir(parents=True, exist_ok=True)
    scenario_file = Path(tmp.name) / "scenario.toml"
    scenario_file.write_text(meta.get("scenario", {}).get("toml", "[scenario]\nname = \"replay\"\n"))
    procs: list[subprocess.Popen] = []
    t_wall = time.perf_counter()
    endpoint = router_endpoint
    try:
        if endpoint is None:
            endpoint = f"tcp/127.0.0.1:{bus.free_port()}"
            procs.append(_spawn([sys.executable, "-m", "services.router", "--listen", endpoint], logs / "router.log", endpoint))
        nav_ids = [topics.node_id("uuv_nav", m) for m in methods]
        with open(out_path, "wb") as f, bus.open_session(endpoint) as session:
            writer = RecordingWriter(f)
            for name, data in meta.items():
                writer.metadata(name, data)
            writer.metadata("replay", {"source": str(mcap_path), "methods": ",".join(methods)})
            sink = _Sink(writer)
            sub = session.declare_subscriber("uuv/nav/**", bus.direct(sink))
            gate = LockstepGate(session, "replay", max_lag_s=max_lag_s, expected=nav_ids)
            for m, nid in zip(methods, nav_ids, strict=True):
                argv = [sys.executable, "-m", "services.uuv_nav", "--scenario", str(scenario_file), "--instance", m,
                        "--set", f"method={m}", "--router", endpoint]
                for o in ["ordered_inputs=all", *overrides]:  # bit-exact, independent of bus arrival order
                    argv += ["--set", o]
                procs.append(_spawn(argv, logs / f"{nid}.log", endpoint))
            deadline = time.monotonic() + ready_timeout_s
            while not set(nav_ids) <= gate.alive():
                if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
                    raise RuntimeError(f"uuv_nav processes did not come up (logs in {logs})")
                time.sleep(0.05)
            # Declare every input publisher up front and wait until each sees the nav subscribers:
            # samples put before the route exists would be dropped and change the estimates.
            input_keys = replayed_inputs(_channels(mcap_path, INPUT_PREFIXES), methods)
            clock_type = "coopnav.v1.Clock"
            has_clock = "sim/clock" in input_keys
            input_keys.setdefault("sim/clock", clock_type)
            publishers = {
                k: session.declare_publisher(k, encoding=bus.encoding_for(t), congestion_control=zenoh.CongestionControl.BLOCK,
                                             reliability=zenoh.Reliability.RELIABLE)
                for k, t in input_keys.items()
            }
            while not all(p.matching_status.matching for p in publishers.values()):
                if time.monotonic() > deadline:
                    raise RuntimeError("uuv_nav processes do not subscribe to the recorded streams")
                time.sleep(0.05)
            time.sleep(settle_s)
            stop = threading.Event()
            n_in, last_t, last_clock = 0, 0, -1
            for rec in iter_records(mcap_path):
                if rec.key.startswith(COPY_PREFIXES):
                    with sink.lock:
                        writer.write(rec.key, rec.type_name, rec.data, rec.log_time_ns)
                    continue
                if rec.key not in input_keys:  # not an input, or none of the replayed methods takes it
                    continue
                if not has_clock and rec.log_time_ns > last_clock:
                    # A recording without sim/clock (e.g. written by a tool): give each sample time a tick.
                    cp = publishers["sim/clock"]
                    tick = schemas.msgs.Clock(sim_time_ns=rec.log_time_ns)
                    tick.header.stamp_ns = rec.log_time_ns
                    gate.wait(rec.log_time_ns, stop)
                    cp.put(tick.SerializeToString())
                    last_clock = rec.log_time_ns
                pub = publishers[rec.key]
                gate.wait(rec.log_time_ns, stop)
                pub.put(rec.data)
                n_in += 1
                last_t = max(last_t, rec.log_time_ns)
                if progress and n_in % 2000 == 0:
                    progress(last_t)
            # Push the clock past the last sample so every node reports it has processed everything.
            clock_pub = publishers["sim/clock"]
            final = last_t + 200_000_000
            c = schemas.msgs.Clock(sim_time_ns=final)
            c.header.stamp_ns = final
            clock_pub.put(c.SerializeToString())
            gate.max_lag_ns = 0
            gate.wait(final, stop)
            # The last outputs travel just ahead of the status that released the gate: wait for quiet.
            quiet_until = time.monotonic() + 10.0
            seen = -1
            while time.monotonic() < quiet_until and sink.count != seen:
                seen = sink.count
                time.sleep(0.5)
            sub.undeclare()
            gate.close()
            with sink.lock:
                writer.finish()
            outputs = sink.count
    finally:
        for p in reversed(procs):
            _stop(p)
        tmp.cleanup()
    return {"inputs": n_in, "outputs": outputs, "wall_s": time.perf_counter() - t_wall}
