"""SimCore: World + sensors + command gates, stepped by the shell; no Zenoh here.

Each `step()` advances the physics one fixed step and returns the messages due at the
new time as `Output(key, msg)` (keys from the topic table). The shell stamps and
publishes them; tests and the benchmark call the core directly.

    core = SimCore(SimConfig(), seed=7, sensor_profile="high-cost")
    core.command("uuv", [0.5, 0.5, 0.1])          # unstamped: acts from the next step
    core.command("uuv", [0.5, 0.5, 0.1], sample_ns=s, next_sample_ns=s + 10**8)  # stamped
    for out in core.step(): print(out.key, out.msg)

Stamped commands act by the deterministic rule of services/sim/actuation.py: at the step
from T the latest one with sample_ns <= horizon(vehicle) = min(T - actuation_delay, A(T));
`must_wait(vehicle)` tells the shell a command that may act at this step can still arrive.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from coopnav.acoustic.sound_speed import SoundSpeedProfile
from coopnav.config import ScenarioMeta
from coopnav.geoframe import GeoFrame, TrueNorth, geo_frame
from coopnav.profiles import profile
from services.sim.actuation import CommandSchedule, DataHorizon
from services.sim.commands import CommandGate
from services.sim.config import SimConfig
from services.sim.sensors.ahrs import AhrsModel
from services.sim.sensors.dvl import DvlModel
from services.sim.sensors.mbes import MbesModel
from services.sim.sensors.noise import Schedule, stream
from services.sim.sensors.position import DepthModel, GnssModel
from services.sim.sensors.usbl import UsblModel, usbl_misalignment
from services.sim.terrain import Terrain
from services.sim.truth import TruthSeries
from services.sim.world import World


@dataclass
class Output:
    key: str
    msg: Any


class SimCore:
    def __init__(
        self,
        config: SimConfig | None = None,
        seed: int = 0,
        sensor_profile: str = "high-cost",
        geo: GeoFrame | None = None,  # None: the default scenario's (flat earth at its geodetic origin)
        terrain: Terrain | None = None,
    ):
        self.config = cfg = config or SimConfig()
        self.noise = profile(sensor_profile, cfg.noise)
        self.world = World(cfg, terrain, seed)
        ug, vg, sm, n = cfg.uuv_geometry, cfg.usv_geometry, cfg.sensors, self.noise
        rate_bias = sm.ahrs_rate_bias_matches_drift
        accel_bias = (0.0, 0.0, 0.0)
        if sm.ahrs_accel_bias_std_mps2 > 0:
            accel_bias = tuple(stream(seed, "uuv/ahrs/accel_bias").normal(0.0, sm.ahrs_accel_bias_std_mps2, 3).tolist())
        self.uuv_ahrs = AhrsModel("uuv/ahrs", ug.ahrs, n.ahrs, stream(seed, "uuv/ahrs"), rate_bias=rate_bias,
                                  accel_bias=accel_bias)
        self.usv_ahrs = AhrsModel(
            "usv/ahrs", vg.ahrs, n.ahrs, stream(seed, "usv/ahrs"), yaw_drift=sm.usv_ahrs_yaw_drift, rate_bias=rate_bias
        )
        self.dvl = DvlModel(
            ug.dvl,
            n.dvl,
            stream(seed, "uuv/dvl"),
            sm.dvl_beam_angle_rad,
            sm.dvl_max_range_m,
            sm.dvl_min_range_m,
            stream(seed, "uuv/dvl/water") if sm.dvl_water_track else None,
            sm.dvl_water_layer_far_m,
            cfg.current.layer_offset_std_mps,
            cfg.current.layer_offset_tau_s,
        )
        self.depth = DepthModel(ug.depth, n.depth, stream(seed, "uuv/depth"))
        geo = geo or geo_frame(ScenarioMeta())
        self.true_north = {"uuv": TrueNorth(geo), "usv": TrueNorth(geo)}  # the AHRS headings are true
        surface = None if self.world.waves is None else self.world.surface_elevation  # an antenna awash has no fix
        self.uuv_gnss = GnssModel("uuv/gnss", ug.gnss, n.gnss, stream(seed, "uuv/gnss"), geo)  # a calm surface: see waves.py
        self.usv_gnss = GnssModel("usv/gnss", vg.gnss, n.gnss, stream(seed, "usv/gnss"), geo, surface)
        self.mbes = MbesModel(
            ug.mbes,
            stream(seed, "uuv/mbes"),
            sm.mbes_beams,
            sm.mbes_half_fov_rad,
            sm.mbes_max_range_m,
            sm.mbes_range_std_m,
            sm.mbes_angle_std_rad,
        )
        self.usbl_misalignment_rpy_rad = usbl_misalignment(sm, seed)
        self.usbl = UsblModel(
            vg.usbl_transceiver,
            ug.usbl_transponder,
            n.usbl,
            stream(seed, "usv/usbl"),
            sm.sound_speed_mps,
            sm.usbl_turnaround_s,
            None if sm.usbl_sound_speed_profile is None else SoundSpeedProfile(sm.usbl_sound_speed_profile),
            sm.usbl_assumed_sound_speed_mps,
            sm.usbl_timing,
            misalignment_rpy_rad=self.usbl_misalignment_rpy_rad,
        )
        r = cfg.rates
        self.sensor_schedules = {
            "uuv/sensors/ahrs": Schedule(r.uuv_ahrs_hz),
            "uuv/sensors/dvl": Schedule(r.uuv_dvl_hz),
            "uuv/sensors/depth": Schedule(r.uuv_depth_hz),
            "uuv/sensors/gnss": Schedule(r.uuv_gnss_hz),
            "uuv/sensors/mbes": Schedule(r.uuv_mbes_hz),
            "usv/sensors/gnss": Schedule(r.usv_gnss_hz),
            "usv/sensors/ahrs": Schedule(r.usv_ahrs_hz),
            "usbl/ping": Schedule(r.usbl_hz),
            "uuv/sensors/battery": Schedule(r.uuv_battery_hz),
            "usv/sensors/battery": Schedule(r.usv_battery_hz),
        }
        self.truth = {v: TruthSeries(v) for v in ("uuv", "usv")}
        self.truth_schedule = Schedule(r.truth_hz)
        self.energy_schedule = Schedule(r.energy_hz)
        self._energy_ns = -1  # the step the last energy messages were taken at
        self.gates = {
            "uuv": CommandGate("uuv", 3, cfg.command_timeout_s),
            "usv": CommandGate("usv", 2, cfg.command_timeout_s),
        }
        self.delay_ns = int(round(cfg.actuation_delay_s * 1e9))
        self.schedules = {v: CommandSchedule(cfg.command_startup_s, cfg.command_arm_s) for v in self.gates}
        self.horizons = {v: DataHorizon(cfg.command_inputs.get(v, ())) for v in self.gates}
        self._horizon_keys = frozenset().union(*(h.keys for h in self.horizons.values()))
        self._pending: list[Output] = []

    @property
    def now_ns(self) -> int:
        return self.world.time_ns

    @property
    def terrain(self) -> Terrain:
        return self.world.terrain

    def command(self, vehicle: str, setpoints, sample_ns: int = 0, next_sample_ns: int = 0) -> bool:
        """Offer a ThrusterCommand; False when rejected (counted in the gate).

        sample_ns = next_sample_ns = 0: unstamped, acts from the next step. Otherwise it is
        scheduled by the actuation rule (rejected ones still count as the commander's progress)."""
        gate = self.gates[vehicle]
        if not sample_ns and not next_sample_ns:
            self.schedules[vehicle].unstamped()
            before = gate.rejected
            event = gate.offer(setpoints, self.now_ns)
            if event is not None:
                self._pending.append(Output(f"{vehicle}/failsafe", event))
            return gate.rejected == before
        ok = gate.check(setpoints)
        self.schedules[vehicle].offer(sample_ns, next_sample_ns, list(setpoints) if ok else None)
        return ok

    def horizon(self, vehicle: str) -> int | None:
        """H for the coming step: stamped commands with sample_ns <= H may act (None: none may)."""
        a = self.horizons[vehicle].value(self.now_ns)
        return None if a is None else min(self.now_ns - self.delay_ns, a)

    def must_wait(self, vehicle: str) -> bool:
        if self.dark(vehicle):  # its commands would move nothing: not waited for
            return False
        return self.schedules[vehicle].must_wait(self.horizon(vehicle))

    def dark(self, vehicle: str) -> bool:
        """Whether the vehicle's battery cut-off has disconnected its pack (energy.py): no thrust, no sensor,
        no modem from then on."""
        return self.world.energy[vehicle].dark_ns is not None

    def _actuate(self, out: list[Output], now: int) -> None:
        for vehicle, gate in self.gates.items():
            if self.dark(vehicle):
                self.schedules[vehicle].select(self.horizon(vehicle))  # commands still arriving: dropped
                continue
            h = self.horizon(vehicle)
            chosen = self.schedules[vehicle].select(h)
            event = None if chosen is None else gate.apply(chosen[1], chosen[0], now)
            if event is not None:
                out.append(Output(f"{vehicle}/failsafe", event))
            event = gate.check_timeout(now, h)
            if event is not None:
                out.append(Output(f"{vehicle}/failsafe", event))

    def _thrust_setpoints(self, vehicle: str) -> list[float]:
        """What the thrusters take this step: the gate's, or nothing for a dark vehicle (whatever a command
        set since: an unstamped one sets the gate directly)."""
        gate = self.gates[vehicle]
        return [0.0] * gate.n if self.dark(vehicle) else gate.setpoints

    def _observe(self, key: str, msg, now: int) -> None:
        if key not in self._horizon_keys:
            return
        valid = getattr(msg, "valid", True)
        for h in self.horizons.values():
            h.observe(key, now, valid)

    def step(self) -> list[Output]:
        now = self.now_ns
        out, self._pending = self._pending, []
        self._actuate(out, now)
        self.world.step(*(self._thrust_setpoints(v) for v in ("uuv", "usv")))
        now = self.now_ns
        w = self.world
        for vehicle, meter in w.energy.items():
            if meter.cut_off(now):
                w.thrusters[vehicle].cut()
                cut = self.gates[vehicle].event(now, True, "battery_cutoff")  # coopnav.node.CUTOFF_REASON
                out.append(Output(f"{vehicle}/failsafe", cut))
        uuv_on, usv_on = not self.dark("uuv"), not self.dark("usv")
        self.truth["uuv"].append_row(now, w.uuv.truth_row())
        self.truth["usv"].append_row(now, w.usv.truth_row())
        if self.truth_schedule.due(now):
            out.extend(self.flush_truth())
        if self.energy_schedule.due(now):
            out.extend(self.energy())
        first_sensor = len(out)
        s, t = self.sensor_schedules, w.time_s
        uuv, usv = w.uuv, w.usv  # .state: the arrays, built once per step if a sensor needs them
        # A dark vehicle's sensors are not sampled at all: their noise streams stay where they were.
        if uuv_on:
            self._uuv_sensors(out, now, t)
        if usv_on:
            self._usv_sensors(out, now, t)
        if s["uuv/sensors/battery"].due(now) and uuv_on:  # the monitor is on the pack's side of the cut-off
            out.append(Output("uuv/sensors/battery", w.uuv_energy.battery()))
        if s["usv/sensors/battery"].due(now) and usv_on:
            out.append(Output("usv/sensors/battery", w.usv_energy.battery()))
        if s["usbl/ping"].due(now) and uuv_on and usv_on:  # the transponder answers only with power
            self.usbl.ping(usv.state, uuv.state, now)
        if usv_on:
            out.extend(Output("usv/sensors/usbl", m) for m in self.usbl.released(now, usv, uuv))
        for o in out[first_sensor:]:
            self._observe(o.key, o.msg, now)
        return out

    def _uuv_sensors(self, out: list[Output], now: int, t: float) -> None:
        s, w = self.sensor_schedules, self.world
        uuv = w.uuv
        if s["uuv/sensors/ahrs"].due(now):
            st = uuv.state
            gamma = self.true_north["uuv"].convergence(float(st.position[0]), float(st.position[1]))
            out.append(Output("uuv/sensors/ahrs", self.uuv_ahrs.sample(st, t, gamma)))
        if s["uuv/sensors/dvl"].due(now):
            out.append(Output("uuv/sensors/dvl", self.dvl.sample(uuv.state, w)))
        if s["uuv/sensors/depth"].due(now):
            out.append(Output("uuv/sensors/depth", self.depth.sample(uuv.state)))
        if s["uuv/sensors/gnss"].due(now):
            out.append(Output("uuv/sensors/gnss", self.uuv_gnss.sample(uuv.state)))
        if s["uuv/sensors/mbes"].due(now):
            out.append(Output("uuv/sensors/mbes", self.mbes.sample(uuv.state, w)))

    def _usv_sensors(self, out: list[Output], now: int, t: float) -> None:
        s, w = self.sensor_schedules, self.world
        usv = w.usv
        if s["usv/sensors/gnss"].due(now):
            out.append(Output("usv/sensors/gnss", self.usv_gnss.sample(usv.state)))
        if s["usv/sensors/ahrs"].due(now):
            st = usv.state
            gamma = self.true_north["usv"].convergence(float(st.position[0]), float(st.position[1]))
            out.append(Output("usv/sensors/ahrs", self.usv_ahrs.sample(st, t, gamma)))

    def flush_truth(self) -> list[Output]:
        """The ground truth buffered since the last series (every physics step), one message per vehicle."""
        series = ((v, buf.flush()) for v, buf in self.truth.items())
        return [Output(f"sim/truth/{v}", msg) for v, msg in series if msg is not None]

    def energy(self) -> list[Output]:
        """Each vehicle's energy used so far (services/sim/energy.py), one message per vehicle (none if this
        step's are out already)."""
        w = self.world
        if self._energy_ns == w.time_ns:
            return []
        self._energy_ns = w.time_ns
        return [Output("sim/energy/uuv", w.uuv_energy.message()), Output("sim/energy/usv", w.usv_energy.message())]

    def close(self) -> None:
        self.world.close()
