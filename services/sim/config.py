"""Simulator configuration ([nodes.sim.config]); every physical constant lives here.

Thrust limits (N, per thruster, at setpoint +-1):
  UUV  port/starboard surge 20 N each, heave 15 N (positive heave pushes DOWN, +z body)
  USV  port/starboard 150 N each
Survey area (map NED, metres): the default terrain spans north/east -100..900 and the
mission area with full MBES coverage is north 0..800, east 0..800; the UUV starts at
(0, 0) on the surface.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, ValidationInfo, model_validator

from coopnav.config import CastPoints, StrictModel
from coopnav.vehicles import UsvGeometry, UuvGeometry

Vec3 = tuple[float, float, float]


class TerrainConfig(StrictModel):
    source: Literal["topobathy", "gebco", "flat", "grid"] = "topobathy"
    gebco_path: str = ""  # NetCDF with lat/lon/elevation (source = "gebco")
    # source = "grid": your own bathymetry at its true scale, a metric grid (GeoTIFF .tif, ESRI ASCII .asc,
    # NetCDF/GMT .nc/.grd with x, y, z); the terrain square (size_m, cell_m, origin_*) is resampled from it.
    grid_path: str = ""
    grid_values: Literal["elevation", "depth"] = "elevation"  # elevation: negative below the surface (GMT, GEBCO)
    # Grid coordinates (easting, northing, m) of the map origin; None: the terrain square's SW corner
    # falls on the grid's south-west sample.
    grid_origin_m: tuple[float, float] | None = None
    # crop of the source grid in source cells: first row, first column, rows, columns (0 = to the end)
    crop: tuple[int, int, int, int] = (3, 12, 24, 24)
    size_m: float = Field(1000.0, gt=0, description="side of the square terrain, m")
    origin_north_m: float = -100.0  # map position of the terrain's south-west corner, m
    origin_east_m: float = -100.0
    cell_m: float = Field(2.0, gt=0.1, description="heightfield cell, m")
    depth_range_m: tuple[float, float] = (
        40.0,
        150.0,
    )  # source relief rescaled to this range (m, positive down)
    flat_depth_m: float = Field(60.0, gt=0)  # source = "flat"
    # RMS of the added multibeam-scale detail, m; None: 1.5 m on the scaled sources, none on a survey grid
    fractal_amplitude_m: float | None = Field(None, ge=0)
    fractal_wavelengths_m: tuple[float, float] = (4.0, 60.0)  # band of the added detail (m)
    fractal_beta: float = Field(3.0, description="power-spectrum slope (k^-beta)")

    def map_origin_in_grid(self, x0: float, y0: float) -> tuple[float, float]:
        """Grid (easting, northing) of the map origin: grid_origin_m, else where it falls when the terrain
        square's south-west corner is put on the grid's south-west sample (x0, y0)."""
        if self.grid_origin_m is not None:
            return float(self.grid_origin_m[0]), float(self.grid_origin_m[1])
        return x0 - self.origin_east_m, y0 - self.origin_north_m

    def fractal_rms_m(self) -> float:
        if self.fractal_amplitude_m is not None:
            return self.fractal_amplitude_m
        return 0.0 if self.source == "grid" else 1.5

    @model_validator(mode="after")
    def _source_file_usable(self, info: ValidationInfo):
        if self.source == "gebco" and not Path(self.gebco_path).is_file():
            raise ValueError(f"GEBCO file {self.gebco_path!r} not found")
        if self.source == "grid":
            from services.sim.grid_origin import check_scenario_frame
            from services.sim.terrain import TerrainError, grid_depth  # reads the file: here so a bad grid
            # stops `coopnav up` before anything starts

            if not self.grid_path:
                raise ValueError("source = 'grid' needs grid_path")
            meta = (info.context or {}).get("scenario")  # the scenario's [scenario], in build_config
            try:
                grid_depth(self, int(round(self.size_m / self.cell_m)) + 1)
                if meta is not None:  # the GNSS fixes' frame must be where the grid's CRS puts the map
                    check_scenario_frame(self, meta)
            except TerrainError as e:
                raise ValueError(str(e)) from None
        return self


class VehiclePower(StrictModel):
    """A vehicle's electrical power (services/sim/energy.py): its thrusters by actuator-disk theory, plus a
    constant hotel load, drawn from its battery. Reported on sim/energy/<vehicle> and by its battery monitor
    (<vehicle>/sensors/battery); nothing in the dynamics depends on it until the charge reaches the cut-off
    (cutoff_pct): from then on the vehicle is dark, its thrusters, sensors and modem off. UuvPower and UsvPower give the
    defaults, so that one field can be overridden alone."""

    propeller_diameter_m: float = Field(gt=0, le=2, description="each thruster's propeller diameter, m")
    efficiency: float = Field(gt=0, le=1, description="ideal (actuator-disk) power / electrical power: the "
                              "motor's, controller's and real propeller's losses (-)")
    hotel_power_w: float = Field(ge=0, description="everything but propulsion: computers, sensors, modem, W")
    battery_wh: float = Field(gt=0, description="the pack's capacity (<vehicle>/sensors/battery), Wh")
    battery_full_v: float = Field(gt=0, description="pack voltage when full, V")
    battery_empty_v: float = Field(gt=0, description="pack voltage when empty (linear in the charge between), V")
    cutoff_pct: float = Field(0.0, ge=0, lt=100, description="the battery management system's cut-off: at this "
                              "charge it disconnects the pack and the vehicle goes dark (thrusters, computers, "
                              "sensors, modem) for the rest of the run; 0: when empty, %")

    @model_validator(mode="after")
    def _full_above_empty(self):
        if self.battery_full_v <= self.battery_empty_v:
            raise ValueError(f"battery_full_v {self.battery_full_v:g} must be above battery_empty_v "
                             f"{self.battery_empty_v:g}")
        return self


class UuvPower(VehiclePower):
    """SPARUS II-like: ~0.1 m propellers; hotel: computer, DVL, multibeam, AHRS, modem (~60 W); a 1.4 kWh
    Li-ion pack (7S: 29.4 V full, 21 V empty), 8-10 h at survey speed."""

    propeller_diameter_m: float = Field(0.1, gt=0, le=2)
    efficiency: float = Field(0.4, gt=0, le=1)
    hotel_power_w: float = Field(60.0, ge=0)
    battery_wh: float = Field(1400.0, gt=0)
    battery_full_v: float = Field(29.4, gt=0)
    battery_empty_v: float = Field(21.0, gt=0)


class UsvPower(VehiclePower):
    """WAM-V 16-like with electric outboards: 0.25 m propellers (150 N bollard ~ 0.37 kW each); hotel: computer,
    radio, GNSS, AHRS, USBL and modem (~150 W); a 5 kWh pack (13S: 54.6 V full, 39 V empty)."""

    propeller_diameter_m: float = Field(0.25, gt=0, le=2)
    efficiency: float = Field(0.5, gt=0, le=1)
    hotel_power_w: float = Field(150.0, ge=0)
    battery_wh: float = Field(5000.0, gt=0)
    battery_full_v: float = Field(54.6, gt=0)
    battery_empty_v: float = Field(39.0, gt=0)


class UuvDynamics(StrictModel):
    buoyancy_margin: float = Field(0.006, gt=0, description="(B - W) / W when fully submerged (-)")
    cob_m: Vec3 = (0.0, 0.0, -0.02)  # centre of buoyancy in the body frame (above the CoM), m
    inertia_kgm2: Vec3 = (0.35, 11.3, 11.3)
    added_mass_kg: Vec3 = (5.0, 68.0, 68.0)  # surge, sway, heave
    added_inertia_kgm2: Vec3 = (0.05, 14.5, 14.5)
    drag_linear: Vec3 = (3.0, 30.0, 30.0)  # N/(m/s), body axes
    drag_quadratic: Vec3 = (12.0, 150.0, 150.0)  # N/(m/s)^2
    angular_drag_linear: Vec3 = (1.0, 8.0, 5.0)  # N m/(rad/s)
    angular_drag_quadratic: Vec3 = (0.5, 15.0, 10.0)  # N m/(rad/s)^2
    max_thrust_n: Vec3 = (20.0, 20.0, 15.0)  # port surge, starboard surge, heave (N)
    thruster_tau_s: float = Field(0.15, gt=0, description="first-order thruster lag, s")
    reverse_efficiency: float = Field(0.8, gt=0, le=1)  # reverse thrust fraction of forward (-)
    thruster_positions_m: tuple[Vec3, Vec3, Vec3] = ((-0.7, -0.15, 0.0), (-0.7, 0.15, 0.0), (0.0, 0.0, 0.0))
    power: UuvPower = Field(default_factory=UuvPower)


class UsvDynamics(StrictModel):
    waterplane_area_m2: float = Field(1.0, gt=0)  # effective, both hulls (sets the draft)
    float_points_m: tuple[float, float] = (1.8, 1.0)  # +-x, +-y of the 4 buoyancy points, m
    inertia_kgm2: Vec3 = (75.0, 300.0, 330.0)
    added_mass_kg: Vec3 = (15.0, 80.0, 100.0)
    added_inertia_kgm2: Vec3 = (10.0, 60.0, 60.0)
    drag_linear: Vec3 = (50.0, 200.0, 1400.0)  # heave term damps the hydrostatic spring
    drag_quadratic: Vec3 = (40.0, 300.0, 300.0)
    angular_drag_linear: Vec3 = (600.0, 1500.0, 150.0)
    angular_drag_quadratic: Vec3 = (100.0, 300.0, 300.0)
    max_thrust_n: tuple[float, float] = (150.0, 150.0)
    thruster_tau_s: float = Field(0.3, gt=0)
    reverse_efficiency: float = Field(0.8, gt=0, le=1)
    thruster_positions_m: tuple[Vec3, Vec3] = ((-2.2, -1.0, 0.3), (-2.2, 1.0, 0.3))
    power: UsvPower = Field(default_factory=UsvPower)
    disturbance_std_n: float = Field(10.0, ge=0, description="wind/wave surge/sway force, 1-sigma, N")
    disturbance_tau_s: float = Field(8.0, gt=0)


class WaveConfig(StrictModel):
    """The sea state (services/sim/waves.py): a JONSWAP spectrum the USV floats on; calm by default (the paper's)."""

    significant_height_m: float = Field(0.0, ge=0.0, le=8.0, description="Hs = 4 sqrt(m0), m (0: a calm sea)")
    peak_period_s: float = Field(5.0, gt=1.0, le=25.0, description="period of the spectrum's peak, s")
    direction_deg: float = Field(0.0, ge=-360.0, le=360.0, description="where the waves travel towards, deg from "
                                 "map north, clockwise")
    spreading_deg: float = Field(30.0, ge=0.0, le=90.0, description="components' directions within +/- this of the "
                                 "mean, deg (0: long-crested)")
    gamma: float = Field(3.3, ge=1.0, le=7.0, description="JONSWAP peak enhancement (1: Pierson-Moskowitz)")
    components: int = Field(32, ge=1, le=256, description="wave components summed")


class CurrentConfig(StrictModel):
    mean_mps: Vec3 = (0.05, 0.03, 0.0)  # map NED, m/s
    variation_mps: float = Field(0.02, ge=0)  # amplitude of the slow horizontal variation, m/s
    period_s: float = Field(900.0, gt=0)
    # The DVL's water-track layer moves with the current at the vehicle plus this offset (shear,
    # internal waves): first-order Gauss-Markov, per horizontal axis.
    layer_offset_std_mps: float = Field(0.005, ge=0)
    layer_offset_tau_s: float = Field(300.0, gt=0)


class VehicleStart(StrictModel):
    north_m: float = 0.0
    east_m: float = 0.0
    yaw_rad: float = 0.0
    # UUV only: start submerged with its centre of mass at this depth (m, map down); 0 = floating
    # at the surface (the paper's mission starts there). The USV always floats.
    depth_m: float = Field(0.0, ge=0.0)


class SensorRates(StrictModel):
    uuv_ahrs_hz: float = Field(20.0, gt=0)
    uuv_dvl_hz: float = Field(5.0, gt=0)
    uuv_depth_hz: float = Field(5.0, gt=0)
    uuv_gnss_hz: float = Field(1.0, gt=0)
    uuv_mbes_hz: float = Field(5.0, gt=0)
    usv_gnss_hz: float = Field(5.0, gt=0)
    usv_ahrs_hz: float = Field(10.0, gt=0)
    usbl_hz: float = Field(1.0, gt=0)
    uuv_battery_hz: float = Field(1.0, gt=0)
    usv_battery_hz: float = Field(1.0, gt=0)
    tf_hz: float = Field(10.0, gt=0)
    # Consumers also take sim time from every simulator sample's stamp (coopnav/node.py),
    # so the clock only has to tick for nodes that get nothing else from the simulator.
    clock_hz: float = Field(10.0, gt=0)
    # Ground truth holds every physics step; it is published in series at this rate (one
    # message per vehicle per period), since per-message cost dominates at --speed max.
    truth_hz: float = Field(10.0, gt=0)
    energy_hz: float = Field(1.0, gt=0, description="sim/energy/<vehicle> (the vehicles' energy used so far), Hz")


class SensorModels(StrictModel):
    dvl_beam_angle_rad: float = Field(0.5236, gt=0, lt=1.5)  # Janus angle from the DVL z axis (30 deg)
    dvl_max_range_m: float = Field(120.0, gt=0)
    dvl_min_range_m: float = Field(0.3, ge=0)
    dvl_water_track: bool = True  # also measure the velocity relative to the water (DvlSample v2)
    # Water track needs its layer (out to this far along the beams) in the water: every beam's seafloor beyond it.
    dvl_water_layer_far_m: float = Field(8.0, gt=0)
    mbes_beams: int = Field(256, ge=2, le=4096)
    mbes_half_fov_rad: float = Field(1.0472, gt=0, lt=1.5)  # +-60 deg
    mbes_max_range_m: float = Field(250.0, gt=0)
    mbes_range_std_m: float = Field(0.05, ge=0)
    mbes_angle_std_rad: float = Field(0.001, ge=0)
    sound_speed_mps: float = Field(1500.0, gt=0)
    usbl_turnaround_s: float = Field(0.0, ge=0)  # transponder reply latency, s
    usbl_timing: Literal["instant", "acoustic"] = Field(
        "instant", description="instant: a ping's geometry is the ping time's (the paper's); acoustic: each leg takes "
        "its time while both vehicles move, and the reply's direction is measured in the attitude at its arrival "
        "(services/sim/sensors/usbl.py)",
    )
    usbl_sound_speed_profile: CastPoints = Field(
        None, description="(depth m, sound speed m/s) of the water the USBL's pings travel through: their "
        "straight-ray travel time (coopnav.acoustic.sound_speed); None = sound_speed_mps everywhere",
    )
    usbl_assumed_sound_speed_mps: float | None = Field(
        None, gt=0, description="the speed the USBL turns its travel time into a slant range with, m/s; None = "
        "the true harmonic mean over each ping's path (a USBL given the right cast: ranges exact but for noise)",
    )
    usbl_misalignment_rpy_rad: Vec3 = Field(
        (0.0, 0.0, 0.0), description="the transceiver's mounting error: its true frame is the mount's "
        "(UsvGeometry.usbl_transceiver.rpy_rad, which the USBL processing believes) turned by these roll, pitch, yaw "
        "about its own axes, rad; what a calibration leaves (0.05-0.2 deg) or an uncalibrated install has (1-3 deg)",
    )
    usbl_misalignment_std_rad: float = Field(
        0.0, ge=0, le=0.2, description="1-sigma per axis of a mounting error drawn once per run from its own stream "
        "and added to usbl_misalignment_rpy_rad, rad",
    )
    usv_ahrs_yaw_drift: bool = False  # USV heading is GNSS-aided (no drift) unless true
    # A gyro bias is what makes an unaided AHRS heading drift; true puts the same yaw-rate bias
    # into the angular-rate output, so the drift is not observable by integrating the rate.
    # Off by default for now: the published results (and the EKF's tuning) assume a bias-free
    # rate output, which makes INS and submap matching optimistic (README, Table 5 caveat).
    ahrs_rate_bias_matches_drift: bool = False
    # The paper's Table 1 gives the accelerometer white noise only, so by default it has no bias: an INS
    # then carries the velocity through a dive without bottom lock nearly unharmed. A real AHRS-grade
    # accelerometer has a few mg (~0.01-0.05 m/s^2) of bias: this is its 1-sigma per axis (sensor frame),
    # drawn once per run from its own stream (the other noise is unchanged). UUV only.
    ahrs_accel_bias_std_mps2: float = Field(0.0, ge=0, le=1.0)

    @model_validator(mode="after")
    def _small_misalignment(self) -> SensorModels:
        if not all(math.isfinite(a) and abs(a) <= 0.2 for a in self.usbl_misalignment_rpy_rad):
            raise ValueError(f"usbl_misalignment_rpy_rad {list(self.usbl_misalignment_rpy_rad)}: each angle must be "
                             "finite and within +-0.2 rad (a mounting error, not a mount: set the mount's rpy_rad)")
        return self


def parse_speed(text: str) -> float | None:
    """None for "max", else a positive real-time factor; ValueError otherwise."""
    if str(text).strip().lower() == "max":
        return None
    try:
        factor = float(text)
    except ValueError:
        factor = float("nan")
    if not factor > 0 or factor == float("inf"):
        raise ValueError(f'speed {text!r}: expected "max" or a positive real-time factor')
    return factor


class SimConfig(StrictModel):
    physics_hz: float = Field(50.0, gt=0, le=1000)
    speed: str | float = ""  # "" = scenario.speed; "max" or a real-time factor
    duration_s: float = Field(0.0, ge=0)  # 0 = scenario.duration_s
    # With scenario.end_on_mission_complete the run ends this long (sim time) after the control step
    # that reached the last mission item (uuv/autopilot/status mission_complete_ns), or that found the UUV
    # home on the surface after a return (home_reached_ns): a data time, so
    # every run of a seed ends at the same step. It must exceed the time the status can take to reach
    # the simulator (the autopilot's status period, 1 s, plus the lock-step lag).
    end_after_mission_complete_s: float = Field(5.0, gt=0, le=30)
    wait_for: list[str] = Field(default_factory=list)  # node ids alive before the clock starts
    # Liveliness tokens (sys/alive/<name>) that must also be up before the clock starts, not lock-step
    # nodes: `coopnav up` starts the simulator with the other nodes and declares "supervisor" once the
    # mission is uploaded, so the physics is built while they start.
    start_after: list[str] = Field(default_factory=list)
    wait_for_timeout_s: float = Field(60.0, gt=0)  # wall time
    lockstep_max_lag_s: float = Field(1.0, gt=0)
    lockstep_every_steps: int = Field(1, ge=1)
    lockstep_exclude: list[str] = Field(default_factory=lambda: ["router"])  # alive nodes never waited for
    lockstep_departed_wait_s: float = Field(
        30.0, ge=0, description="wall seconds the clock still waits for a lock-step node that left the bus (a "
        "crash, a frozen process) to come back, before it runs on without it (0: not at all)",
    )
    command_timeout_s: float = Field(1.0, gt=0)
    # Deterministic actuation (services/sim/actuation.py): a stamped command acts from
    # sample_ns + actuation_delay_s (the vehicles' actuation latency), or later while the
    # commander's input streams have not passed its sample time yet.
    actuation_delay_s: float = Field(0.1, ge=0, description="command sample time -> thrust, s (sim)")
    command_arm_s: float = Field(3.0, ge=0, description="commands act from this sim time on, s (every commander's first command must be sampled by then; 0 = from first sample + command_startup_s)")
    command_startup_s: float = Field(2.0, ge=0, description="a commander re-armed after it went away: its commands count from its first sample + this, s")
    command_wait_s: float = Field(10.0, gt=0, description="longest wall-clock wait for a due command, s (a loaded machine can stall a commander for seconds; a dead one is seen by liveliness)")
    commanders: dict[str, str] = Field(
        default_factory=lambda: {"uuv": "uuv_autopilot", "usv": "usv_follower"},
        description="node id (liveliness sys/alive/<id>) commanding each vehicle",
    )
    command_inputs: dict[str, list[str]] = Field(
        default_factory=lambda: {
            "uuv": ["uuv/sensors/ahrs", "uuv/sensors/dvl", "uuv/sensors/depth", "uuv/sensors/gnss",
                    "uuv/sensors/mbes"],
            "usv": ["usv/sensors/gnss", "usv/sensors/ahrs"],
        },  # fmt: skip
        description="sensor keys each vehicle's command pipeline merges in time order",
    )
    export_dir: str = ""  # terrain.npz written here ("" = no export)
    terrain: TerrainConfig = Field(default_factory=TerrainConfig)
    uuv_geometry: UuvGeometry = Field(default_factory=UuvGeometry)
    usv_geometry: UsvGeometry = Field(default_factory=UsvGeometry)
    uuv: UuvDynamics = Field(default_factory=UuvDynamics)
    usv: UsvDynamics = Field(default_factory=UsvDynamics)
    current: CurrentConfig = Field(default_factory=CurrentConfig)
    waves: WaveConfig = Field(default_factory=WaveConfig)
    uuv_start: VehicleStart = Field(default_factory=VehicleStart)
    usv_start: VehicleStart = Field(default_factory=lambda: VehicleStart(north_m=-8.0, east_m=-8.0))
    rates: SensorRates = Field(default_factory=SensorRates)
    sensors: SensorModels = Field(default_factory=SensorModels)
    noise: dict[str, dict[str, float]] = Field(default_factory=dict)  # overrides of the Table-1 profile
    scene_grid_m: float = Field(12.0, gt=0)  # terrain mesh spacing in the Foxglove scene, m

    @model_validator(mode="after")
    def _lag_exceeds_the_status_period(self):
        from coopnav.node import STATUS_PERIOD_NS  # nodes report progress this often (processed sim time)

        period_s = STATUS_PERIOD_NS * 1e-9
        if self.lockstep_max_lag_s <= period_s:
            raise ValueError(f"lockstep_max_lag_s = {self.lockstep_max_lag_s:g} must exceed the nodes' status "
                             f"period ({period_s:g} s of sim time): below it nearly every wait lasts until a "
                             "node's idle report")  # fmt: skip
        return self

    @model_validator(mode="before")
    @classmethod
    def _water_from_the_scenario(cls, data: Any, info: ValidationInfo) -> Any:
        """The USBL's pings cross scenario.sound_speed_profile unless sensors.usbl_sound_speed_profile is set."""
        water = getattr((info.context or {}).get("scenario"), "sound_speed_profile", None)
        if water is None or not isinstance(data, dict):
            return data
        sensors = data.get("sensors")
        if sensors is None or isinstance(sensors, dict):
            data = {**data, "sensors": {"usbl_sound_speed_profile": water, **(sensors or {})}}
        return data

    @model_validator(mode="after")
    def _usv_floats(self):
        if self.usv_start.depth_m != 0.0:
            raise ValueError("usv_start.depth_m must be 0: the USV floats (only the UUV can start submerged)")
        return self

    @model_validator(mode="after")
    def _speed_is_valid(self, info: ValidationInfo):
        meta = (info.context or {}).get("scenario")
        parse_speed(self.speed or (meta.speed if meta is not None else "max"))
        return self
