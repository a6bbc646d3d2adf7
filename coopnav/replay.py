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
A watchdog fails a replay that stands still (a nav process that died, hung or lost its route)
with one line naming the process, and keeps the logs beside the output.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import zenoh
from mcap.reader import make_reader

from coopnav import ROOT, bus, parent_watch, runstate, schemas, topics
from coopnav.lockstep import LockstepGate
from coopnav.recording import RecordingWriter, iter_records, read_metadata, recorded_config

INPUT_PREFIXES = ("uuv/sensors/", "uuv/link/rx", "uuv/link/horizon", "sim/clock")
COPY_PREFIXES = ("sim/truth/",)
METHODS = ("ins", "terrain", "coop")


def _layout_of(mcap_path) -> list[str]:
    """Overrides that give the filter the layout the recording's navigation had: a recording made before
    water track (DvlSample v1) ran a filter without the current states, whatever the default is now."""
    for rec in iter_records(mcap_path, {"uuv/sensors/dvl"}):
        return ["ekf.water_track=false"] if rec.decode().header.version == 1 else []  # 0: unset (not a recorded run)
    return []


def _spawn(argv: list[str], log_path: Path, endpoint: str) -> subprocess.Popen:
    env = parent_watch.child_environment(dict(os.environ, COOPNAV_ROUTER=endpoint, PYTHONUNBUFFERED="1"))
    env.pop(runstate.RUN_DIR_ENV, None)  # a replay keeps no state: it must not touch a live run's checkpoints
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


class _Watchdog:
    """Fails a replay that stands still: a nav process that exited, or no input or report of progress
    for stall_timeout_s of wall time (the gate would wait forever). It sets `stop`, so the gate's wait
    returns, and kills the processes, so a put blocked on their routes returns too."""

    def __init__(self, stall_timeout_s: float, procs: dict[str, subprocess.Popen], gate: LockstepGate,
                 stop: threading.Event, logs: Path):
        self.stall_timeout_s, self.procs, self.gate, self.stop, self.logs = stall_timeout_s, procs, gate, stop, logs
        self.inputs = 0  # the replay loop's count of samples put, and the sim time it is at
        self.sim_ns = 0
        self.failure: str | None = None
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, name="replay-watchdog", daemon=True)

    def __enter__(self) -> _Watchdog:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._done.set()
        self._thread.join()

    def _progress(self) -> tuple:
        return self.inputs, tuple(sorted(self.gate.processed().items()))

    def _run(self) -> None:
        seen, since = self._progress(), time.monotonic()
        while not self._done.wait(0.5):
            # A process that stops answering loses its zenoh session's lease and its liveliness token:
            # the gate then no longer waits for it, and the replay would end without its estimates.
            gone = sorted(n for n in self.procs if n != "router" and not self.gate.is_alive(n))
            # After that look: a process that died (its token goes with its socket) is named for its exit. Its
            # socket closes a moment before it can be reaped, so one gone but not yet reaped is looked at again.
            exited = self._exited(again_after_s=0.2 if gone else 0.0)
            now = self._progress()
            if now != seen:
                seen, since = now, time.monotonic()
            if exited:
                name, code = next(iter(exited.items()))
                self._fail(f"{name} exited (code {code}) at {self.sim_ns / 1e9:.2f} s of sim time")
            elif gone:
                self._fail(f"{gone[0]} left the bus (no liveliness) at {self.sim_ns / 1e9:.2f} s of sim time")
            elif time.monotonic() - since > self.stall_timeout_s:
                who = self.gate.last_waited_for or "none of the nav processes"
                at = self.gate.processed().get(who)
                done = f", which has processed {at / 1e9:.2f} s" if at is not None else ""
                self._fail(f"the replay has not advanced past {self.sim_ns / 1e9:.2f} s of sim time for "
                           f"{time.monotonic() - since:.0f} s of wall time; it waits for {who}{done}")  # fmt: skip
            if self.failure:
                return

    def _exited(self, again_after_s: float) -> dict[str, int]:
        exited = {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}
        if not exited and again_after_s:
            time.sleep(again_after_s)
            exited = {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}
        return exited

    def _fail(self, what: str) -> None:
        self.failure = f"{what} (logs in {self.logs})"
        self.stop.set()
        for p in self.procs.values():  # SIGTERM first: a hung service dumps its stacks into its log
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 6.0
        while time.monotonic() < deadline and any(p.poll() is None for p in self.procs.values()):
            time.sleep(0.1)
        for p in self.procs.values():
            if p.poll() is None:
                p.kill()


def replay(mcap_path: str, out_path: str, methods=METHODS, router_endpoint: str | None = None,
           overrides: list[str] = (), max_lag_s: float = 1.0, ready_timeout_s: float = 60.0, log_dir: str | None = None,
           progress=None, settle_s: float = 1.0, stall_timeout_s: float = 120.0) -> dict:
    """Returns a summary {"inputs": n, "outputs": n, "wall_s": s}. Raises RuntimeError, naming the
    process, when a nav process exits or the replay stands still for stall_timeout_s of wall time;
    the logs are then kept in log_dir (default: beside out_path, OUT.logs/).

    max_lag_s must exceed the nodes' status period (0.25 s of processed time, coopnav.node): below
    it every wait lasts until a node's wall-clock status fallback (0.1 s made a 130 s replay take
    75 s instead of 6 s). It does not change the estimates (ordered_inputs = "all")."""
    methods = list(methods)
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ValueError(f"unknown method(s) {bad}; choose from {METHODS}")
    meta = read_metadata(mcap_path)  # raises NotMcap first for a file that is not a finished recording
    tmp = tempfile.TemporaryDirectory(prefix="coopnav-replay-")
    logs = Path(log_dir) if log_dir else Path(tmp.name) / "logs"
    shown_logs = Path(log_dir) if log_dir else Path(out_path).with_suffix(".logs")  # kept there on failure
    logs.mkdir(parents=True, exist_ok=True)
    scenario_file = Path(tmp.name) / "scenario.toml"
    scenario_file.write_text(meta.get("scenario", {}).get("toml", "[scenario]\nname = \"replay\"\n"))
    procs: dict[str, subprocess.Popen] = {}
    finished = False
    t_wall = time.perf_counter()
    endpoint = router_endpoint
    try:
        if endpoint is None:
            endpoint = f"tcp/127.0.0.1:{bus.free_port()}"
            procs["router"] = _spawn([sys.executable, "-m", "services.router", "--listen", endpoint], logs / "router.log",
                                     endpoint)
        nav_ids = [topics.node_id("uuv_nav", m) for m in methods]
        with open(out_path, "wb") as f, bus.open_session(endpoint) as session:
            writer = RecordingWriter(f)
            for name, data in meta.items():
                writer.metadata(name, data)
            writer.metadata("replay", {"source": str(mcap_path), "methods": ",".join(methods)})
            sink = _Sink(writer)
            sub = session.declare_subscriber("uuv/nav/**", bus.direct(sink))
            gate = LockstepGate(session, "replay", max_lag_s=max_lag_s, expected=nav_ids)
            layout = _layout_of(mcap_path)
            for m, nid in zip(methods, nav_ids, strict=True):
                argv = [sys.executable, "-m", "services.uuv_nav", "--scenario", str(scenario_file), "--instance", m,
                        "--set", f"method={m}", "--router", endpoint]
                # Bit-exact, independent of bus arrival order; delayed_link (an estimate the UUV steered by) is too,
                # and applies each fix when the live run did (the node's effective config, as recorded).
                ordered = recorded_config(meta, nid).get("ordered_inputs")
                for o in [f"ordered_inputs={'delayed_link' if ordered == 'delayed_link' else 'all'}", *layout, *overrides]:
                    argv += ["--set", o]
                procs[nid] = _spawn(argv, logs / f"{nid}.log", endpoint)
            deadline = time.monotonic() + ready_timeout_s
            while not set(nav_ids) <= gate.alive():
                if time.monotonic() > deadline or any(p.poll() is not None for p in procs.values()):
                    raise RuntimeError(f"uuv_nav processes did not come up (logs in {shown_logs})")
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
            with _Watchdog(stall_timeout_s, procs, gate, stop, shown_logs) as watchdog:
                n_in, outputs = _feed(mcap_path, writer, sink, gate, publishers, has_clock, stop, watchdog, progress)
            sub.undeclare()
            gate.close()
            with sink.lock:
                writer.finish()  # on failure too: the estimates so far stay readable
            if watchdog.failure:
                raise RuntimeError(f"{watchdog.failure}; the estimates so far are in {out_path}")
            finished = True
    finally:
        for p in reversed(procs.values()):
            _stop(p)
        if not finished and log_dir is None:  # keep what the processes said (a hung one's stacks)
            shutil.copytree(logs, shown_logs, dirs_exist_ok=True)
        tmp.cleanup()
    return {"inputs": n_in, "outputs": outputs, "wall_s": time.perf_counter() - t_wall}


def _feed(mcap_path, writer, sink, gate, publishers, has_clock, stop, watchdog, progress) -> tuple[int, int]:
    """Puts the recorded inputs in sim-time order, lock-stepped, then the clock past the last one, and
    waits for the last outputs. Returns (inputs put, outputs recorded); stops early once `stop` is set."""
    n_in, last_t, last_clock = 0, 0, -1
    for rec in iter_records(mcap_path):
        if rec.key.startswith(COPY_PREFIXES):
            with sink.lock:
                writer.write(rec.key, rec.type_name, rec.data, rec.log_time_ns)
            continue
        if rec.key not in publishers:  # not an input, or none of the replayed methods takes it
            continue
        if not has_clock and rec.log_time_ns > last_clock:
            # A recording without sim/clock (e.g. written by a tool): give each sample time a tick.
            tick = schemas.msgs.Clock(sim_time_ns=rec.log_time_ns)
            tick.header.stamp_ns = rec.log_time_ns
            gate.wait(rec.log_time_ns, stop)
            publishers["sim/clock"].put(tick.SerializeToString())
            last_clock = rec.log_time_ns
        gate.wait(rec.log_time_ns, stop)
        if stop.is_set():
            return n_in, sink.count
        publishers[rec.key].put(rec.data)
        n_in += 1
        last_t = max(last_t, rec.log_time_ns)
        watchdog.inputs, watchdog.sim_ns = n_in, last_t
        if progress and n_in % 2000 == 0:
            progress(last_t)
    # Push the clock past the last sample so every node reports it has processed everything.
    final = last_t + 200_000_000
    c = schemas.msgs.Clock(sim_time_ns=final)
    c.header.stamp_ns = final
    publishers["sim/clock"].put(c.SerializeToString())
    gate.max_lag_ns = 0
    gate.wait(final, stop)
    # The last outputs travel just ahead of the status that released the gate: wait for quiet.
    quiet_until = time.monotonic() + 10.0
    seen = -1
    while time.monotonic() < quiet_until and sink.count != seen and not stop.is_set():
        seen = sink.count
        time.sleep(0.5)
    return n_in, sink.count
