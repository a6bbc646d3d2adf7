"""The simulator's loop around SimCore: lock-step or paced clock, commands by data time, the
step outputs in bursts, status (services/sim/__main__.py wires it to the bus)."""

from __future__ import annotations

import gc
import math
import time

from coopnav.lockstep import LockstepGate
from coopnav.node import CUTOFF_REASON, Node
from coopnav.schemas import msgs
from services.sim import viz
from services.sim.config import SimConfig
from services.sim.core import SimCore
from services.sim.truth import terrain_msg

# After every lock-step node has handled the last step, what they pass on still travels one more hop (the senders'
# statuses -> the link's horizon -> the cooperative navigation's last pose): a moment of wall time for it before
# the run is said to be finished, which makes its supervisor stop every node.
END_SETTLE_S = 0.2


def uuv_done(status) -> tuple[int, str] | None:
    """(sim time ns, what) of the control step that ended the UUV's work, from its AutopilotStatus: its mission
    complete, or home on the surface after a return; None while neither."""
    if status.mission_complete_ns:
        return status.mission_complete_ns, "mission complete"
    if status.home_reached_ns:
        return status.home_reached_ns, "UUV home"
    return None


class SimShell:
    def __init__(self, node: Node, core: SimCore, factor: float | None):
        self.node, self.core, self.factor = node, core, factor
        self.cfg: SimConfig = node.config
        self.duration_ns = int(round((self.cfg.duration_s or node.scenario.scenario.duration_s) * 1e9))
        self.end_ns = self.duration_ns  # earlier once the mission is complete (on_autopilot_status)
        self.mission_end_set = False
        self.gate: LockstepGate | None = None
        self.wall0 = 0.0
        self.rtf_mark = (0.0, 0)  # (wall, sim ns) a second ago, for the clock's RT factor
        self.rtf = 0.0
        self.command_wait_s = 0.0  # wall time spent waiting for due commands
        # Step outputs go out in bursts: at each clock tick, and before any wait for a
        # consumer or a command (what it waits for may need them). Stamped at their step,
        # so the data are the same; each consumer wakes once per burst, not per step.
        self.outbox: list[tuple[str, object]] = []

    def on_command(self, vehicle: str, msg) -> None:
        if not self.core.command(vehicle, msg.setpoints, msg.header.sample_ns, msg.next_sample_ns):
            gate = self.core.gates[vehicle]
            self.node.count(f"rejected_cmd:{vehicle}")
            self.node.warn_once(
                f"reject:{vehicle}", f"rejected {vehicle} thruster command ({gate.last_reject_reason})"
            )

    def on_autopilot_status(self, msg) -> None:
        """End the run a fixed sim time after the mission's completion step, or the step a return found the UUV
        home on the surface (the same step every run)."""
        done = uuv_done(msg)
        if done is not None:
            self.end_after(*done)

    def end_after(self, done_ns: int, what: str) -> None:
        """End the run end_after_mission_complete_s after done_ns (the first such call decides)."""
        if self.mission_end_set:
            return
        self.mission_end_set = True
        end = min(self.duration_ns, done_ns + round(self.cfg.end_after_mission_complete_s * 1e9))
        now = self.core.now_ns
        if end <= now:  # the status came later than end_after_mission_complete_s allows for: not reproducible
            self.node.count("mission_end_late")
            self.node.log.warning(
                "%s at %.2f s reached the simulator at %.2f s, after the end it implies (%.2f s): "
                "ending after this step (raise sim.end_after_mission_complete_s)",
                what, done_ns / 1e9, now / 1e9, end / 1e9,
            )  # fmt: skip
            end = now + 1  # one more step: it publishes the last truth series and clock tick
        self.end_ns = end
        self.node.log.info("%s at %.2f s sim time: the run ends at %.2f s", what, done_ns / 1e9, end / 1e9)

    def on_failsafe(self, msg, now: int) -> None:
        self.node.count(f"failsafe:{msg.vehicle}:{msg.reason}")
        if msg.reason != CUTOFF_REASON:
            return
        self.node.log.warning("%s battery at its cut-off at %.2f s sim time: the vehicle is dark (thrusters, "
                              "sensors, modem off)", msg.vehicle.upper(), now / 1e9)
        if msg.vehicle == "uuv" and self.node.scenario.scenario.end_on_mission_complete:
            self.end_after(now, "UUV battery cut off")  # nothing of the UUV's work can go on

    # ------------------------------------------------------------------ phases
    def wait_for_nodes(self) -> None:
        want = set(self.cfg.wait_for) | set(self.cfg.start_after)
        if not want:
            return
        node, deadline = self.node, time.monotonic() + self.cfg.wait_for_timeout_s
        node.log.info("waiting for %s to be alive before starting the clock", ", ".join(sorted(want)))
        while not node.stop_event.is_set():
            missing = want - self.gate.alive()
            if not missing:
                node.log.info("all of %s alive: starting the clock", ", ".join(sorted(want)))
                return
            if time.monotonic() > deadline:
                node.log.error(
                    "still not alive after %.0f s: %s; starting the clock anyway",
                    self.cfg.wait_for_timeout_s,
                    ", ".join(sorted(missing)),
                )
                return
            node.stop_event.wait(0.05)

    def publish_static(self) -> None:
        core, node = self.core, self.node
        if self.cfg.export_dir:
            path = core.terrain.save_npz(f"{self.cfg.export_dir}/terrain.npz")
            node.log.info("terrain exported to %s", path)
        node.publish("sim/terrain", terrain_msg(core.terrain))
        if any(core.usbl_misalignment_rpy_rad):
            node.log.info("USBL transceiver mounting error (roll, pitch, yaw): %s deg",
                          ", ".join(f"{math.degrees(a):.4f}" for a in core.usbl_misalignment_rpy_rad))
        g = self.cfg
        node.publish(
            "sim/viz/scene", viz.scene(core.terrain, g.uuv_geometry, g.usv_geometry, 0, g.scene_grid_m)
        )

    def run(self) -> None:
        node, core, cfg = self.node, self.core, self.cfg
        gc.collect()
        gc.freeze()  # the world and terrain live for the whole run: keep them out of GC scans
        self.gate = LockstepGate(
            node.session, node.id, cfg.lockstep_max_lag_s, exclude=cfg.lockstep_exclude, expected=cfg.wait_for,
            departed_wait_s=cfg.lockstep_departed_wait_s,
        )
        try:
            self.wait_for_nodes()
            self.publish_static()
            self.loop()
            self.flush()
            self.wait_for_the_end()
            if not node.stop_event.is_set():
                self.publish_status(finished=True)
                wall = time.perf_counter() - self.wall0
                node.log.info(
                    "scenario end reached at %.1f s sim time after %.1f s wall (%.0fx real time, %.0f %% "
                    "waiting for consumers, %.0f %% of it for commands); idle until stopped",
                    core.now_ns / 1e9,
                    wall,
                    core.now_ns / 1e9 / wall,
                    100 * self.gate.waited_s / wall,
                    100 * self.command_wait_s / max(self.gate.waited_s, 1e-9),
                )
            while not node.stop_event.is_set():  # idle: publish nothing more
                node.poll(timeout=0.1)
        finally:
            self.gate.close()

    def loop(self) -> None:
        node, core, cfg = self.node, self.core, self.cfg
        stop = node.stop_event
        tf_period = int(round(1e9 / cfg.rates.tf_hz))
        clock_period = int(round(1e9 / cfg.rates.clock_hz))
        next_tf, next_clock, next_status = 0, clock_period, 1_000_000_000
        self.wall0 = time.perf_counter()
        self.rtf_mark = (self.wall0, 0)
        while not stop.is_set() and core.now_ns < self.end_ns:
            paused = False
            if self.factor is None and core.world.steps % cfg.lockstep_every_steps == 0:
                paused = self.gate.wait(
                    core.now_ns, stop, node.log, on_block=self.flush, on_stall=lambda: self.publish_status(False)
                ) > 0.001
            paused = self.wait_for_commands() > 0.001 or paused
            outputs = core.step()
            now = core.now_ns
            if now >= self.end_ns:
                outputs += core.flush_truth() + core.energy()  # the last, partial series; the energy at the end
            node.set_time(now)
            tick = now >= next_clock or now >= self.end_ns  # on multiples of the period, and the end
            if tick:
                next_clock = (now // clock_period + 1) * clock_period
                self.publish_clock(now, paused)
            for out in outputs:
                self.emit(out.key, out.msg, now)
                if out.key.endswith("/failsafe"):
                    self.on_failsafe(out.msg, now)
            if now >= next_tf:
                next_tf = now + tf_period
                self.emit(
                    "sim/viz/tf", viz.transforms(core.world.uuv, core.world.usv, now), now
                )
            if now >= next_status:
                next_status += 1_000_000_000
                self.publish_status(finished=False)
            if tick or self.factor is not None:
                self.flush()
            if self.factor is not None:
                ahead = self.wall0 + now / 1e9 / self.factor - time.perf_counter()
                if ahead > 0:
                    stop.wait(ahead)

    def wait_for_the_end(self) -> None:
        """Before the run is finished: wait until every lock-step node has handled the last step (not only come
        within the lock-step's lag of it), then END_SETTLE_S. Without this a background node that lagged when the
        supervisor stopped the processes lost its last outputs: two runs of one seed differed in their last pose."""
        node = self.node
        if node.stop_event.is_set() or self.factor is not None:  # paced: every node keeps up in real time
            return
        end = self.core.now_ns + self.gate.max_lag_ns  # no node may lag it at all
        self.gate.wait(end, node.stop_event, node.log, on_stall=lambda: self.publish_status(finished=False))
        node.stop_event.wait(END_SETTLE_S)

    def wait_for_commands(self) -> float:
        """Drain the queue; wait until no alive commander can still send a command due now."""
        node, core, cfg = self.node, self.core, self.cfg
        node.poll()
        t0 = deadline = None
        while not node.stop_event.is_set():
            due = []
            for vehicle, commander in cfg.commanders.items():
                schedule = core.schedules[vehicle]
                if not self.gate.is_alive(commander):
                    if schedule.heard:
                        node.count(f"commander_gone:{vehicle}")
                        node.log.warning(
                            "%s is gone: %s commands disarmed (failsafe on sim time)", commander, vehicle
                        )
                    if schedule.armed:
                        schedule.disarm()  # not waited for; re-armed by its next first command
                    continue
                if core.must_wait(vehicle):
                    due.append(vehicle)
            if not due:
                break
            self.flush()  # the command may be computed from outputs still in the outbox
            now = time.perf_counter()
            if deadline is None:
                t0, deadline = now, now + cfg.command_wait_s
            elif now > deadline:
                for vehicle in due:
                    schedule = core.schedules[vehicle]
                    schedule.stalled = True
                    node.count(f"command_wait_timeout:{vehicle}")
                    hint = (
                        ""
                        if schedule.heard
                        else (
                            f" ({cfg.commanders[vehicle]} has sent none; its first command must be sampled by "
                            f"command_arm_s = {cfg.command_arm_s:g} s: is its input, e.g. the navigation, running?)"
                        )
                    )
                    node.log.warning(
                        "no %s command due at %.2f s sim time after %.1f s wall%s: stepping without it "
                        "(non-deterministic from here until its next command)",
                        vehicle, core.now_ns / 1e9, cfg.command_wait_s, hint,
                    )  # fmt: skip
                break
            self.gate.last_waited_for = cfg.commanders[due[0]]
            node.poll(timeout=0.002)
        if t0 is None:
            return 0.0
        dt = time.perf_counter() - t0
        self.gate.waited_s += dt
        self.command_wait_s += dt
        return dt

    def publish_clock(self, now: int, paused: bool) -> None:
        wall = time.perf_counter()
        mark_wall, mark_ns = self.rtf_mark
        if wall - mark_wall >= 1.0:
            self.rtf = (now - mark_ns) / 1e9 / (wall - mark_wall)
            self.rtf_mark = (wall, now)
        self.emit("sim/clock", msgs.Clock(sim_time_ns=now, real_time_factor=self.rtf, paused=paused), now)

    def emit(self, key: str, msg, now_ns: int) -> None:
        """Queue a step output for the next burst, stamped with its step's time."""
        if hasattr(msg, "header") and not msg.header.stamp_ns:
            msg.header.stamp_ns = now_ns
        self.outbox.append((key, msg))

    def flush(self) -> None:
        for key, msg in self.outbox:
            self.node.publish(key, msg)
        self.outbox.clear()

    def publish_status(self, finished: bool) -> None:
        for vehicle, sch in self.core.schedules.items():  # the actuation rule's counters, in sys/status/sim
            for name in ("early", "late", "out_of_order"):
                if getattr(sch, name):
                    self.node.counters[f"cmd_{name}:{vehicle}"] = getattr(sch, name)
        wall = max(time.perf_counter() - self.wall0, 1e-9)
        now = self.core.now_ns
        status = msgs.SimStatus(
            steps=self.core.world.steps,
            real_time_factor=now / 1e9 / wall,
            wall_time_s=wall,
            waiting_for=self.gate.last_waited_for,
            wait_fraction=min(1.0, self.gate.waited_s / wall),
            finished=finished,
        )
        self.node.publish("sim/status", status)
