"""Configuration of one uuv_nav instance (defaults: the paper's Table 2 where it applies).

Noise the EKF believes comes from each message's own std fields (the sensors report
their profile); only the AHRS yaw drift is not carried by a message and comes from
the scenario's sensor profile unless set here.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, PrivateAttr, ValidationInfo, field_validator, model_validator

from coopnav.acoustic.sound_speed import SoundSpeedProfile
from coopnav.config import CastPoints, StrictModel
from coopnav.profiles import profile
from coopnav.vehicles import UuvGeometry


class EkfConfig(StrictModel):
    use_accelerometer: bool = Field(True, description="predict velocity from the AHRS specific force")
    velocity_random_walk: float = Field(0.03, gt=0, description="unmodelled acceleration with the accelerometer, m/s^2/sqrt(Hz)")
    velocity_random_walk_no_accel: float = Field(0.2, gt=0, description="body-velocity process noise without it, m/s^2/sqrt(Hz)")
    attitude_random_walk: float = Field(
        1e-4, gt=0, description="attitude process noise beyond rate-sensor integration, rad/sqrt(s): small, so the AHRS "
        "yaw drift is observable as AHRS heading minus integrated rate (5e-3 hid it: low-cost INS ATE 14.6 m -> 3.6 m)"
    )
    angular_rate_random_walk: float = Field(0.05, gt=0, description="angular-rate process noise, rad/s^2/sqrt(Hz)")
    dvl_loss_velocity_random_walk: float | None = Field(
        None, gt=0, description="velocity process noise without bottom lock, m/s^2/sqrt(Hz); None: the same as with "
        "it (the accelerometer carries the velocity). Set it for an accelerometer whose bias the filter does not "
        "estimate: the simulator's, as the paper's Table 1, has none. It was 0.5, which threw the accelerometer away "
        "and left a dive without bottom lock 4.7 m off (INS ATE 4.75 -> 0.87 m over 1.5 km, r0c0, seed 7)"
    )
    yaw_drift_rps: float | None = Field(None, ge=0, description="AHRS yaw drift 1-sigma rate, rad/s (None: profile)")
    yaw_bias_random_walk: float = Field(1e-6, ge=0, description="AHRS yaw offset random walk, rad/sqrt(s)")
    min_velocity_std_mps: float = Field(1e-4, gt=0, description="floor on the DVL velocity noise, m/s")
    min_orientation_std_rad: float = Field(1e-4, gt=0)
    min_angular_velocity_std_rps: float = Field(1e-4, gt=0)
    min_depth_std_m: float = Field(0.01, gt=0)
    min_gnss_std_m: float = Field(0.01, gt=0)
    max_sample_age_s: float = Field(0.2, ge=0, description="older samples than the EKF time are dropped, s")
    align_timeout_s: float = Field(30.0, gt=0, description="start without GNSS after this long (dead reckoning from initial_position_m)")
    initial_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_position_std_m: float = Field(10.0, gt=0, description="position 1-sigma when aligned without GNSS, m")
    initial_velocity_std_mps: float = Field(0.5, gt=0)
    history_s: float = Field(180.0, gt=10, description="INS pose history kept for late fixes and MBES, s")
    water_track: bool = Field(
        True, description="fuse the DVL's water track (DvlSample v2) with the ocean current (north, east) as two more "
        "states: with bottom track or GNSS the current is learnt, without them the velocity stays measured "
        "(the paper scenarios turn it off: the paper's DVL has bottom track only)"
    )
    initial_current_std_mps: float = Field(0.3, gt=0, description="current 1-sigma per axis at alignment, m/s")
    current_random_walk: float = Field(
        1e-3, gt=0, description="current process noise, m/s/sqrt(s) (shear and tide: 0.01 m/s in 100 s)"
    )
    min_water_track_std_mps: float = Field(1e-3, gt=0, description="floor on the water-track velocity noise, m/s")
    accel_bias: bool = Field(
        False, description="estimate the accelerometer's bias (body frame) as three more states: learnt with bottom "
        "track or GNSS, it then keeps an unaided dive's velocity (the simulator's accelerometer, as the paper's "
        "Table 1, has none unless sim.sensors.ahrs_accel_bias_std_mps2 is set)"
    )
    initial_accel_bias_std_mps2: float = Field(0.05, gt=0, description="accelerometer bias 1-sigma per axis at alignment, m/s^2")
    accel_bias_random_walk: float = Field(
        1e-4, gt=0, description="accelerometer bias instability, m/s^2/sqrt(s) (0.006 m/s^2 in an hour)"
    )


class OdometryConfig(StrictModel):
    """The relative motion the pose graph's INS edges and the submaps use (odometry.py)."""

    source: Literal["auto", "dead_reckoning", "ekf"] = Field(
        "auto", description="EKF velocity and attitude integrated, or differences of EKF poses (clone covariance); "
        "auto: ekf for method ins (its keyframes are the filter's own poses), dead_reckoning otherwise"
    )
    velocity_correlation_s: float = Field(0.25, gt=0, description="time scale of the filtered velocity error, s")
    drift_horizon_s: float | None = Field(
        None, gt=0, description="yaw-drift-rate uncertainty spread over this interval, s (None: the submap duration)"
    )
    rotation_noise_scale: float = Field(1.0, gt=0, description="scales the rate sensor's angle random walk")


class SubmapConfig(StrictModel):
    assemble_duration_s: float = Field(60.0, gt=0, description="Table 2: submap assemble duration, s")
    trim_edge_fraction: float = Field(0.1, ge=0, lt=0.5, description="fraction of beams dropped at each swath edge")
    max_beam_angle_deg: float = Field(60.0, gt=0, le=90, description="beams beyond this angle from nadir dropped, deg")
    voxel_size_m: float = Field(0.5, gt=0, description="voxel filter of stored submap points, m")
    min_points: int = Field(200, ge=10, description="smaller submaps are not registered")
    max_stored_submaps: int = Field(2000, ge=2, description="older point sets are freed (keyframes stay)")


class RegistrationConfig(StrictModel):
    backend: Literal["gicp", "kiss_icp"] = "gicp"
    search_radius_m: float = Field(80.0, gt=0, description="Table 2: loop-closure search radius, m")
    voxel_size_m: float = Field(1.5, gt=0, description="Table 2: box filter before registration, m")
    max_iterations: int = Field(50, ge=1, description="Table 2: ICP iterations")
    num_neighbors: int = Field(30, ge=5, description="Table 2: kNN for normals/covariances")
    max_correspondence_m: float = Field(3.0, gt=0, description="correspondence distance, m")
    min_overlap: float = Field(0.3, ge=0, le=1, description="fraction of source points with a target point within overlap_distance_m")
    overlap_distance_m: float = Field(1.0, gt=0)
    max_residual_m: float = Field(0.6, gt=0, description="RMS point-to-plane residual of overlapping points, m")
    max_correction_m: float = Field(30.0, gt=0, description="larger corrections of the prior are rejected, m")
    gate_chi2: float = Field(22.46, gt=0, description="Mahalanobis gate of the correction against the graph (chi2 6 dof, 99.9 %)")
    information: Literal["hessian", "constant"] = "hessian"
    info_translation: float = Field(1.0, gt=0, description="Table 2: ICP info (constant mode), 1/m^2")
    info_rotation: float = Field(1.0, gt=0, description="Table 2: ICP info (constant mode), 1/rad^2")
    hessian: Literal["plane", "backend"] = Field("plane", description="point-to-plane Hessian at the solution, or the backend's (small_gicp H)")
    hessian_scale: float = Field(0.05, gt=0, description="scales the registration Hessian (correlated point errors)")
    floor_translation_std_m: float = Field(0.05, ge=0, description="added std of a registration (submap distortion), m")
    floor_rotation_std_rad: float = Field(0.002, ge=0, description="added std of a registration, rad")
    robust_kernel: Literal["cauchy", "huber", "none"] = "cauchy"
    robust_k: float = Field(1.0, gt=0, description="kernel width on the whitened error")
    max_candidates: int = Field(6, ge=1, description="nearest candidates tried per new submap")
    num_threads: int = Field(1, ge=1)


class GraphConfig(StrictModel):
    ins_information: Literal["ekf", "constant"] = "ekf"
    ins_info_translation: float = Field(0.3, gt=0, description="Table 2 (low-cost; high-cost 1): constant mode, 1/m^2")
    ins_info_rotation: float = Field(1.0, gt=0, description="Table 2 (low-cost; high-cost 10): constant mode, 1/rad^2")
    min_ins_translation_std_m: float = Field(1e-3, gt=0, description="floor of the INS edge std, m")
    min_ins_rotation_std_rad: float = Field(1e-5, gt=0)
    depth_factor: bool = Field(True, description="unary map-z factor at each keyframe from the EKF's depth estimate")
    min_depth_std_m: float = Field(0.02, gt=0, description="floor of that factor's 1-sigma, m")
    ahrs_heading_factor: bool = Field(
        True, description="AHRS yaw factor at each keyframe through a graph variable A = [yaw offset, drift rate]: the "
        "drift rate learnt over the mission corrects the early headings the loop closures tie the map to"
    )
    min_ahrs_heading_std_rad: float = Field(1e-4, gt=0, description="floor of that factor's 1-sigma, rad")
    ahrs_offset_segment_keyframes: int = Field(
        10, ge=1, description="keyframes per AHRS offset variable A(j); consecutive ones are joined by the drift "
        "model, so the graph stays a chain (one shared variable made every update touch the whole tree)"
    )
    ahrs_drift_rate_walk: float = Field(
        1e-8, ge=0, description="random walk of the AHRS drift rate between offset variables, rad/s/sqrt(s)"
    )
    usbl_information: Literal["fix", "constant"] = "fix"
    usbl_info_translation: float = Field(5.0, gt=0, description="Table 2: USBL info (constant mode), 1/m^2")
    usbl_gate_chi2: float = Field(16.27, gt=0, description="Mahalanobis gate of a fix (chi2 3 dof, 99.9 %)")
    usbl_gate_reopen: int = Field(5, ge=1, description="after this many consecutive gated fixes (or ranges) the next is accepted")
    usbl_range_scale: bool = Field(
        False, description="estimate the USBL's range scale (its sound-speed error) as a chain S(i) from fixes that "
        "carry their line of sight (usv_usbl.send_line_of_sight; others enter as plain fixes) (range_scale.py)",
    )
    usbl_range_scale_prior_std: float = Field(
        0.02, gt=0, lt=0.5, description="prior 1-sigma of that scale's error (0.02: the USBL's sound speed within +-30 m/s)"
    )
    usbl_range_scale_gradient_prior_std: float = Field(
        5e-4, gt=0, description="prior 1-sigma of its gradient with the transponder's depth, 1/m (a summer "
        "thermocline: ~2e-4)",
    )
    usbl_range_scale_walk: float = Field(
        1e-4, ge=0, description="random walk of the scale between its variables, 1/sqrt(s) (water that changes)"
    )
    usbl_range_scale_gradient_walk: float = Field(1e-6, ge=0, description="random walk of the gradient, 1/m/sqrt(s)")
    usbl_range_scale_segment_fixes: int = Field(
        10, ge=1, description="fixes per scale variable S(i), joined by the depth model and the walks"
    )
    usbl_mounting_error: bool = Field(
        False, description="estimate the USBL transceiver's mounting error (roll, pitch, yaw of its head) as a chain "
        "M(j) from fixes that carry the transceiver's attitude (usv_usbl.send_transceiver_attitude; others enter "
        "without it) (usbl_mounting.py)",
    )
    usbl_mounting_prior_std_rad: float = Field(
        0.02, gt=0, le=0.2, description="prior 1-sigma of the mounting error about each axis, rad (0.02: ~1.1 deg, "
        "an uncalibrated install)",
    )
    usbl_mounting_walk: float = Field(
        1e-6, ge=0, description="random walk of the mounting error between its variables, rad/sqrt(s) (a head that "
        "settles or is knocked)",
    )
    usbl_mounting_segment_fixes: int = Field(20, ge=1, description="fixes per mounting variable M(j)")
    owtt_gate_chi2: float = Field(10.83, gt=0, description="Mahalanobis gate of a one-way travel time range (chi2 1 dof, 99.9 %)")
    min_owtt_range_std_m: float = Field(0.01, gt=0, description="floor of a range's timing 1-sigma, m")
    owtt_robust_kernel: Literal["none", "huber", "cauchy"] = Field(
        "none", description="M-estimator on the ranges that pass the gate (late arrivals: reflections): none = "
        "Gaussian; huber = linear beyond owtt_robust_k sigma; cauchy = down-weights large residuals more",
    )
    owtt_robust_k: float = Field(1.345, gt=0, description="the kernel's threshold, in range sigmas")
    owtt_range_bias: bool = Field(
        False, description="estimate a range bias B(j) (the modems' clock offset times the sound speed) with the ranges"
    )
    owtt_bias_prior_std_m: float = Field(1.5, gt=0, description="prior 1-sigma of that bias (1 ms of clock offset), m")
    owtt_bias_walk: float = Field(1e-3, ge=0, description="random walk of the bias between its variables, m/sqrt(s)")
    owtt_bias_segment_ranges: int = Field(
        50, ge=1, description="ranges per bias variable B(j); consecutive ones are joined by the walk (a chain, as A(j))"
    )
    owtt_clock_drift: bool = Field(
        False, description="with owtt_range_bias: estimate the bias's rate too (the clocks' drift times the sound "
        "speed), as a chain C(i) = [bias m, rate m/s] instead of B(i) (range_clock.py)",
    )
    owtt_bias_rate_prior_std_mps: float = Field(
        1.5e-3, gt=0, description="prior 1-sigma of the bias rate (1 ppm of drift, a temperature-compensated crystal), m/s"
    )
    owtt_bias_rate_walk: float = Field(1e-6, ge=0, description="random walk of the bias rate, m/s/sqrt(s)")
    owtt_range_scale: bool = Field(
        False, description="estimate the ranges' scale (the sound speed the UUV believes against the water's) as a "
        "chain R(i) = [scale error at a depth, gradient with depth], as graph.usbl_range_scale does (range_scale.py); "
        "its prior, walks and segment are the usbl_range_scale_* values",
    )
    usbl_node_merge_s: float = Field(0.05, ge=0, description="a fix or range this close to a node attaches to it, s")
    usbl_max_age_s: float = Field(120.0, gt=0, description="fixes and ranges older than now - this are dropped, s")
    relinearize_threshold: float = Field(0.05, gt=0, description="iSAM2 relinearisation threshold (rad, m)")
    relinearize_skip: int = Field(10, ge=1, description="iSAM2 checks relinearisation every N updates")
    partial_relinearization_check: bool = Field(
        True, description="iSAM2 checks only the cliques an update touched (keeps the cost per keyframe flat)"
    )
    factorization: Literal["QR", "CHOLESKY"] = Field(
        "QR", description="iSAM2 elimination: QR stays solvable when edge information spans ~1e8 (an INS edge "
        "without bottom lock next to a DVL-aided one), where Cholesky raised IndeterminateSystem"
    )
    extra_update_iterations: int = Field(
        0, ge=0, description="Table 2 'update size' 1 (4): extra iSAM2 iterations after a non-adjacent factor (0 = one update)"
    )

    @model_validator(mode="after")
    def _clock_drift_needs_the_bias(self):
        if self.owtt_clock_drift and not self.owtt_range_bias:
            raise ValueError("owtt_clock_drift estimates the rate of the OWTT range bias: set owtt_range_bias = true too")
        return self


class OwttConfig(StrictModel):
    """One-way travel time ranges (owtt.py): what the UUV believes about its synchronized modem."""

    sound_speed_mps: float = Field(1500.0, gt=0, description="sound speed the ranges are computed with, m/s")
    sound_speed_profile: CastPoints = Field(
        None, description="[(depth m, speed m/s), ...] the ranges are computed with instead (the harmonic mean "
        "between the USV transducer's and the UUV's depths, coopnav.acoustic.sound_speed); None = sound_speed_mps",
    )
    toa_std_s: float = Field(2e-4, gt=0, description="believed 1-sigma of the travel time (both clocks), s")
    max_travel_s: float = Field(3.0, gt=0, description="longer travel times are refused (4.5 km at 1500 m/s), s")

    _profile: SoundSpeedProfile | None = PrivateAttr(None)

    @model_validator(mode="after")
    def _profile_is_one(self):
        # built once here (a bad profile stops in one line), used for every range
        self._profile = None if self.sound_speed_profile is None else SoundSpeedProfile(self.sound_speed_profile)
        return self

    @property
    def sound_speed_model(self) -> SoundSpeedProfile | None:
        """The profile, or None: the constant sound_speed_mps."""
        return self._profile


class CheckpointConfig(StrictModel):
    """The filter's state on disk, so a restarted process resumes where the old one was (checkpoint.py)."""

    period_s: float = Field(2.0, ge=0, description="sim seconds between checkpoints; 0 = none")
    max_gap_s: float = Field(10.0, gt=0, description="a checkpoint older than this at the first sample after a "
                             "restart is not used (the process aligns as at a start), sim s")  # fmt: skip


class NavConfig(StrictModel):
    method: Literal["ins", "terrain", "coop"] = "coop"
    # coop: what the acoustic link aids with: USBL fixes (the paper), one-way travel time ranges from the
    # USV's beacons (owtt), or both
    acoustic_aiding: Literal["usbl", "owtt", "both"] = "usbl"
    owtt: OwttConfig = Field(default_factory=OwttConfig)
    sensor_profile: str = Field("", description="profile the EKF believes; '' = the scenario's")
    ekf: EkfConfig = Field(default_factory=EkfConfig)
    odometry: OdometryConfig = Field(default_factory=OdometryConfig)
    submap: SubmapConfig = Field(default_factory=SubmapConfig)
    registration: RegistrationConfig = Field(default_factory=RegistrationConfig)
    graph: GraphConfig = Field(default_factory=GraphConfig)
    geometry: UuvGeometry = Field(default_factory=UuvGeometry)
    checkpoint: CheckpointConfig = Field(default_factory=CheckpointConfig)
    publish_submap_clouds: bool = True
    pose_rate_hz: float = Field(
        0.0, ge=0, description="NavPose on a grid of this rate in sample time (the first AHRS sample at or after "
        "each multiple of its period); 0 = one per AHRS sample (20 Hz), as the autopilot's source needs"
    )
    ordered_inputs: Literal["off", "sensors", "all", "delayed_link"] = Field(
        "sensors",
        description="merge inputs in time order: sensors (~0.2 s latency; fixes as they come), all (also waits for "
        "the link: bit-exact replays, ~1 s latency with fixes), off (arrival order), delayed_link (sensors in "
        "arrival order, each link delivery applied link_delay_s after its delivery time once the link's horizon "
        "has passed it: bit-exact without waiting for a later tick, for an estimate the autopilot steers by)",
    )
    link_delay_s: float = Field(
        1.0, gt=0, le=10,
        description="with ordered_inputs = delayed_link: sim time from a link delivery to the sensor sample it is "
        "applied at, s; above the lag of the link's horizon (its senders report every 0.25 s)",
    )

    @field_validator("sensor_profile")
    @classmethod
    def _profile_from_scenario(cls, v: str, info: ValidationInfo) -> str:
        if not v:
            meta = (info.context or {}).get("scenario")
            v = getattr(meta, "sensor_profile", "high-cost")
        profile(v)  # unknown names fail validation here
        return v

    def odometry_source(self) -> str:
        if self.odometry.source != "auto":
            return self.odometry.source
        return "ekf" if self.method == "ins" else "dead_reckoning"

    def yaw_drift_rps(self) -> float:
        if self.ekf.yaw_drift_rps is not None:
            return self.ekf.yaw_drift_rps
        return profile(self.sensor_profile).ahrs.yaw_drift_rps
