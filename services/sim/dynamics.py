"""Vehicle dynamics (pure numpy): thrusters, hydrostatics, drag, added mass, ocean current.

Everything is expressed in the body frame (FRD) about the centre of mass, except the
hydrostatic forces, which act along the map z axis (NED, down). Added mass is modelled
exactly for a diagonal added-mass matrix by scaling the net body-frame wrench:
(m + m_a,i) a_i = F_i  <=>  apply F_i * m / (m + m_a,i) to a rigid body of mass m
(Coriolis terms of the added mass and the fluid-acceleration term are neglected).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

RHO_WATER = 1025.0  # kg/m^3, sea water
GRAVITY = 9.81  # m/s^2


def cross3(a, b) -> np.ndarray:
    """a x b for 3-vectors (np.cross costs ~60 us per call; this ~3 us)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


class Thrusters:
    """Propellers with saturation and a first-order lag; thrust along body +x or +z."""

    def __init__(self, max_thrust_n, positions_m, axes, tau_s: float, reverse_efficiency: float):
        self.max_thrust = np.asarray(max_thrust_n, dtype=float)
        self.positions = np.asarray(positions_m, dtype=float)
        self.axes = np.asarray(axes, dtype=float)  # unit thrust direction per thruster (body)
        self.tau_s = tau_s
        self.reverse_efficiency = reverse_efficiency
        self.setpoints = np.zeros(len(self.max_thrust))
        self.thrust_n = np.zeros(len(self.max_thrust))
        self._target_n = np.zeros(len(self.max_thrust))
        self._alpha = (0.0, 0.0)  # (dt, 1 - exp(-dt / tau)) cached
        # Moment arm of each thruster per newton (constant): p_i x axis_i.
        self._moment_per_n = np.array([cross3(p, a) for p, a in zip(self.positions, self.axes, strict=True)])

    def command(self, setpoints) -> None:
        u = np.clip(np.asarray(setpoints, dtype=float), -1.0, 1.0)
        self.setpoints = u
        self._target_n = np.where(u >= 0, u, u * self.reverse_efficiency) * self.max_thrust

    def target_n(self) -> np.ndarray:
        """Steady-state thrust of the current setpoints (saturated, reverse-scaled), N."""
        return self._target_n

    def step(self, dt: float) -> None:
        if self._alpha[0] != dt:
            self._alpha = (dt, 1.0 - math.exp(-dt / self.tau_s))
        self.thrust_n += (self._target_n - self.thrust_n) * self._alpha[1]

    def wrench(self) -> tuple[np.ndarray, np.ndarray]:
        return self.thrust_n @ self.axes, self.thrust_n @ self._moment_per_n


class Damping:
    """Linear + quadratic damping per body axis (opposes motion through the water)."""

    def __init__(self, lin, quad, ang_lin, ang_quad):
        self.lin, self.quad = np.asarray(lin, dtype=float), np.asarray(quad, dtype=float)
        self.ang_lin, self.ang_quad = np.asarray(ang_lin, dtype=float), np.asarray(ang_quad, dtype=float)

    def wrench(self, v_rel_body: np.ndarray, omega_body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v, w = v_rel_body, omega_body
        return -(self.lin + self.quad * np.abs(v)) * v, -(self.ang_lin + self.ang_quad * np.abs(w)) * w


def terminal_speed(thrust_n: float, lin: float, quad: float) -> float:
    """Steady speed where thrust = lin*v + quad*v^2 (for tests and tuning)."""
    if quad == 0:
        return thrust_n / lin
    return (-lin + math.sqrt(lin * lin + 4 * quad * thrust_n)) / (2 * quad)


def added_mass_scale(mass: float, inertia, added_mass, added_inertia) -> tuple[np.ndarray, np.ndarray]:
    m = float(mass)
    inertia = np.asarray(inertia, dtype=float)
    return m / (m + np.asarray(added_mass)), inertia / (inertia + np.asarray(added_inertia))


def uuv_buoyancy_fraction(cob_depth_m: float, radius_m: float) -> float:
    """Submerged fraction of a horizontal hull of given radius whose axis is at cob_depth."""
    return min(1.0, max(0.0, (cob_depth_m + radius_m) / (2.0 * radius_m)))


def hydrostatics_uuv(R, com_depth_m, mass, radius_m, buoyancy_margin, cob_body):
    """Weight at the CoM + buoyancy at the CoB -> (force_body, moment_body, submerged_fraction)."""
    down_body = R[2]  # map +z expressed in the body frame (third row of body->map)
    cob_depth = com_depth_m + float(down_body @ cob_body)
    frac = uuv_buoyancy_fraction(cob_depth, radius_m)
    weight = mass * GRAVITY
    buoy = weight * (1.0 + buoyancy_margin) * frac
    f_buoy = -buoy * down_body
    return (weight - buoy) * down_body, cross3(cob_body, f_buoy), frac


def hydrostatics_usv(R, com_depth_m, mass, float_points_body, waterplane_area_m2, max_immersion_m=0.6):
    """Weight + buoyancy of each float point (area/N each, spring in its immersion depth)."""
    points = np.asarray(float_points_body, dtype=float)
    depths = com_depth_m + points @ R[2]  # map z of each point (R[2] = third row)
    immersion = np.minimum(np.maximum(depths, 0.0), max_immersion_m)
    k = RHO_WATER * GRAVITY * waterplane_area_m2 / len(points)
    down_body = R[2]  # map +z in the body frame
    lift = k * immersion  # N per point, along -down_body
    force = (mass * GRAVITY - lift.sum()) * down_body
    moment = cross3(lift @ points, -down_body)  # sum_i p_i x (-lift_i * down_body)
    return force, moment, immersion


@dataclass
class OceanCurrent:
    """Constant current plus a slow horizontal rotation-like variation (map NED, m/s)."""

    mean_mps: np.ndarray
    variation_mps: float
    period_s: float
    phase: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def at(self, t_s: float) -> np.ndarray:
        w = 2 * math.pi * t_s / self.period_s
        var = self.variation_mps * np.array([math.cos(w + self.phase[0]), math.sin(w + self.phase[1]), 0.0])
        return np.asarray(self.mean_mps, dtype=float) + var


class GaussMarkovForce:
    """First-order Gauss-Markov horizontal force (wind/wave drift on the USV), map frame, N."""

    def __init__(self, std_n: float, tau_s: float, rng: np.random.Generator):
        self.std_n = std_n
        self.tau_s = tau_s
        self.rng = rng
        self.force = np.zeros(3)

    def step(self, dt: float) -> np.ndarray:
        if self.std_n == 0:
            return self.force
        a = math.exp(-dt / self.tau_s)
        noise = self.rng.standard_normal(2) * self.std_n * math.sqrt(1 - a * a)
        self.force[:2] = a * self.force[:2] + noise
        return self.force
