"""Vehicle dynamics in plain floats: thrusters, hydrostatics, drag, added mass, ocean current.

Everything is expressed in the body frame (FRD) about the centre of mass, except the
hydrostatic forces, which act along the map z axis (NED, down). Added mass is modelled
exactly for a diagonal added-mass matrix by scaling the net body-frame wrench:
(m + m_a,i) a_i = F_i  <=>  apply F_i * m / (m + m_a,i) to a rigid body of mass m
(Coriolis terms of the added mass and the fluid-acceleration term are neglected).

Vectors are 3-tuples of floats and a rotation is the row-major 9-tuple pybullet's
getMatrixFromQuaternion returns: this runs every physics step for both vehicles, where
numpy's per-call overhead on 3-vectors cost ~3x the arithmetic (tools/bench/sim_sections.py).
"""

from __future__ import annotations

import math

import numpy as np

RHO_WATER = 1025.0  # kg/m^3, sea water
GRAVITY = 9.81  # m/s^2
NOISE_BLOCK = 512  # standard normals drawn per call: the same stream as drawing them one by one

Vec3 = tuple[float, float, float]
# Thrust directions in the body frame, in ThrusterCommand order: UUV port and starboard surge, heave; USV port
# and starboard (the simulator's thrusters and the energy model of a survey, energy.py)
UUV_THRUSTER_AXES: tuple[Vec3, ...] = ((1.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
USV_THRUSTER_AXES: tuple[Vec3, ...] = ((1.0, 0.0, 0.0), (1.0, 0.0, 0.0))


def cross3(a, b) -> np.ndarray:
    """a x b for 3-vectors as an array (np.cross costs ~60 us per call; this ~3 us)."""
    return np.array(cross(a, b))


def cross(a, b) -> Vec3:
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


def rotate(R, v) -> Vec3:
    """R v for a row-major 3x3 rotation R (9 floats)."""
    x, y, z = v
    return (R[0] * x + R[1] * y + R[2] * z, R[3] * x + R[4] * y + R[5] * z, R[6] * x + R[7] * y + R[8] * z)


def rotate_t(R, v) -> Vec3:
    """R^T v: a map vector in the body frame."""
    x, y, z = v
    return (R[0] * x + R[3] * y + R[6] * z, R[1] * x + R[4] * y + R[7] * z, R[2] * x + R[5] * y + R[8] * z)


def matmul(A, B) -> tuple[float, ...]:
    """A B for row-major 3x3 matrices (9 floats each)."""
    return tuple(
        A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j]
        for i in range(3)
        for j in range(3)
    )


class Thrusters:
    """Propellers with saturation and a first-order lag; thrust along body +x or +z."""

    def __init__(self, max_thrust_n, positions_m, axes, tau_s: float, reverse_efficiency: float):
        self.max_thrust = [float(f) for f in max_thrust_n]
        self.positions = [tuple(float(c) for c in p) for p in positions_m]
        self.axes = [tuple(float(c) for c in a) for a in axes]  # unit thrust direction per thruster (body)
        self.tau_s = tau_s
        self.reverse_efficiency = reverse_efficiency
        n = len(self.max_thrust)
        self.setpoints = [0.0] * n
        self.thrust_n = [0.0] * n
        self._target_n = [0.0] * n
        self._alpha = (0.0, 0.0)  # (dt, 1 - exp(-dt / tau)) cached
        # Moment arm of each thruster per newton (constant): p_i x axis_i.
        self._moment_per_n = [cross(p, a) for p, a in zip(self.positions, self.axes, strict=True)]

    def command(self, setpoints) -> None:
        u = [min(1.0, max(-1.0, float(s))) for s in setpoints]
        self.setpoints = u
        rev = self.reverse_efficiency
        self._target_n = [(s if s >= 0 else s * rev) * f for s, f in zip(u, self.max_thrust, strict=True)]

    def cut(self) -> None:
        """No power: the motors stop at once (no lag to spin down against: nothing drives them)."""
        n = len(self.max_thrust)
        self.setpoints, self._target_n, self.thrust_n = [0.0] * n, [0.0] * n, [0.0] * n

    def target_n(self) -> list[float]:
        """Steady-state thrust of the current setpoints (saturated, reverse-scaled), N."""
        return self._target_n

    def step(self, dt: float) -> None:
        if self._alpha[0] != dt:
            self._alpha = (dt, 1.0 - math.exp(-dt / self.tau_s))
        a = self._alpha[1]
        self.thrust_n = [t + (g - t) * a for t, g in zip(self.thrust_n, self._target_n, strict=True)]

    def wrench(self) -> tuple[Vec3, Vec3]:
        fx = fy = fz = mx = my = mz = 0.0
        for t, (ax, ay, az), (px, py, pz) in zip(self.thrust_n, self.axes, self._moment_per_n, strict=True):
            fx, fy, fz = fx + t * ax, fy + t * ay, fz + t * az
            mx, my, mz = mx + t * px, my + t * py, mz + t * pz
        return (fx, fy, fz), (mx, my, mz)


class Damping:
    """Linear + quadratic damping per body axis (opposes motion through the water)."""

    def __init__(self, lin, quad, ang_lin, ang_quad):
        self.lin, self.quad = tuple(map(float, lin)), tuple(map(float, quad))
        self.ang_lin, self.ang_quad = tuple(map(float, ang_lin)), tuple(map(float, ang_quad))

    def wrench(self, v_rel_body, omega_body) -> tuple[Vec3, Vec3]:
        (l0, l1, l2), (q0, q1, q2) = self.lin, self.quad
        (a0, a1, a2), (b0, b1, b2) = self.ang_lin, self.ang_quad
        v0, v1, v2 = v_rel_body
        w0, w1, w2 = omega_body
        force = (-(l0 + q0 * abs(v0)) * v0, -(l1 + q1 * abs(v1)) * v1, -(l2 + q2 * abs(v2)) * v2)
        moment = (-(a0 + b0 * abs(w0)) * w0, -(a1 + b1 * abs(w1)) * w1, -(a2 + b2 * abs(w2)) * w2)
        return force, moment


def terminal_speed(thrust_n: float, lin: float, quad: float) -> float:
    """Steady speed where thrust = lin*v + quad*v^2 (for tests and tuning)."""
    if quad == 0:
        return thrust_n / lin
    return (-lin + math.sqrt(lin * lin + 4 * quad * thrust_n)) / (2 * quad)


def added_mass_scale(mass: float, inertia, added_mass, added_inertia) -> tuple[Vec3, Vec3]:
    m = float(mass)
    force = tuple(m / (m + float(a)) for a in added_mass)
    moment = tuple(float(i) / (float(i) + float(a)) for i, a in zip(inertia, added_inertia, strict=True))
    return force, moment


def uuv_buoyancy_fraction(cob_depth_m: float, radius_m: float) -> float:
    """Submerged fraction of a horizontal hull of given radius whose axis is at cob_depth."""
    return min(1.0, max(0.0, (cob_depth_m + radius_m) / (2.0 * radius_m)))


def hydrostatics_uuv(R, com_depth_m, mass, radius_m, buoyancy_margin, cob_body):
    """Weight at the CoM + buoyancy at the CoB -> (force_body, moment_body, submerged_fraction)."""
    down = (R[6], R[7], R[8])  # map +z expressed in the body frame (third row of body->map)
    cob_depth = com_depth_m + down[0] * cob_body[0] + down[1] * cob_body[1] + down[2] * cob_body[2]
    frac = uuv_buoyancy_fraction(cob_depth, radius_m)
    weight = mass * GRAVITY
    buoy = weight * (1.0 + buoyancy_margin) * frac
    net = weight - buoy
    return (
        (net * down[0], net * down[1], net * down[2]),
        cross(cob_body, (-buoy * down[0], -buoy * down[1], -buoy * down[2])),
        frac,
    )


def hydrostatics_usv(R, com_depth_m, mass, float_points_body, waterplane_area_m2, max_immersion_m=0.6, surface_m=None):
    """Weight + buoyancy of each float point (area/N each, spring in its immersion depth below the sea
    surface: the mean, or surface_m[i] above it at point i, services/sim/waves.py)."""
    d0, d1, d2 = R[6], R[7], R[8]  # map +z in the body frame
    k = RHO_WATER * GRAVITY * waterplane_area_m2 / len(float_points_body)
    immersion = []
    lift_sum = lx = ly = lz = 0.0  # sum of lifts, and sum_i lift_i * p_i
    for n, (px, py, pz) in enumerate(float_points_body):
        depth = com_depth_m + px * d0 + py * d1 + pz * d2  # map z of the point
        if surface_m is not None:
            depth += surface_m[n]
        i = min(max(depth, 0.0), max_immersion_m)
        immersion.append(i)
        lift = k * i  # N, along -down
        lift_sum += lift
        lx, ly, lz = lx + lift * px, ly + lift * py, lz + lift * pz
    net = mass * GRAVITY - lift_sum
    moment = cross((lx, ly, lz), (-d0, -d1, -d2))  # sum_i p_i x (-lift_i * down)
    return (net * d0, net * d1, net * d2), moment, immersion


class OceanCurrent:
    """Constant current plus a slow horizontal rotation-like variation (map NED, m/s)."""

    def __init__(self, mean_mps, variation_mps: float, period_s: float, phase=(0.0, 0.0)):
        self.mean_mps = tuple(float(c) for c in mean_mps)
        self.variation_mps = variation_mps
        self.period_s = period_s
        self.phase = (float(phase[0]), float(phase[1]))

    def at(self, t_s: float) -> Vec3:
        w = 2 * math.pi * t_s / self.period_s
        m, v = self.mean_mps, self.variation_mps
        return (m[0] + v * math.cos(w + self.phase[0]), m[1] + v * math.sin(w + self.phase[1]), m[2])


class GaussMarkovForce:
    """First-order Gauss-Markov horizontal force (wind/wave drift on the USV), map frame, N."""

    def __init__(self, std_n: float, tau_s: float, rng: np.random.Generator):
        self.std_n = std_n
        self.tau_s = tau_s
        self.rng = rng
        self.force: Vec3 = (0.0, 0.0, 0.0)
        self._normals: list[float] = []
        self._alpha = (0.0, 0.0, 0.0)  # (dt, exp(-dt / tau), std * sqrt(1 - a^2)) cached

    def step(self, dt: float) -> Vec3:
        if self.std_n == 0:
            return self.force
        if self._alpha[0] != dt:
            a = math.exp(-dt / self.tau_s)
            self._alpha = (dt, a, self.std_n * math.sqrt(1 - a * a))
        if not self._normals:
            self._normals = self.rng.standard_normal(NOISE_BLOCK).tolist()[::-1]  # popped from the end
        _, a, scale = self._alpha
        n0, n1 = self._normals.pop(), self._normals.pop()
        f = self.force
        self.force = (a * f[0] + n0 * scale, a * f[1] + n1 * scale, 0.0)
        return self.force
