"""Event-driven control: one thruster command per control period of *navigation* time.

The command for a NavPose is a pure function of the data streams: it is computed when the
pose is released by `coopnav.pacing.OrderedInputs` with the latest DVL sample stamped before
the pose's sample time, as it arrives (`causal`; the bus keeps causal order), or with the
latest stamped <= it once a DVL sample at least as late has arrived; it is stamped with
that sample time (ThrusterCommand.header.sample_ns) plus the promise of the next command's
sample time (next_sample_ns). The simulator applies it by its actuation rule
(services/sim/actuation.py), so the UUV's trajectory does not depend on machine load.

The acoustic status packet (coopnav.uuv_status) comes out of the same control steps: the first
at or after each multiple of acoustic_status_period_s (from the first period on) carries it,
made from that step's state; so does the MAVLink telemetry sent up the modem while the radio is
down (acoustic_telemetry_period_s).
A sim-time timer would have described whichever pose had arrived when the clock passed the
multiple (two runs of one seed sent different positions).
"""

from __future__ import annotations

from dataclasses import dataclass

from coopnav.pacing import CommandGrid, OrderedInputs

from .control import NavState
from .core import AutopilotCore

DVL_IDLE_S = 1.0  # poses this far (data time) ahead of the last DVL sample: DVL not waited for


def _from_one_period_in(period_s: float) -> CommandGrid:
    """A grid whose first step is one period in, as a timer's would be: before the simulator arms the commands
    (sim.command_arm_s) it does not wait for them, and the tx time would follow the load."""
    grid = CommandGrid(period_s)
    grid.next_due_ns = grid.period_ns
    return grid


@dataclass(frozen=True)
class Command:
    sample_ns: int  # NavPose sample time it was computed from
    next_sample_ns: int  # the next command's sample time is >= this
    setpoints: list[float]
    events: bytes  # MAVLink frames (MISSION_ITEM_REACHED, ...) from this control step
    status: bytes = b""  # the uuv_status packet from this control step, if one is due
    acoustic: tuple[bytes, ...] = ()  # fragments of this step's answers to relayed MAVLink, for the modem


class ControlStepper:
    def __init__(self, core: AutopilotCore, period_s: float | None = None, causal: bool = False):
        self.core = core
        self.inputs = OrderedInputs(("dvl",), idle_s=DVL_IDLE_S, causal=causal)
        self.grid = CommandGrid(period_s or core.cfg.control_period_s)
        self.status_grid = _from_one_period_in(core.cfg.acoustic_status_period_s)
        period = core.cfg.acoustic_telemetry_period_s  # the same, for the telemetry under water
        self.telemetry_grid = _from_one_period_in(period) if period else None
        self._dvl: tuple[bool, float] | None = None  # latest released (bottom_lock, altitude_m)

    def on_pose(self, t_ns: int, nav: NavState) -> list[Command]:
        return self._run(self.inputs.push_trigger(t_ns, nav))

    def on_dvl(self, t_ns: int, bottom_lock: bool, altitude_m: float) -> list[Command]:
        return self._run(self.inputs.push_aux("dvl", t_ns, (bool(bottom_lock), float(altitude_m))))

    def _run(self, releases) -> list[Command]:
        out = []
        core = self.core
        for r in releases:
            for _, _, dvl in r.aux:
                self._dvl = dvl
            nav: NavState = r.item
            core.on_nav(nav)
            if self._dvl is not None and core.nav is not None:
                core.on_dvl(self._dvl[0], self._dvl[1], core.nav.roll, core.nav.pitch)
            if self.grid.due(r.t_ns):
                setpoints, events = core.control(r.t_ns / 1e9)
                status = core.acoustic_status(r.t_ns / 1e9) if self.status_grid.due(r.t_ns) else b""
                if self.telemetry_grid and self.telemetry_grid.due(r.t_ns):
                    core.acoustic.telemetry(core.acoustic_telemetry(r.t_ns / 1e9))  # after any answers
                out.append(Command(r.t_ns, self.grid.next_due_ns, list(setpoints), events, status,
                                   tuple(core.acoustic.take(r.t_ns / 1e9))))
        return out
