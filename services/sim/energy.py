"""Electrical energy of each vehicle: its thrusters by actuator-disk theory, plus a hotel load (no I/O).

A propeller of disk area A giving thrust T with water coming into it at u (along the thrust, m/s)
accelerates the water through it by the induced velocity

    v_i = (-u + sqrt(u^2 + 2 T / (rho A))) / 2

and takes the ideal power P = T (u + v_i) (Rankine-Froude momentum theory): T^1.5 / sqrt(2 rho A) at
rest (bollard pull), T u plus the induced loss under way. The electrical power is P / efficiency (the
motor's and the real propeller's losses against the ideal disk). A thruster pushing against its own
inflow (braking) is taken at rest (u = 0): momentum theory does not hold there, and the bollard figure
is the conservative one. Steady cruise costs drag ~ v^2 times v, so the energy per metre grows as v^2:
a follower that sprints and waits spends more than one that keeps the UUV's pace.

The meter integrates every physics step (thrust after its lag, the water velocity of that step), and
is the vehicle's battery monitor too (`battery()`, <vehicle>/sensors/battery): the energy drawn over the
pack's capacity, a voltage linear in the charge left. At the pack's cut-off (`cutoff_pct`, 0: empty) the
battery management system disconnects it for good: the meter then draws nothing and says when (`dark_ns`);
the simulator stops the vehicle's thrusters, sensors and modem from that step on (core.py).
"""

from __future__ import annotations

import math

from coopnav.schemas import msgs

from .config import VehiclePower
from .dynamics import RHO_WATER, UUV_THRUSTER_AXES


class EnergyMeter:
    def __init__(self, vehicle: str, axes, power: VehiclePower):
        self.vehicle = vehicle
        self.battery_wh, self.battery_v = power.battery_wh, (power.battery_empty_v, power.battery_full_v)
        # Each thruster pushes along one body axis (the vehicles' surge and heave thrusters): its index, sign.
        self.axes = []
        for a in axes:
            nonzero = [(i, float(c)) for i, c in enumerate(a) if c != 0]
            if len(nonzero) != 1 or abs(nonzero[0][1]) != 1.0:
                raise ValueError(f"thruster axis {tuple(a)}: the energy meter takes thrust along one body axis")
            self.axes.append(nonzero[0])
        self.two_over_rho_area = 2.0 / (RHO_WATER * math.pi * power.propeller_diameter_m**2 / 4)
        self.efficiency = power.efficiency
        self.hotel_power_w = power.hotel_power_w
        self.cutoff_wh = power.battery_wh * (1.0 - power.cutoff_pct / 100.0)  # drawn at the cut-off
        self.dark_ns: int | None = None  # the step the cut-off disconnected the pack
        self.thrust_n: list[float] = [0.0] * len(self.axes)
        self.propulsion_power_w = 0.0
        self.propulsion_energy_j = 0.0
        self.hotel_energy_j = 0.0

    def thruster_power_w(self, thrust_n: float, inflow_mps: float) -> float:
        """Electrical power of one thruster giving thrust_n (N, signed along its axis) with the water
        coming in at inflow_mps along its axis (the vehicle's velocity through the water on it), W."""
        if thrust_n < 0:
            thrust_n, inflow_mps = -thrust_n, -inflow_mps
        if thrust_n == 0.0:
            return 0.0
        u = max(inflow_mps, 0.0)
        induced = 0.5 * (-u + math.sqrt(u * u + self.two_over_rho_area * thrust_n))
        return thrust_n * (u + induced) / self.efficiency

    @property
    def consumed_wh(self) -> float:
        return (self.propulsion_energy_j + self.hotel_energy_j) / 3600

    def cut_off(self, now_ns: int) -> bool:
        """True at the step the charge reaches the cut-off (once): the pack is disconnected from then on."""
        if self.dark_ns is not None or self.consumed_wh < self.cutoff_wh:
            return False
        self.dark_ns = now_ns
        self.thrust_n = [0.0] * len(self.axes)
        self.propulsion_power_w = self.hotel_power_w = 0.0
        return True

    def step(self, thrust_n, water_velocity_body, dt: float) -> None:
        """One physics step of dt s with these thrusts (N) and the velocity through the water (body, m/s)."""
        if self.dark_ns is not None:  # disconnected: a propeller still turning is the water's, not the pack's
            return
        power = 0.0
        for t, (axis, sign) in zip(thrust_n, self.axes, strict=True):
            if t != 0.0:  # thruster_power_w inlined: this runs every physics step
                u = sign * water_velocity_body[axis]
                if t < 0.0:
                    t, u = -t, -u
                if u < 0.0:
                    u = 0.0
                power += t * (u + 0.5 * (math.sqrt(u * u + self.two_over_rho_area * t) - u))
        power /= self.efficiency
        self.thrust_n = thrust_n
        self.propulsion_power_w = power
        self.propulsion_energy_j += power * dt
        self.hotel_energy_j += self.hotel_power_w * dt

    def battery(self) -> msgs.BatterySample:
        """The vehicle's battery monitor: the energy drawn so far over the pack's capacity; the voltage linear in the
        charge left; the current the power now takes at that voltage."""
        consumed_wh = self.consumed_wh
        charge = min(1.0, max(0.0, 1.0 - consumed_wh / self.battery_wh))
        empty, full = self.battery_v
        voltage = empty + (full - empty) * charge
        return msgs.BatterySample(voltage_v=voltage, current_a=(self.propulsion_power_w + self.hotel_power_w) / voltage,
                                  consumed_wh=consumed_wh, remaining_pct=100.0 * charge, capacity_wh=self.battery_wh)  # fmt: skip

    def message(self) -> msgs.VehicleEnergy:
        return msgs.VehicleEnergy(
            vehicle=self.vehicle,
            thrust_n=list(self.thrust_n),
            propulsion_power_w=self.propulsion_power_w,
            propulsion_energy_j=self.propulsion_energy_j,
            hotel_power_w=self.hotel_power_w,
            hotel_energy_j=self.hotel_energy_j,
            dark_ns=self.dark_ns or 0,
        )


def uuv_mission_energy(cfg, speed_mps: float, length_m: float, dive_m: float) -> dict:
    """What a survey should cost the UUV by this model (`coopnav mission plan --energy`): steady cruise at speed_mps
    along length_m (surge thrust = drag, the vertical thruster holding the net buoyancy down) and the dive to
    dive_m at the vertical thruster's full thrust (the depth loop saturates it), descending at its terminal
    speed. Turns, speed and depth control are not in it. cfg: a SimConfig. Energies in Wh."""
    from .dynamics import GRAVITY, terminal_speed

    d = cfg.uuv
    meter = EnergyMeter("uuv", UUV_THRUSTER_AXES, d.power)
    drag_n = d.drag_linear[0] * speed_mps + d.drag_quadratic[0] * speed_mps**2
    hold_n = d.buoyancy_margin * cfg.uuv_geometry.mass_kg * GRAVITY
    hold_w = meter.thruster_power_w(hold_n, 0.0)
    cruise_w = 2 * meter.thruster_power_w(drag_n / 2, speed_mps) + hold_w
    descent_mps = terminal_speed(d.max_thrust_n[2] - hold_n, d.drag_linear[2], d.drag_quadratic[2])
    dive_s = max(dive_m, 0.0) / descent_mps
    dive_w = meter.thruster_power_w(d.max_thrust_n[2], descent_mps) - hold_w  # on top of the cruise
    duration_s = max(length_m / speed_mps, dive_s)
    propulsion_wh = (cruise_w * duration_s + dive_w * dive_s) / 3600
    hotel_wh = d.power.hotel_power_w * duration_s / 3600
    return {
        "cruise_propulsion_w": cruise_w, "hotel_w": d.power.hotel_power_w, "duration_s": duration_s,
        "dive_s": dive_s, "descent_mps": descent_mps, "propulsion_wh": propulsion_wh, "hotel_wh": hotel_wh,
        "energy_wh": propulsion_wh + hotel_wh, "battery_pct": 100 * (propulsion_wh + hotel_wh) / d.power.battery_wh,
    }  # fmt: skip
