"""`coopnav up`: a local, systemd-like supervisor for one scenario run.

Starts the router, then every node of the scenario as its own process, each as
soon as the nodes in its `after` have their liveliness tokens up (as systemd's
After=; the simulator right after the recorder, its clock held until the rest is
up), uploads and starts the mission over MAVLink as a ground station, lets
the simulator run, restarts crashed nodes (on-failure, with back-off and a burst
limit), and stops everything in reverse `after` order when the scenario
completes or on Ctrl-C.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from coopnav import ROOT, bus, forkserver, mcaptools, schemas, tomlw
from coopnav.config import (
    RECORDER,
    STOP_TIMEOUT_S,
    Scenario,
    StrictModel,
    load_scenario,
)
from coopnav.cpu_class import set_background, set_normal
from coopnav.launch import CLOCK_SOURCE, NodePlan, service_spec, start_gate_sets, validate
from coopnav.node import CUTOFF_REASON, Node, ServiceSpec
from coopnav.proc_stats import context_switches, cpu_seconds, host_cpu_shares, host_cpu_times
from coopnav.run_overrides import apply_run_overrides
from coopnav.stopsignal import install_stop_handlers

log = logging.getLogger("supervisor")
# Sim seconds past the mission's completion after which the supervisor ends a run the simulator
# has not ended (it does at sim.end_after_mission_complete_s, at most 30 s).
MISSION_END_FALLBACK_S = 60.0

SUPERVISOR_SPEC = ServiceSpec(
    name="supervisor",
    side="sys",
    config=StrictModel,
    publishes=("sys/events", "sys/status/{node}"),
    subscribes=("sim/status", "uuv/autopilot/status", "uuv/failsafe"),
    lockstep=False,
)


@dataclass
class Child:
    plan: NodePlan
    argv: list[str]
    log_path: Path
    proc: subprocess.Popen | None = None
    restarts: list[float] = field(default_factory=list)
    next_start: float = 0.0
    gave_up: bool = False
    on_bus: bool = False  # its liveliness token seen since it (re)started
    off_bus_since: float | None = None  # monotonic time its token was first missed while it runs
    lost: bool = False  # reported as having left the bus
    ready_by: float = 0.0  # monotonic time by which a starting node must be alive


GO_TOKEN = "supervisor"  # sys/alive/<it>: the mission is up, the clock may start (sim.start_after)
ROUTER_EVENTS_AFTER_NS = 1_000_000_000  # sim time a router restart's events wait for (_check_router)
ROUTER_RESTART_BURST, ROUTER_RESTART_WINDOW_S = 5, 60.0  # more restarts than this within the window: the run fails
LOST_AFTER_S = 3.0  # wall seconds without its liveliness token before a running node counts as lost: a
# node exiting on its own drops its token a moment before its process ends


class RunFailed(Exception):
    pass


class ChildExited(RunFailed):
    def __init__(self, code: int, text: str):
        super().__init__(text)
        self.code = code


class Supervisor:
    def __init__(self, scenario: Scenario, out_dir: Path, port: int, quiet: bool = False, ready_timeout_s: float = 60):
        self.scenario = scenario
        self.out = out_dir
        self.port = port
        self.router = f"tcp/127.0.0.1:{port}"
        self.quiet = quiet
        self.mcap_path = out_dir / "run.mcap"  # the recorder's file
        self.recorder_exit: int | None = None  # its last exit code (None: it never exited, or never ran)
        self.ready_timeout_s = ready_timeout_s
        self.stop = threading.Event()
        self.alive: set[str] = set()
        self._alive_lock = threading.Lock()
        self.children: list[Child] = []
        self._clock_gate = False  # the clock source starts with the others and waits for GO_TOKEN (prepare)
        self._go_token = None
        self.router_proc: subprocess.Popen | None = None
        self.fork_server: forkserver.ForkServer | None = None  # started in _run when enabled
        self._router_restarts: list[float] = []  # monotonic times the router was started again
        self._router_events: list[tuple] = []  # its crash and restart, published once the bus is back
        self._router_restart_ns = 0  # the sim time (this process's view) when the router was last restarted
        self.sim_time_s = 0.0
        self.rtf = 0.0
        self.finished = False
        self.mission_complete = False
        self.mission_complete_s = 0.0  # sim time of the autopilot's completion step (or of its return home)
        self.mission_end_reason = "mission complete"
        self.waiting_for = ""  # the node the simulator last waited for (its status)
        self._progress_at = (0.0, 0.0)  # (sim time, monotonic wall) when sim time last moved
        self.scenario_file = str(out_dir / "scenario.toml")

    # ------------------------------------------------------------------ processes
    def _env(self) -> dict[str, str]:
        env = dict(os.environ)
        env["COOPNAV_ROUTER"] = self.router
        env["COOPNAV_RUN_DIR"] = str(self.out)
        env["PYTHONUNBUFFERED"] = "1"
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH", "")]))
        return env

    def _spawn_node(self, argv: list[str], log_path: Path):
        """A node through the fork server (coopnav/forkserver.py), or by Popen without one."""
        if self.fork_server is not None:
            proc = self.fork_server.spawn(argv, self._env(), log_path)
            if proc is not None:
                return proc
            log.warning("the fork server did not start %s: started by itself (see logs/forkserver.log)", argv[2:3])
        return self._spawn(argv, log_path)

    def _start_fork_server(self) -> None:
        if forkserver.enabled():
            (self.out / "logs").mkdir(parents=True, exist_ok=True)
            server = forkserver.ForkServer(self.out / "logs" / "forkserver.log", self._env())
            self.fork_server = server if server.start() else None

    def _stop_fork_server(self) -> None:
        if self.fork_server is not None:
            self.fork_server.close()
            self.fork_server = None

    def _spawn(self, argv: list[str], log_path: Path) -> subprocess.Popen:
        logf = open(log_path, "ab")  # noqa: SIM115 - owned by the child
        try:
            return subprocess.Popen(
                argv, stdout=logf, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=self._env(), start_new_session=True
            )
        finally:
            logf.close()

    def _check_port_free(self) -> None:
        """Our router must be the one at the endpoint: with another listening there (another `coopnav up` on
        the same --port), ours fails to bind while every node joins the other run's bus (seen: two runs mixed)."""
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a port with only closed connections is free
            try:
                s.bind(("127.0.0.1", self.port))
            except OSError as e:
                raise RunFailed(f"port {self.port} on 127.0.0.1 is in use ({e.strerror}): another coopnav up or "
                                "router? choose another with --port") from None

    def _start_router(self) -> None:
        self._check_port_free()
        argv = [sys.executable, "-m", "services.router", "--listen", self.router]
        self.router_proc = self._spawn(argv, self.out / "logs" / "router.log")

    def _start_child(self, child: Child) -> None:
        child.proc = self._spawn_node(child.argv, child.log_path)
        if child.plan.launch.cpu_class == "background":
            set_background(child.proc.pid)
        self.event(child.plan.node_id, "start", pid=child.proc.pid)

    @staticmethod
    def _terminate(proc: subprocess.Popen | None, grace_s: float = STOP_TIMEOUT_S, signalled: bool = False) -> int | None:
        """SIGTERM (unless `signalled` already), then SIGKILL after grace_s; the exit code."""
        if proc is None or proc.poll() is not None:
            return None if proc is None else proc.returncode
        if not signalled:
            proc.send_signal(signal.SIGTERM)
        try:
            return proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            return proc.wait()

    def _write_cpu_usage(self) -> None:
        """CPU seconds of every process over the run (the whole-system benchmark reads it)."""
        usage, switches = self._usage()
        at_clock, switches_at_clock = getattr(self, "_usage_at_clock", ({}, {}))
        wall = time.monotonic() - getattr(self, "_t_clock", time.monotonic())
        data = {
            "wall_s": wall,
            "sim_s": self.sim_time_s,
            "real_time_factor": self.sim_time_s / wall if wall else 0.0,
            "cores": os.cpu_count(),
            # while the clock ran (start-up excluded) and in total
            "cpu_run_s": {n: round(v - (at_clock.get(n) or 0.0), 2) for n, v in usage.items() if v is not None},
            "cpu_total_s": {n: round(v, 2) for n, v in usage.items() if v is not None},
            # [voluntary, involuntary] context switches of all the process's threads while the clock
            # ran: a voluntary one is a thread blocking (a wake-up to come), an involuntary one a
            # thread preempted (where the bus's cost goes: README, Benchmarks)
            "switches_run": {
                n: [v - w for v, w in zip(sw, switches_at_clock.get(n) or (0, 0), strict=True)]
                for n, sw in switches.items()
                if sw is not None
            },
            # the whole machine over the same span: time the hypervisor took away (steal) makes runs
            # on a shared host differ by tens of percent, so compare runs with it in view
            "host_pct": host_cpu_shares(getattr(self, "_host_at_clock", None), host_cpu_times()),
        }
        (self.out / "cpu.json").write_text(json.dumps(data, indent=1))

    def _usage(self) -> tuple[dict[str, float | None], dict[str, tuple[int, int] | None]]:
        """CPU seconds and (voluntary, involuntary) context switches so far of every live process."""
        procs = {c.plan.node_id: c.proc for c in self.children if c.proc is not None}
        procs["router"] = self.router_proc
        if self.fork_server is not None:
            procs["forkserver"] = self.fork_server.proc  # the imports its nodes did not repeat
        live = {n: p.pid for n, p in procs.items() if p is not None and p.poll() is None}
        return {n: cpu_seconds(pid) for n, pid in live.items()}, {n: context_switches(pid) for n, pid in live.items()}

    # ------------------------------------------------------------------ bus side
    def event(self, node_id: str, kind: str, exit_code: int = 0, pid: int = 0, detail: str = "") -> None:
        log.info("%s %s %s", node_id, kind, detail)
        if getattr(self, "node", None) is None:
            return
        ev = schemas.msgs.SupervisorEvent(node=node_id, event=kind, exit_code=exit_code, pid=pid, detail=detail)
        ev.header.stamp_ns = self.node.now_ns or 1
        self.node.publish("sys/events", ev)

    def _sim_ns(self) -> int:
        """Sim time as this process last saw it (0 before its node is up)."""
        node = getattr(self, "node", None)
        return node.now_ns if node is not None else 0

    def _is_alive(self, node_id: str) -> bool:
        with self._alive_lock:
            return node_id in self.alive

    def _on_alive(self, sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._alive_lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive.add(name)
            else:
                self.alive.discard(name)

    def _on_sim_status(self, st) -> None:
        self.node.now_ns = max(self.node.now_ns, st.header.stamp_ns)  # events carry sim time
        self.sim_time_s = st.header.stamp_ns / 1e9
        self.waiting_for = st.waiting_for
        if self.sim_time_s != self._progress_at[0]:  # moved: on, or back to the start of a restarted simulator
            self._progress_at = (self.sim_time_s, time.monotonic())
        self.rtf = st.real_time_factor
        self.finished = self.finished or st.finished

    def _on_autopilot(self, st) -> None:
        if (st.mission_complete or st.home_reached_ns) and not self.mission_complete:  # the sim's end, as it sees it
            self.mission_complete = True
            self.mission_complete_s = (st.mission_complete_ns or st.home_reached_ns or st.header.stamp_ns) / 1e9
            self.mission_end_reason = "mission complete" if st.mission_complete else "UUV home"

    def _on_uuv_failsafe(self, ev) -> None:
        if ev.reason == CUTOFF_REASON and not self.mission_complete:  # the sim ends the run after it too
            self.mission_complete = True
            self.mission_complete_s = ev.header.stamp_ns / 1e9
            self.mission_end_reason = "UUV battery cut off"

    def wait_alive(self, node_id: str, timeout_s: float, proc: subprocess.Popen | None = None) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not self.stop.is_set():
            if self._is_alive(node_id):
                return
            if proc is not None and proc.poll() is not None:
                raise ChildExited(proc.returncode, f"{node_id} exited with code {proc.returncode} before it was ready (see logs/{node_id}.log)")
            time.sleep(0.02)
        if not self.stop.is_set():
            raise RunFailed(f"{node_id} not alive after {timeout_s:.0f} s (see logs/{node_id}.log)")

    # ------------------------------------------------------------------ run
    def prepare(self, plans: list[NodePlan] | None = None) -> list[NodePlan]:
        plans = validate(self.scenario) if plans is None else plans
        (self.out / "logs").mkdir(parents=True, exist_ok=True)
        shutil.rmtree(self.out / "state", ignore_errors=True)  # state an earlier run here kept (coopnav.runstate)
        # The effective scenario, every node's and the recording's: a geodetic origin derived from a survey
        # grid's CRS is written out with the rest.
        raw = self.scenario.model_dump(mode="json", exclude={"path"})
        Path(self.scenario_file).write_text(tomlw.dumps(raw))
        clock = next((p for p in plans if p.node_id == CLOCK_SOURCE), None)
        self._clock_gate = clock is not None and "start_after" in service_spec(clock.service).config.model_fields
        for p in plans:
            sets = {
                "recorder": [f"path={self.mcap_path}"],
                "sim": [f'export_dir="{self.out}"'],
            }.get(p.service, []) + start_gate_sets(plans, p.node_id)
            if p.node_id == CLOCK_SOURCE and self._clock_gate:
                sets.append(f"start_after={json.dumps([GO_TOKEN])}")
            self.children.append(
                Child(p, p.argv(self.scenario_file, self.router, sets), self.out / "logs" / f"{p.node_id}.log")
            )
        return plans

    def run(self, on_before_clock=None) -> bool:
        """Returns True when the scenario completed. Raises RunFailed if the recording was left
        unfinished (after recovering what it holds), even when the scenario completed."""
        try:
            completed = self._run(on_before_clock)
        finally:
            problem = self._finish_recording()
            if problem:
                log.error("%s", problem)  # also when the run failed for another reason (raised below)
        if problem:
            raise RunFailed(problem)
        return completed

    def _finish_recording(self) -> str:
        """"" if the recorder finished run.mcap; otherwise recover its complete records into run.mcap
        (the unfinished file kept as run.mcap.<k>.partial) and say so in one line."""
        code = self.recorder_exit
        mcap = self.mcap_path
        if code is None or not mcap.exists():
            return ""  # no recorder has exited (none in the scenario, or the run never started it)
        if mcaptools.finished(mcap):
            if code != 0:
                log.warning("recorder exited with code %s after finishing %s", code, mcap)
            return ""
        partial = mcaptools.set_aside_unfinished(mcap)
        if partial is None:  # empty: the recorder never wrote its header
            return f"recorder exited with code {code} leaving an empty {mcap} (see logs/recorder.log)"
        try:
            n = mcaptools.recover(partial, mcap)
        except Exception as e:  # nothing readable at all: leave the partial file for `coopnav mcap recover`
            return f"recorder exited with code {code} without finishing {mcap}; recovery failed ({e}): see {partial}"
        return (f"recorder exited with code {code} without finishing {mcap}: {n} messages recovered into it "
                f"(the unfinished file is {partial.name}; see logs/recorder.log)")

    def _run(self, on_before_clock=None) -> bool:
        plans = validate(self.scenario)  # a bad scenario starts nothing
        self._start_fork_server()  # its imports overlap the rest of the preparation and the router's start
        try:
            self.prepare(plans)
            self._start_router()
        except BaseException:
            self._stop_fork_server()
            raise
        try:
            with bus.open_session(self.router) as session:
                self.node = Node(SUPERVISOR_SPEC, session, StrictModel(), self.scenario, stop=self.stop)
                liv = session.liveliness().declare_subscriber("sys/alive/*", bus.direct(self._on_alive), history=True)
                self.node.subscribe("sim/status", self._on_sim_status)
                self.node.subscribe("uuv/autopilot/status", self._on_autopilot)
                self.node.subscribe("uuv/failsafe", self._on_uuv_failsafe)
                try:
                    self.wait_alive("router", 15, self.router_proc)
                    if self.router_proc.poll() is not None:  # a token, but not from our router
                        raise RunFailed(f"router exited with code {self.router_proc.returncode} (see logs/router.log)")
                    return self._run_nodes(session, on_before_clock)
                finally:
                    self._stop_all()
                    if self._go_token is not None:
                        self._go_token.undeclare()
                        self._go_token = None
                    liv.undeclare()
                    self.node.close()
                    self.node = None
        finally:
            self._terminate(self.router_proc)
            self._stop_fork_server()

    def _run_nodes(self, session, on_before_clock) -> bool:
        """Start the nodes as systemd does with After=: each as soon as its `after` nodes are ready, so
        the independent ones start together (the recorder first, the clock source last: launch.plan).
        The mission is uploaded once every node but the clock source is ready. A simulator with a start
        gate (start_after) starts right after the recorder instead, building its world meanwhile: its
        clock waits for every other node (wait_for) and for this process's GO_TOKEN, declared once the
        mission is up."""
        others = {c.plan.node_id for c in self.children} - {CLOCK_SOURCE}
        clocked = len(others) < len(self.children)
        pending, starting, ready, went = list(self.children), [], set(), False
        while pending or starting or not went:
            if self.stop.is_set():
                return False
            for c in [c for c in pending if self._after_of(c) <= ready]:
                if c.plan.node_id == CLOCK_SOURCE and not self._clock_gate and not went:
                    self._go(session, on_before_clock)
                    went = True
                pending.remove(c)
                starting.append(c)
                self._start_child(c)
                c.ready_by = time.monotonic() + self.ready_timeout_s
            for c in self._check_starting(starting):
                starting.remove(c)
                ready.add(c.plan.node_id)
                self._on_ready(c)
            if not went and others <= ready and (self._clock_gate or not clocked):
                self._go(session, on_before_clock)
                went = True
            time.sleep(0.02)
        return self._monitor()

    def _after_of(self, c: Child) -> set[str]:
        """The nodes c starts after: its `after`; a gated clock source only the recorder (it builds its world
        while the others start)."""
        if c.plan.node_id == CLOCK_SOURCE and self._clock_gate:
            return {RECORDER} & set(c.plan.after)
        return set(c.plan.after)

    def _go(self, session, on_before_clock) -> None:
        """Upload the mission; with a start gate, let the clock start (GO_TOKEN)."""
        if on_before_clock is not None:
            on_before_clock(session)
        if self._clock_gate:
            self._go_token = session.liveliness().declare_token(f"sys/alive/{GO_TOKEN}")
            self._mark_clock_start()

    def _check_starting(self, starting: list[Child]) -> list[Child]:
        """Those of the starting nodes whose token is up. One that exits before it is ready is started
        again under its restart policy (the others go on starting meanwhile)."""
        now, up = time.monotonic(), []
        for c in starting:
            node_id, launch = c.plan.node_id, c.plan.launch
            if c.proc is None:  # it exited while starting: started again at next_start
                if now >= c.next_start:
                    self.event(node_id, "restart")
                    self._start_child(c)
                    c.ready_by = now + self.ready_timeout_s
            elif self._is_alive(node_id):
                up.append(c)
            elif c.proc.poll() is not None:
                code = c.proc.returncode
                self.event(node_id, "crash", exit_code=code)
                c.proc = None
                c.restarts.append(now)
                if launch.restart == "no" or len(c.restarts) > launch.start_limit_burst:
                    raise RunFailed(f"{node_id} exited with code {code} before it was ready (see logs/{node_id}.log)")
                c.next_start = now + launch.restart_sec * 2 ** (len(c.restarts) - 1)
            elif now > c.ready_by:
                raise RunFailed(f"{node_id} not alive after {self.ready_timeout_s:.0f} s (see logs/{node_id}.log)")
        return up

    def _on_ready(self, child: Child) -> None:
        if child.plan.node_id == CLOCK_SOURCE and not self._clock_gate:
            self._mark_clock_start()
        self.event(child.plan.node_id, "ready", pid=child.proc.pid)

    def _mark_clock_start(self) -> None:
        """The clock starts about now: cpu.json's and the stall watch's reference."""
        self._t_clock = time.monotonic()
        self._progress_at = (self.sim_time_s, self._t_clock)
        self._usage_at_clock = self._usage()
        self._host_at_clock = host_cpu_times()

    def _monitor(self) -> bool:
        meta = self.scenario.scenario
        progress = None if self.quiet else _progress(meta.duration_s)
        try:
            while not self.stop.is_set():
                self.node.poll(timeout=0.1)
                self._supervise()
                self._check_progress()
                if progress:
                    with self._alive_lock:
                        n_alive = len(self.alive - {GO_TOKEN})
                    progress.update(self.sim_time_s, self.rtf, n_alive, len(self.children) + 1)
                # The simulator ends the run itself a fixed sim time after the mission's completion
                # step (sim.end_after_mission_complete_s, at most 30 s): the same step every run. Stop
                # it from here only if it has not done so well after that.
                by_mission = meta.end_on_mission_complete and self.mission_complete
                overdue = by_mission and self.sim_time_s > self.mission_complete_s + MISSION_END_FALLBACK_S
                if self.finished or overdue:
                    reason = self.mission_end_reason if by_mission else "duration reached"
                    if not self.finished:
                        reason += ", the simulator did not end the run itself"
                    self.event("sim", "stop", detail=f"scenario complete ({reason}) at t={self.sim_time_s:.1f} s")
                    return True
        finally:
            if progress:
                progress.close()
        return False

    def _check_progress(self) -> None:
        """At --speed max, fail a run whose sim time has stood still for scenario.stall_timeout_s of wall time:
        the lock-step waits for a node that gets no input (a lost route, say) or hangs; it would wait forever."""
        meta = self.scenario.scenario
        stood_s = time.monotonic() - self._progress_at[1]
        if meta.speed != "max" or self.finished or stood_s < meta.stall_timeout_s or not self._is_alive("sim"):
            return
        who = self.waiting_for
        blame = f"the simulator last waited for {who} (see logs/{who}.log)" if who else "see logs/sim.log"
        raise RunFailed(f"sim time has not advanced past {self.sim_time_s:.2f} s for {stood_s:.0f} s of wall "
                        f"time (scenario.stall_timeout_s): {blame}")  # fmt: skip

    def _check_router(self, now: float) -> None:
        """The router is the bus: when it dies every node is cut off, and the clock waits for them all
        (sim.lockstep_departed_wait_s). Start it again on the same port: zenoh clients reconnect to it by
        themselves, declaring their subscriptions and liveliness tokens again. Its crash and restart are
        published once the clock has run on for a second after it (the clock waits for the departed nodes,
        so by then every one is back, the recorder with its subscription: published as soon as this
        process saw the router again, they were sometimes lost)."""
        code = self.router_proc.poll()
        if code is None:
            back = self._is_alive("router") and self._sim_ns() >= self._router_restart_ns + ROUTER_EVENTS_AFTER_NS
            if self._router_events and back:
                for args in self._router_events:
                    self.event(*args)
                self._router_events = []
            return
        log.warning("router exited with code %s: starting it again on port %d", code, self.port)
        self._router_restarts = [t for t in self._router_restarts if now - t < ROUTER_RESTART_WINDOW_S] + [now]
        if len(self._router_restarts) > ROUTER_RESTART_BURST:
            raise RunFailed(f"router keeps failing (exit {code}); gave up after {ROUTER_RESTART_BURST} restarts "
                            "(see logs/router.log)")  # fmt: skip
        self._start_router()
        self._router_events += [("router", "crash", code), ("router", "restart", 0, self.router_proc.pid)]
        self._router_restart_ns = self._sim_ns()

    def _supervise(self) -> None:
        now = time.monotonic()
        self._check_router(now)
        for c in self.children:
            if c.gave_up or c.proc is None:
                if c.proc is None and not c.gave_up and now >= c.next_start:
                    self._start_child(c)
                    self.event(c.plan.node_id, "restart", pid=c.proc.pid)
                continue
            code = c.proc.poll()
            if code is None:
                self._check_on_bus(c, now)
                continue
            c.on_bus, c.off_bus_since, c.lost = False, None, False
            if c.plan.node_id == RECORDER:
                self.recorder_exit = code  # a crash: if it is not restarted, _finish_recording recovers its file
            launch = c.plan.launch
            failed = code != 0
            self.event(c.plan.node_id, "crash" if failed else "exit", exit_code=code)
            c.proc = None
            if launch.restart == "no" or (launch.restart == "on-failure" and not failed):
                c.gave_up = True
                if failed:
                    raise RunFailed(f"{c.plan.node_id} failed with exit code {code} (restart=no)")
                continue
            c.restarts = [t for t in c.restarts if now - t < launch.start_limit_interval_s] + [now]
            if len(c.restarts) > launch.start_limit_burst:
                c.gave_up = True
                self.event(c.plan.node_id, "give_up", exit_code=code, detail=f"{len(c.restarts)} restarts")
                raise RunFailed(f"{c.plan.node_id} keeps failing (exit {code}); gave up after {launch.start_limit_burst} restarts")
            c.next_start = now + launch.restart_sec * 2 ** (len(c.restarts) - 1)

    def _check_on_bus(self, c: Child, now: float) -> None:
        """A running node whose liveliness token is gone for LOST_AFTER_S (its session's lease expired: the
        process stopped answering, or its link to the router broke) gets no input and sends no output;
        the clock waits for it for a while (sim.lockstep_departed_wait_s), then runs on without it. Say
        so once ("lost"), and again when it returns ("rejoined")."""
        node_id = c.plan.node_id
        if self._is_alive(node_id):
            if c.lost:
                self.event(node_id, "rejoined", pid=c.proc.pid, detail="back on the bus")
            c.on_bus, c.off_bus_since, c.lost = True, None, False
        elif c.on_bus and not c.lost and not self.finished:  # at the end the simulator leaves first
            c.off_bus_since = c.off_bus_since or now
            if now - c.off_bus_since >= LOST_AFTER_S:
                c.lost = True
                log.warning("%s left the bus while its process runs (pid %d)", node_id, c.proc.pid)
                self.event(node_id, "lost", pid=c.proc.pid, detail="left the bus (no liveliness) while its process runs")

    def _stop_all(self) -> None:
        """Stop the nodes in the reverse of their `after` order, those of one depth at once (as systemd
        does): the clock source first, the recorder last (it drains what is on its way, the others'
        stop events too)."""
        self._write_cpu_usage()
        self._publish_router_events_before_stopping()
        depth: dict[str, int] = {}
        for c in self.children:  # in start order (launch.plan): a node's `after` nodes come before it
            depth[c.plan.node_id] = 1 + max((depth[a] for a in c.plan.after), default=-1)
        for d in sorted(set(depth.values()), reverse=True):
            self._stop_wave([c for c in self.children if depth[c.plan.node_id] == d and c.proc is not None])

    def _publish_router_events_before_stopping(self, wait_s: float = 3.0) -> None:
        """A router restarted in the run's last second still has its crash and restart waiting
        (_check_router): publish them once the recorder is back on the bus, before anything stops."""
        if not self._router_events or self.node is None:
            return
        deadline = time.monotonic() + wait_s
        recorded = any(c.plan.node_id == RECORDER and c.proc is not None for c in self.children)
        while recorded and not self._is_alive(RECORDER) and time.monotonic() < deadline:
            time.sleep(0.02)
        for args in self._router_events:
            self.event(*args)
        self._router_events = []

    def _stop_wave(self, wave: list[Child]) -> None:
        t0 = time.monotonic()
        for c in wave:
            if c.plan.launch.cpu_class == "background":
                # Stopping: the recorder must write its file's end even on a machine busy with
                # other work, which SCHED_IDLE would leave it no CPU for.
                set_normal(c.proc.pid)
            if c.proc.poll() is None:
                c.proc.send_signal(signal.SIGTERM)
        for c in wave:
            grace_s = c.plan.launch.stop_timeout(c.plan.node_id) - (time.monotonic() - t0)
            code = self._terminate(c.proc, max(grace_s, 0.0), signalled=True)
            if c.plan.node_id == RECORDER:
                self.recorder_exit = code
            if self.node is not None:
                self.event(c.plan.node_id, "stop", exit_code=code or 0, detail=f"{time.monotonic() - t0:.2f} s")
            c.proc = None


class _progress:
    """A rich progress bar: sim time, speed factor, services alive."""

    def __init__(self, duration_s: float):
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self.bar = Progress(
            TextColumn("[bold]sim"),
            BarColumn(),
            TextColumn("{task.completed:7.0f}/{task.total:.0f} s"),
            TextColumn("x{task.fields[rtf]:5.1f}"),
            TextColumn("alive {task.fields[alive]}"),
            TimeElapsedColumn(),
            transient=False,
        )
        self.task = self.bar.add_task("run", total=duration_s, rtf=0.0, alive="0")
        self.bar.start()

    def update(self, sim_s: float, rtf: float, alive: int, expected: int) -> None:
        self.bar.update(self.task, completed=sim_s, rtf=rtf, alive=f"{alive}/{expected}")

    def close(self) -> None:
        self.bar.stop()


def up(
    scenario_name: str | None,
    out: Path,
    duration: float | None,
    speed: str | None,
    port: int,
    quiet: bool,
    sets: list[str] = (),
) -> tuple[bool, Scenario]:
    scenario = apply_run_overrides(load_scenario(scenario_name), duration, speed, sets)
    out.mkdir(parents=True, exist_ok=True)
    sup = Supervisor(scenario, out, port, quiet=quiet)

    install_stop_handlers(sup.stop, dump_after_s=None)  # stopping a run takes its services' time
    return sup.run(on_before_clock=lambda session: start_mission(session, scenario)), scenario


def start_mission(session, scenario: Scenario) -> None:
    """Upload and start the scenario's mission over signed MAVLink, as a ground station."""
    if not scenario.scenario.mission:
        return
    from coopnav import gcs, mission

    items, rally = mission.items_from_scenario(scenario), mission.rally_from_scenario(scenario)
    try:
        gcs.upload_and_start(session, "uuv", items, keyfile=None, timeout_s=30.0, rally=rally)
    except gcs.GcsError as e:
        raise RunFailed(f"mission upload/start failed: {e}") from None
    log.info("mission of %d items uploaded and started%s", len(items), f" ({len(rally)} rally points)" if rally else "")
