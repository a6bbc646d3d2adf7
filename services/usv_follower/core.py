"""USV follower core: trail the UUV at a standoff using its USBL fixes (no I/O).

States:
  wait    no fix yet: hold the start position
  follow  line-of-sight guidance towards the predicted UUV position; speed =
          UUV speed along the line of sight + approach_gain * (distance - standoff),
          slew-limited, so the USV closes in smoothly and settles at the standoff
  seek    no fresh fix, but a newer uuv_status (the UUV's own estimate, sent over the modem every
          ~10 s, no older than status_timeout_s): the same guidance towards where the UUV reports
          itself, dead-reckoned on along its heading. It brings a USV that started or fell beyond
          USBL range (300 m; the modem reaches 1-2 km) back into it, where fixes resume
  hold    fixes stopped (older than fix_timeout_s) and no usable status: station-keep where it was
  station with a station (station_m, or one a GCS sent: MAV_CMD_DO_REPOSITION), while the UUV (its fix, or
          its status when seeking) is within station_range_m of that point: keep station there instead of
          following (a survey box the USBL reaches from one point: the USV sails only to hold it);
          following again beyond it
Thrusters: [port, starboard] in [-1, 1] (ThrusterCommand on usv/cmd/thrusters).
The USV's own pose comes from its GNSS (position, velocity by differencing) and AHRS (heading).
Fix ages are measured at the fix horizon (`control(t, fix_horizon_s)`): the event-driven shell
(stepper.py) only hands over fixes pinged fix_age_s before t, so "fresh" means fresh there.
"""

from __future__ import annotations

import math

from coopnav import telemetry
from coopnav.control import Pid, heading_error, mix_differential, slew

from .config import FollowerConfig
from .tracker import Fix, Reported, UuvTrack

VEL_TAU_S = 1.0  # low-pass of the GNSS-differenced velocity
ODOMETER_STEP_M = 1.0  # distance is counted in >= 1 m steps so GNSS noise does not accumulate
STATION_REENTRY = 0.9  # back to the station once the UUV is within this share of station_range_m again


class FollowerCore:
    def __init__(self, cfg: FollowerConfig):
        self.cfg = cfg
        self.track = UuvTrack()
        self.speed_pid = Pid.of(cfg.speed)
        self.heading_pid = Pid.of(cfg.heading)
        self.armed = cfg.auto_arm
        self.state = "wait"
        self.pos: tuple[float, float] | None = None
        self.pos_t: float | None = None
        self.vel = (0.0, 0.0)
        self.yaw: float | None = None
        self.yaw_rate = 0.0
        self.attitude = (0.0, 0.0)
        self.speed_sp = 0.0
        self.hold_ne: tuple[float, float] | None = None
        self.time_in_range_s = 0.0
        self.time_total_s = 0.0
        self.distance_sailed_m = 0.0
        self._odo_anchor: tuple[float, float] | None = None
        self.last_t: float | None = None
        self.reported: Reported | None = None  # the UUV's latest own estimate (uuv_status packet)
        self.target_ne: tuple[float, float] | None = None  # where the last control step steered to (map, m)
        self.station: tuple[float, float] | None = cfg.station_m  # where to keep station (map, m); a GCS moves it
        self.left_station = False  # the UUV went beyond station_range_m of the station
        self.rejected_inputs = 0
        self.battery = None  # the latest usv/sensors/battery sample (BatterySample): MAVLink telemetry only

    # ------------------------------------------------------------------ inputs

    def retune(self) -> None:
        """The gains from the config again (a ground station set one: MAVLink parameters), integrators kept."""
        self.speed_pid.retune(self.cfg.speed)
        self.heading_pid.retune(self.cfg.heading)
    def on_gnss(self, t_s: float, north: float, east: float, valid: bool = True) -> None:
        if not (valid and math.isfinite(north) and math.isfinite(east)):
            self.rejected_inputs += 1
            return
        if self.pos is not None and self.pos_t is not None and t_s > self.pos_t:
            dt = t_s - self.pos_t
            raw = ((north - self.pos[0]) / dt, (east - self.pos[1]) / dt)
            a = dt / (VEL_TAU_S + dt)
            self.vel = (self.vel[0] + a * (raw[0] - self.vel[0]), self.vel[1] + a * (raw[1] - self.vel[1]))
        self.pos, self.pos_t = (north, east), t_s
        if self._odo_anchor is None:
            self._odo_anchor = self.pos
        step = math.dist(self._odo_anchor, self.pos)
        if step >= ODOMETER_STEP_M:
            self.distance_sailed_m += step
            self._odo_anchor = self.pos

    def on_ahrs(self, yaw: float, yaw_rate: float, roll: float = 0.0, pitch: float = 0.0) -> None:
        if math.isfinite(yaw) and math.isfinite(yaw_rate):
            self.yaw, self.yaw_rate, self.attitude = yaw, yaw_rate, (roll, pitch)
        else:
            self.rejected_inputs += 1

    def on_battery(self, sample) -> None:
        if telemetry.battery_usable(sample):
            self.battery = sample
        else:
            self.rejected_inputs += 1

    def on_fix(self, fix: Fix) -> None:
        if not self.track.add(fix):
            self.rejected_inputs += 1

    def on_status(self, delivered_s: float, status) -> None:
        """A uuv_status packet (coopnav.uuv_status.UuvStatus) delivered at delivered_s."""
        r = Reported.from_status(delivered_s, status)
        fields = (r.t_s, r.north, r.east, r.heading_rad, r.speed_mps)
        if not all(math.isfinite(v) for v in fields) or (self.reported and r.t_s <= self.reported.t_s):
            self.rejected_inputs += 1  # garbled, or older than the one held (reordered on the link)
            return
        self.reported = r

    # ------------------------------------------------------------------ control
    def slant_range(self) -> float:
        f = self.track.last
        return f.slant_range_m if f else math.nan

    def horizontal_range(self) -> float:
        f = self.track.last
        if f is None or self.pos is None:
            return math.nan
        return math.hypot(f.north - self.pos[0], f.east - self.pos[1])

    def target_range(self) -> float:
        """Horizontal range to the position the last control step steered to (NaN: none)."""
        if self.target_ne is None or self.pos is None:
            return math.nan
        return math.hypot(self.target_ne[0] - self.pos[0], self.target_ne[1] - self.pos[1])

    def _account(self, fix_ref_s: float, dt: float) -> None:
        self.time_total_s += dt
        f = self.track.last
        if f and self.track.age(fix_ref_s) <= self.cfg.in_range_fix_age_s and f.slant_range_m <= self.cfg.max_range_m:
            self.time_in_range_s += dt

    def control(self, t_s: float, fix_horizon_s: float | None = None) -> list[float]:
        """Setpoints at t_s; fix ages are taken at fix_horizon_s (default t_s)."""
        cfg = self.cfg
        fix_ref = t_s if fix_horizon_s is None else fix_horizon_s
        dt = cfg.control_period_s if self.last_t is None else max(1e-3, t_s - self.last_t)
        if self.last_t is not None:
            self._account(fix_ref, dt)
        self.last_t = t_s
        if self.pos is None or self.yaw is None or not self.armed:
            self.speed_sp = 0.0
            return [0.0, 0.0]
        age = self.track.age(fix_ref)
        if age <= cfg.fix_timeout_s:
            self.state, self.hold_ne = "follow", None
        elif self._status_usable(fix_ref):
            self.state, self.hold_ne = "seek", None
        else:
            self._enter("wait" if self.track.last is None else "hold")
        if self.state in ("follow", "seek"):
            track, horizon = (self.track, cfg.max_prediction_s) if self.state == "follow" else (
                self.reported, cfg.status_timeout_s)  # fmt: skip
            uuv = track.predict(t_s, horizon)
            if self._station_covers(uuv):
                self.state = "station"
                self.target_ne = self.station
                course, speed = self._station_keep(self.station)
            else:
                self.target_ne, velocity = self._beside(uuv, track.velocity(), t_s)
                course, speed = self._pursue(self.target_ne, velocity)
        else:
            self.target_ne = None
            course, speed = self._station_keep(self.hold_ne)
        self.speed_sp = slew(self.speed_sp, speed, cfg.max_accel_mps2, dt)
        if course is None:
            self.heading_pid.reset()
            yaw_cmd = 0.0
        else:
            yaw_cmd = self.heading_pid.step(heading_error(course, self.yaw), dt, rate=self.yaw_rate)
        along = self.vel[0] * math.cos(self.yaw) + self.vel[1] * math.sin(self.yaw)
        a, b = cfg.speed_ff
        surge = a * self.speed_sp + b * self.speed_sp**2 + self.speed_pid.step(self.speed_sp - along, dt)
        if self.speed_sp < 0.05 and course is None:
            self.speed_pid.reset()
            surge = 0.0
        return list(mix_differential(surge, yaw_cmd))

    def _enter(self, state: str) -> None:
        if self.state != state or self.hold_ne is None:
            self.hold_ne = self.pos
        self.state = state

    def _status_usable(self, fix_ref_s: float) -> bool:
        """A status newer than the last fix and no older than status_timeout_s (at the fix horizon)."""
        r, last = self.reported, self.track.last
        if not self.cfg.seek_on_status or r is None or fix_ref_s - r.t_s > self.cfg.status_timeout_s:
            return False
        return last is None or r.t_s > last.t_s

    def _beside(self, uuv: tuple[float, float], velocity: tuple[float, float], t_s: float):
        """The point to follow and its velocity: the UUV itself (when slower than 0.1 m/s too), or lateral_offset_m
        to starboard of its course, weaving between the sides with lateral_weave_period_s; or, with
        orbit_period_s, a point going round the UUV at |lateral_offset_m| (north at t = 0; until orbit_until_s if
        that is set)."""
        cfg = self.cfg
        vn, ve = velocity
        if cfg.orbit_period_s != 0 and (cfg.orbit_until_s == 0 or t_s < cfg.orbit_until_s):
            radius, w = abs(cfg.lateral_offset_m), 2 * math.pi / cfg.orbit_period_s  # w > 0: clockwise (N -> E)
            c, s = math.cos(w * t_s), math.sin(w * t_s)
            return (uuv[0] + radius * c, uuv[1] + radius * s), (vn - radius * w * s, ve + radius * w * c)
        speed = math.hypot(vn, ve)
        if cfg.lateral_offset_m == 0.0 or speed < 0.1:
            return uuv, velocity
        off, off_rate = cfg.lateral_offset_m, 0.0
        if cfg.lateral_weave_period_s > 0:
            w = 2 * math.pi / cfg.lateral_weave_period_s
            off, off_rate = off * math.sin(w * t_s), off * w * math.cos(w * t_s)
        sn, se = -ve / speed, vn / speed  # starboard of (vn, ve)
        return (uuv[0] + off * sn, uuv[1] + off * se), (vn + off_rate * sn, ve + off_rate * se)

    def _pursue(self, target: tuple[float, float], velocity: tuple[float, float]):
        """Course and speed towards a target moving at velocity (map, m and m/s): LOS at the standoff."""
        cfg = self.cfg
        dn, de = target[0] - self.pos[0], target[1] - self.pos[1]
        d = math.hypot(dn, de)
        bearing = math.atan2(de, dn)
        vn, ve = velocity
        v_away = (vn * dn + ve * de) / d if d > 1e-6 else 0.0
        speed = max(0.0, min(cfg.max_speed_mps, v_away + cfg.approach_gain * (d - cfg.standoff_m)))
        if d < cfg.standoff_m and speed < 0.2:
            return None, speed  # close and slow: don't spin on the spot to face the UUV
        return bearing, speed

    def set_station(self, station: tuple[float, float] | None) -> None:
        """Keep station at this map point (north, east, m) from the next control step; None: follow the UUV."""
        self.station, self.left_station = station, False

    def _station_covers(self, uuv: tuple[float, float]) -> bool:
        """Keep station rather than follow: the UUV within station_range_m of the station; once it has left,
        within STATION_REENTRY of that (no flapping between the two at the edge)."""
        station = self.station
        if station is None:
            return False
        d = math.hypot(uuv[0] - station[0], uuv[1] - station[1])
        limit = self.cfg.station_range_m * (STATION_REENTRY if self.left_station else 1.0)
        self.left_station = d > limit
        return not self.left_station

    def _station_keep(self, point: tuple[float, float]):
        """Back into hold_radius_m of point at a walking pace (drift inside it, thrusters off)."""
        hn, he = point
        dist = math.hypot(hn - self.pos[0], he - self.pos[1])
        if dist <= self.cfg.hold_radius_m:
            return None, 0.0
        return math.atan2(he - self.pos[1], hn - self.pos[0]), min(0.6, 0.05 * dist)

    def status(self, t_s: float) -> dict:
        age = self.track.age(t_s)
        return dict(
            state=self.state if self.armed else "disarmed", slant_range_m=self.slant_range(),
            horizontal_range_m=self.horizontal_range(), time_in_range_s=self.time_in_range_s,
            time_total_s=self.time_total_s, distance_sailed_m=self.distance_sailed_m,
            fix_age_s=age if math.isfinite(age) else -1.0,
            status_age_s=t_s - self.reported.t_s if self.reported else -1.0,
            target_range_m=self.target_range(),
        )  # fmt: skip
