"""UUV low-level control: surge speed, heading and depth (or altitude) PIDs -> 3 thrusters.

Thrusters (ThrusterCommand on uuv/cmd/thrusters): [port surge, starboard surge, heave],
each in [-1, 1]; positive heave pushes the vehicle down. Heading is steered by the
surge differential; the course from guidance is turned into a heading by removing the
measured drift angle (over-ground velocity from the navigation), which cancels the
cross-track offset a steady current would otherwise cause.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from coopnav.control import Pid, heading_error, mix_differential, slew
from coopnav.geometry import wrap_angle

from .config import AutopilotConfig

MAX_DRIFT_RAD = math.radians(25)
SURFACED_M = 0.5  # shallower than this the vehicle is on the surface: surfacing stops pushing up
SEARCH_STEP_M = 5.0  # altitude mode before the first bottom lock: aim this far below the current depth


@dataclass
class NavState:
    """The navigation estimate the autopilot steers by (map NED, body FRD)."""

    t_s: float
    north: float
    east: float
    depth: float
    roll: float
    pitch: float
    yaw: float
    u: float  # body-frame velocity over ground, m/s
    v: float
    w: float
    r: float  # yaw rate, rad/s
    current: tuple[float, float] | None = None  # the estimated ocean current (north, east, m/s; None: no estimate)


class UuvController:
    def __init__(self, cfg: AutopilotConfig):
        self.cfg = cfg
        self.speed_pid = Pid.of(cfg.speed)
        self.heading_pid = Pid.of(cfg.heading)
        self.depth_pid = Pid.of(cfg.depth)
        self.depth_sp: float | None = None
        self.drift = 0.0
        self.had_lock = False  # seen the seafloor (DVL altitude) since the last reset

    @property
    def _pids(self) -> tuple[Pid, Pid, Pid]:
        return self.speed_pid, self.heading_pid, self.depth_pid

    def retune(self) -> None:
        """The gains from the config again (a ground station set one: MAVLink parameters), integrators kept."""
        for pid, gains in zip(self._pids, (self.cfg.speed, self.cfg.heading, self.cfg.depth), strict=True):
            pid.retune(gains)

    def reset(self) -> None:
        for p in self._pids:
            p.reset()
        self.depth_sp = None
        self.had_lock = False

    def state(self) -> dict:
        """What a restarted autopilot takes up (storage.py). Started from zero, the integrators wound up
        again (the depth one holds the buoyancy), the crab angle was learnt again (a cross-track offset in a
        current), and with no bottom lock seen yet altitude mode stepped 5 m down to look for the seafloor."""
        return {"integrals": [float(p.integral) for p in self._pids],
                "depth_sp": None if self.depth_sp is None else float(self.depth_sp), "drift": float(self.drift),
                "had_lock": self.had_lock}  # fmt: skip

    def restore(self, state: dict) -> None:
        """state() of the process before; ValueError (nothing changed) if it is not one."""
        integrals = [float(i) for i in state["integrals"]]
        depth_sp, drift = state["depth_sp"], float(state["drift"])
        if len(integrals) != 3 or not all(math.isfinite(x) for x in (*integrals, drift)) or not (
                depth_sp is None or math.isfinite(depth_sp)):
            raise ValueError(f"not a controller state: {state!r:.200}")
        for p, i in zip(self._pids, integrals, strict=True):
            p.integral = i
        self.depth_sp = None if depth_sp is None else float(depth_sp)
        self.drift, self.had_lock = drift, bool(state["had_lock"])

    def vertical_target(self, nav: NavState, mode: str, value: float, altitude: float | None) -> float:
        """Depth to aim for: the commanded depth, or depth + (altitude - commanded altitude)."""
        self.had_lock = self.had_lock or altitude is not None
        if mode == "depth":
            target = value
        elif altitude is not None:
            target = nav.depth + (altitude - value)
            floor = nav.depth + (altitude - self.cfg.min_altitude_m)  # never closer to the seafloor
            target = min(target, floor)
        elif not self.had_lock:  # seafloor not seen yet (beyond DVL range): keep descending to find it
            target = nav.depth + SEARCH_STEP_M
        else:  # bottom lock lost: keep the last depth target
            target = self.depth_sp if self.depth_sp is not None else nav.depth
        return max(0.0, min(self.cfg.limits.max_depth_m, target))

    def step(self, nav: NavState, dt: float, course: float, speed: float, depth_target: float) -> list[float]:
        cfg = self.cfg
        if self.depth_sp is None:
            self.depth_sp = nav.depth
        self.depth_sp = slew(self.depth_sp, depth_target, cfg.max_vertical_rate_mps, dt)
        # drift (crab) angle from the over-ground velocity, low-passed; only meaningful when moving
        if nav.u > 0.2 and abs(nav.r) < 0.05:  # steady straight motion only (sway in turns is not drift)
            beta = max(-MAX_DRIFT_RAD, min(MAX_DRIFT_RAD, math.atan2(nav.v, nav.u)))
            self.drift += (beta - self.drift) * min(1.0, dt / 5.0)
        heading_sp = wrap_angle(course - self.drift)
        yaw = self.heading_pid.step(heading_error(heading_sp, nav.yaw), dt, rate=nav.r)
        surge = cfg.speed_ff * speed * abs(speed) + self.speed_pid.step(speed - nav.u, dt)
        # slow down in sharp turns so the vehicle turns on a tight radius
        surge *= max(0.3, math.cos(min(math.pi / 2, abs(heading_error(heading_sp, nav.yaw)))))
        vz = -math.sin(nav.pitch) * nav.u + math.cos(nav.pitch) * nav.w  # approx. depth rate
        heave = self.depth_pid.step(self.depth_sp - nav.depth, dt, rate=vz)
        port, stbd = mix_differential(surge, yaw)
        return [port, stbd, heave]

    def surface(self, nav: NavState, dt: float, hold_ne, course_to_hold: float | None) -> list[float]:
        """Surface (heave up) and keep near `hold_ne`: drive slowly back when outside the circle."""
        self.depth_sp = 0.0
        heave = self.cfg.surface_heave if nav.depth > SURFACED_M else 0.0
        if course_to_hold is None:
            self.heading_pid.reset()
            return [0.0, 0.0, heave]
        yaw = self.heading_pid.step(heading_error(course_to_hold, nav.yaw), dt, rate=nav.r)
        port, stbd = mix_differential(0.15, yaw)
        return [port, stbd, heave]
