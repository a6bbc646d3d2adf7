"""`coopnav up`'s local, systemd-like supervisor for one scenario run.

Starts the router, then every node of the scenario as its own process, each as
soon as the nodes in its `after` have their liveliness tokens up (as systemd's
After=; the simulator right after the recorder, its clock held until the rest is
up), has the mission uploaded and started (coopnav/up.py: as a ground station), lets
the simulator run, restarts crashed nodes (on-failure, with back-off and a burst
limit), and stops everything in reverse `after` order when the scenario
completes or on Ctrl-C.
"""

from __future__ import annotations

import json
import logging
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

from coopnav import bus, forkserver, schemas, tomlw
from coopnav.config import EXIT_CONFIG, RECORDER, Scenario, StrictModel
from coopnav.cpu_class import set_background, set_normal
from coopnav.cpu_usage import CpuUsage
from coopnav.launch import CLOCK_SOURCE, NodePlan, service_spec, start_gate_sets, validate
from coopnav.node import Node, ServiceSpec
from coopnav.progress_bar import ProgressBar
from coopnav.recording_finish import finish_recording
from coopnav.run_processes import Child, RunFailed, child_env, last_line, spawn, terminate
from coopnav.run_router import Router
from coopnav.run_status import RunStatus

log = logging.getLogger("supervisor")

SUPERVISOR_SPEC = ServiceSpec(
    name="supervisor",
    side="sys",
    config=StrictModel,
    publishes=("sys/events", "sys/status/{node}"),
    subscribes=("sim/status", "uuv/autopilot/status", "uuv/failsafe"),
    lockstep=False,
)


GO_TOKEN = "supervisor"  # sys/alive/<it>: the mission is up, the clock may start (sim.start_after)
ROUTER_EVENTS_AFTER_NS = 1_000_000_000  # sim time a router restart's events wait for (_check_router)
LOST_AFTER_S = 3.0  # wall seconds without its liveliness token before a running node counts as lost: a
# node exiting on its own drops its token a moment before its process ends


class Supervisor:
    def __init__(self, scenario: Scenario, out_dir: Path, port: int, quiet: bool = False, ready_timeout_s: float = 60):
        self.scenario = scenario
        self.out = out_dir
        self.router = Router(port, out_dir / "logs" / "router.log")
        self.quiet = quiet
        self.mcap_path = out_dir / "run.mcap"  # the recorder's file
        self.recorder_exit: int | None = None  # its last exit code (None: it never exited, or never ran)
        self.ready_timeout_s = ready_timeout_s
        self.stop = threading.Event()
        self.status = RunStatus()  # what the bus says of the run
        self.cpu = CpuUsage()
        self.children: list[Child] = []
        self._clock_gate = False  # the clock source starts with the others and waits for GO_TOKEN (prepare)
        self._go_token = None
        self.fork_server: forkserver.ForkServer | None = None  # started in _run when enabled
        self.scenario_file = str(out_dir / "scenario.toml")

    # ------------------------------------------------------------------ processes
    def _env(self) -> dict[str, str]:
        return child_env(self.router.endpoint, self.out)

    def _spawn_node(self, argv: list[str], log_path: Path):
        """A node through the fork server (coopnav/forkserver.py), or by Popen without one."""
        if self.fork_server is not None:
            proc = self.fork_server.spawn(argv, self._env(), log_path)
            if proc is not None:
                return proc
            log.warning("the fork server did not start %s: started by itself (see logs/forkserver.log)", argv[2:3])
        return spawn(argv, log_path, self._env())

    def _start_fork_server(self) -> None:
        if forkserver.enabled():
            (self.out / "logs").mkdir(parents=True, exist_ok=True)
            server = forkserver.ForkServer(self.out / "logs" / "forkserver.log", self._env())
            self.fork_server = server if server.start() else None

    def _stop_fork_server(self) -> None:
        if self.fork_server is not None:
            self.fork_server.close()
            self.fork_server = None

    def _start_child(self, child: Child) -> None:
        child.proc = self._spawn_node(child.argv, child.log_path)
        if child.plan.launch.cpu_class == "background":
            set_background(child.proc.pid)
        self.event(child.plan.node_id, "start", pid=child.proc.pid)

    def _processes(self) -> dict[str, subprocess.Popen | None]:
        """Every process of the run by name (cpu.json's)."""
        procs = {c.plan.node_id: c.proc for c in self.children if c.proc is not None}
        procs["router"] = self.router.proc
        if self.fork_server is not None:
            procs["forkserver"] = self.fork_server.proc  # the imports its nodes did not repeat
        return procs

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

    def _on_sim_status(self, st) -> None:
        self.node.now_ns = max(self.node.now_ns, st.header.stamp_ns)  # events carry sim time
        self.status.on_sim_status(st)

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
                Child(p, p.argv(self.scenario_file, self.router.endpoint, sets), self.out / "logs" / f"{p.node_id}.log")
            )
        return plans

    def run(self, on_before_clock=None) -> bool:
        """Returns True when the scenario completed. Raises RunFailed if the recording was left
        unfinished (after recovering what it holds), even when the scenario completed."""
        try:
            completed = self._run(on_before_clock)
        finally:
            problem = finish_recording(self.recorder_exit, self.mcap_path)
            if problem:
                log.error("%s", problem)  # also when the run failed for another reason (raised below)
        if problem:
            raise RunFailed(problem)
        return completed

    def _run(self, on_before_clock=None) -> bool:
        plans = validate(self.scenario)  # a bad scenario starts nothing
        self._start_fork_server()  # its imports overlap the rest of the preparation and the router's start
        try:
            self.prepare(plans)
            self.router.start(self._env())
        except BaseException:
            self._stop_fork_server()
            raise
        try:
            with bus.open_session(self.router.endpoint) as session:
                self.node = Node(SUPERVISOR_SPEC, session, StrictModel(), self.scenario, stop=self.stop)
                liv = session.liveliness().declare_subscriber("sys/alive/*", bus.direct(self.status.on_alive), history=True)
                self.node.subscribe("sim/status", self._on_sim_status)
                self.node.subscribe("uuv/autopilot/status", self.status.on_autopilot)
                self.node.subscribe("uuv/failsafe", self.status.on_uuv_failsafe)
                try:
                    self.status.wait_alive("router", 15, self.stop, self.router.proc)
                    if self.router.proc.poll() is not None:  # a token, but not from our router
                        raise RunFailed(f"router exited with code {self.router.proc.returncode} (see logs/router.log)")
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
            terminate(self.router.proc)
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
            elif self.status.is_alive(node_id):
                up.append(c)
            elif c.proc.poll() is not None:
                code = c.proc.returncode
                self.event(node_id, "crash", exit_code=code)
                c.proc = None
                self._refuse_bad_config(c, code)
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
        t_clock = time.monotonic()
        self.status.mark_clock_start(t_clock)
        self.cpu.mark_clock_start(t_clock, self._processes())

    def _monitor(self) -> bool:
        meta = self.scenario.scenario
        progress = None if self.quiet else ProgressBar(meta.duration_s)
        st = self.status
        try:
            while not self.stop.is_set():
                self.node.poll(timeout=0.1)
                self._supervise()
                st.check_progress(meta)
                if progress:
                    progress.update(st.sim_time_s, st.rtf, st.count_alive(excluding=GO_TOKEN), len(self.children) + 1)
                reason = st.end_reason(meta)
                if reason:
                    self.event("sim", "stop", detail=f"scenario complete ({reason}) at t={st.sim_time_s:.1f} s")
                    return True
        finally:
            if progress:
                progress.close()
        return False

    def _check_router(self, now: float) -> None:
        """A router that died is started again (coopnav/run_router.py). Its crash and restart are
        published once the clock has run on for a second after it (the clock waits for the departed nodes,
        so by then every one is back, the recorder with its subscription: published as soon as this
        process saw the router again, they were sometimes lost)."""
        code = self.router.proc.poll()
        if code is None:
            back = self.status.is_alive("router") and self._sim_ns() >= self.router.restart_ns + ROUTER_EVENTS_AFTER_NS
            if self.router.events and back:
                for args in self.router.events:
                    self.event(*args)
                self.router.events = []
            return
        self.router.restart(code, now, self._sim_ns(), self._env())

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
                self.recorder_exit = code  # a crash: if it is not restarted, finish_recording recovers its file
            launch = c.plan.launch
            failed = code != 0
            self.event(c.plan.node_id, "crash" if failed else "exit", exit_code=code)
            c.proc = None
            self._refuse_bad_config(c, code)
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

    def _refuse_bad_config(self, c: Child, code: int) -> None:
        """A node that exits with EXIT_CONFIG said why in its log's last line; it would say it again at every
        restart (as systemd's RestartPreventExitStatus, coopnav/systemd.py), so the run fails now with that line."""
        if code != EXIT_CONFIG:
            return
        node_id, c.gave_up = c.plan.node_id, True
        self.event(node_id, "give_up", exit_code=code, detail="bad config: not restarted")
        why = last_line(c.log_path) or f"exit code {code}"
        raise RunFailed(f"{node_id}: {why} (not restarted; see logs/{node_id}.log)")

    def _check_on_bus(self, c: Child, now: float) -> None:
        """A running node whose liveliness token is gone for LOST_AFTER_S (its session's lease expired: the
        process stopped answering, or its link to the router broke) gets no input and sends no output;
        the clock waits for it for a while (sim.lockstep_departed_wait_s), then runs on without it. Say
        so once ("lost"), and again when it returns ("rejoined")."""
        node_id = c.plan.node_id
        if self.status.is_alive(node_id):
            if c.lost:
                self.event(node_id, "rejoined", pid=c.proc.pid, detail="back on the bus")
            c.on_bus, c.off_bus_since, c.lost = True, None, False
        elif c.on_bus and not c.lost and not self.status.finished:  # at the end the simulator leaves first
            c.off_bus_since = c.off_bus_since or now
            if now - c.off_bus_since >= LOST_AFTER_S:
                c.lost = True
                log.warning("%s left the bus while its process runs (pid %d)", node_id, c.proc.pid)
                self.event(node_id, "lost", pid=c.proc.pid, detail="left the bus (no liveliness) while its process runs")

    def _stop_all(self) -> None:
        """Stop the nodes in the reverse of their `after` order, those of one depth at once (as systemd
        does): the clock source first, the recorder last (it drains what is on its way, the others'
        stop events too)."""
        self.cpu.write(self.out / "cpu.json", self._processes(), self.status.sim_time_s)
        self._publish_router_events_before_stopping()
        depth: dict[str, int] = {}
        for c in self.children:  # in start order (launch.plan): a node's `after` nodes come before it
            depth[c.plan.node_id] = 1 + max((depth[a] for a in c.plan.after), default=-1)
        for d in sorted(set(depth.values()), reverse=True):
            self._stop_wave([c for c in self.children if depth[c.plan.node_id] == d and c.proc is not None])

    def _publish_router_events_before_stopping(self, wait_s: float = 3.0) -> None:
        """A router restarted in the run's last second still has its crash and restart waiting
        (_check_router): publish them once the recorder is back on the bus, before anything stops."""
        if not self.router.events or self.node is None:
            return
        deadline = time.monotonic() + wait_s
        recorded = any(c.plan.node_id == RECORDER and c.proc is not None for c in self.children)
        while recorded and not self.status.is_alive(RECORDER) and time.monotonic() < deadline:
            time.sleep(0.02)
        for args in self.router.events:
            self.event(*args)
        self.router.events = []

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
            code = terminate(c.proc, max(grace_s, 0.0), signalled=True)
            if c.plan.node_id == RECORDER:
                self.recorder_exit = code
            if self.node is not None:
                self.event(c.plan.node_id, "stop", exit_code=code or 0, detail=f"{time.monotonic() - t0:.2f} s")
            c.proc = None

