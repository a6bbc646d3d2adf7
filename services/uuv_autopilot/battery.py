"""The battery failsafes: abort (surface where it is) and return home, decided on the battery monitor's samples.

Each sample (uuv/sensors/battery, stamped t) is acted on at the first control step at or after
t + battery_age_s, so a decision is a function of the data, the same every run (the sample has arrived
by then: the lock-step keeps every node within that of sim time).

  battery_abort_pct           charge < this: abort (surface and hold where it is)
  battery_return_pct          charge < this: return home
  battery_return_reserve_pct  the charge left after the way back < this: return. The way back costs
                              E = P * T * margin: P the mean power since the mission's first sample,
                              T its time: d / g, d the straight distance to the nearest of home and the
                              rally points (home.py), g the speed over ground along the way at
                              return_speed_mps v through the water in the navigation's current estimate c
                              (crabbing: g = sqrt(v^2 - c_cross^2) + c_along; g = v without an estimate;
                              at least v / 10); on the surface (return_depth_m 0) at least the way up from
                              depth z, z / w (it rises as it goes; w surfacing_rate_mps), at depth
                              d / g + return_depth_m / w (it surfaces there). PX4's "remaining flight
                              time" failsafe, with the energy the vehicle has measured instead of a model.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from coopnav.mavlink import mavlink2 as mav2

from .config import AutopilotConfig

MIN_POWER_WINDOW_S = 30.0  # the mean power needs this much of the mission behind it


@dataclass(frozen=True)
class Failsafe:
    action: str  # "abort" | "return"
    text: str  # the STATUSTEXT saying why


class BatteryWatch:
    def __init__(self, cfg: AutopilotConfig):
        self.cfg = cfg
        self._samples: deque = deque()  # (stamp s, BatterySample) not yet aged
        self.aged = None  # the newest sample stamped at or before the last control step - battery_age_s
        self.aged_t = 0.0
        self.base: tuple[float, float] | None = None  # (stamp s, consumed Wh) of the mission's first aged sample

    def add(self, sample, t_s: float) -> None:
        if self.aged is not None and t_s <= self.aged_t:  # older than the one acted on: nothing to decide by
            return
        self._samples.append((t_s, sample))
        if len(self._samples) > 1 and self._samples[-2][0] > t_s:  # out of order (one publisher: never, but)
            self._samples = deque(sorted(self._samples, key=lambda x: x[0]))

    def advance(self, t_s: float) -> None:
        """Age the samples up to control time t_s."""
        while self._samples and self._samples[0][0] + self.cfg.battery_age_s <= t_s:
            self.aged_t, self.aged = self._samples.popleft()

    def mean_power_w(self) -> float | None:
        """Mean power since the mission's first sample (None: less than MIN_POWER_WINDOW_S of it)."""
        if self.aged is None or self.base is None or self.aged_t - self.base[0] < MIN_POWER_WINDOW_S:
            return None
        return (self.aged.consumed_wh - self.base[1]) * 3600.0 / (self.aged_t - self.base[0])

    def ground_speed(self, way_ne: tuple[float, float], current_ne: tuple[float, float] | None) -> float:
        """Speed over ground along way_ne (the vector to the return point) at return_speed through the water,
        heading into the current so as to track the way (m/s; at least a tenth of return_speed)."""
        v = self.cfg.return_speed
        length = math.hypot(*way_ne)
        if current_ne is None or length == 0.0:
            return v
        un, ue = way_ne[0] / length, way_ne[1] / length
        along = current_ne[0] * un + current_ne[1] * ue
        cross = current_ne[1] * un - current_ne[0] * ue
        if abs(cross) >= v:
            return 0.1 * v
        return max(math.sqrt(v * v - cross * cross) + along, 0.1 * v)

    def return_s(self, distance_home_m: float, depth_m: float, ground_speed_mps: float | None = None) -> float:
        """The way home's time from depth_m, s: the transit, and the way up (module docstring)."""
        cfg = self.cfg
        transit_s = distance_home_m / (ground_speed_mps or cfg.return_speed)
        if cfg.return_depth_m > 0:
            return transit_s + cfg.return_depth_m / cfg.surfacing_rate_mps
        return max(transit_s, max(depth_m, 0.0) / cfg.surfacing_rate_mps)

    def return_wh(self, distance_home_m: float, depth_m: float = 0.0, ground_speed_mps: float | None = None) -> float | None:
        """The way home's energy estimate, Wh (None: no mean power yet)."""
        power = self.mean_power_w()
        if power is None:
            return None
        way_s = self.return_s(distance_home_m, depth_m, ground_speed_mps)
        return power * way_s / 3600.0 * self.cfg.return_energy_margin

    def check(self, t_s: float, in_mission: bool, distance_home_m: float | None, depth_m: float = 0.0,
              ground_speed_mps: float | None = None) -> Failsafe | None:  # fmt: skip
        """What the battery demands at control time t_s (in_mission: the mission's energy is being measured;
        distance_home_m: None when there is no home to return to; depth_m: where the way up begins;
        ground_speed_mps: along the way home, None = return_speed)."""
        self.advance(t_s)
        s, cfg = self.aged, self.cfg
        if s is None:
            return None
        if in_mission and self.base is None:
            self.base = (self.aged_t, s.consumed_wh)
        left = s.remaining_pct
        if cfg.battery_abort_pct and left < cfg.battery_abort_pct:
            return Failsafe("abort", f"battery {left:.1f} % < {cfg.battery_abort_pct:g} %: surfacing")
        if distance_home_m is None:
            return None
        if cfg.battery_return_pct and left < cfg.battery_return_pct:
            return Failsafe("return", f"battery {left:.1f} % < {cfg.battery_return_pct:g} %: returning home")
        if cfg.battery_return_reserve_pct and s.capacity_wh > 0:
            need = self.return_wh(distance_home_m, depth_m, ground_speed_mps)
            if need is not None:
                after_pct = left - 100.0 * need / s.capacity_wh
                if after_pct < cfg.battery_return_reserve_pct:
                    text = f"battery {left:.1f} % - {need:.1f} Wh back < {cfg.battery_return_reserve_pct:g} %: returning"
                    return Failsafe("return", text)  # STATUSTEXT holds 50 characters
        return None

    def time_remaining_s(self, sample) -> int:
        """Until the pack is empty at the mission's mean power (BATTERY_STATUS time_remaining; 0 = no estimate)."""
        power = self.mean_power_w()
        if not power or power <= 0 or sample.capacity_wh <= 0:
            return 0
        return max(1, round(sample.capacity_wh * sample.remaining_pct / 100 * 3600 / power))

    def charge_state(self, sample, returning: bool) -> int:
        """MAV_BATTERY_CHARGE_STATE of a sample by the failsafe thresholds: CRITICAL under the abort one, LOW under
        the return one or on a battery return, else OK."""
        cfg, left = self.cfg, sample.remaining_pct
        if cfg.battery_abort_pct and left < cfg.battery_abort_pct:
            return mav2.MAV_BATTERY_CHARGE_STATE_CRITICAL
        if returning or (cfg.battery_return_pct and left < cfg.battery_return_pct):
            return mav2.MAV_BATTERY_CHARGE_STATE_LOW
        return mav2.MAV_BATTERY_CHARGE_STATE_OK

    def storage(self) -> dict:
        return {"base": list(self.base) if self.base is not None else None}

    def restore(self, stored: dict) -> None:
        base = stored.get("base")
        self.base = (float(base[0]), float(base[1])) if base is not None else None
