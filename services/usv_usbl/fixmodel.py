"""USBL measurement -> UUV transponder position in the map frame, with first-order covariance.

Frames: map = NED; USV body = FRD; transceiver frame T mounted in the body at
(p_T, R_bT) (UsvGeometry.usbl_transceiver: position_m, rpy_rad); GNSS antenna at
p_G in the body. A measurement is (rho, alpha, beta): slant range, horizontal
angle (azimuth in the T x-y plane from +x towards +y) and vertical angle
(elevation below the T x-y plane, positive down):

    u(alpha, beta) = [cos b cos a, cos b sin a, sin b]        (unit vector in T)
    lever          = p_T + R_bT rho u - p_G                   (antenna -> transponder, body)
    p              = p_antenna + R_map_body(roll, pitch, yaw) lever

Covariance by first-order propagation of independent errors:

    Sigma_p = J_z diag(s_rho^2, s_alpha^2, s_beta^2) J_z^T     (USBL range/angles)
            + Sigma_gnss                                          (antenna position)
            + J_e diag(s_roll^2, s_pitch^2, s_yaw^2) J_e^T        (AHRS Euler angles)
            + s_m^2 J_m J_m^T,  J_m = -R_map_body R_bT [rho u]x      (mounting error, each axis)

    J_z = R_map_body R_bT [u, rho du/da, rho du/db]
    J_e = d(R_map_body(e) lever)/de  (central differences in the Euler angles: the
          AHRS profile gives a 1-sigma per Euler angle)

The mounting error (what a calibration leaves of the transceiver's misalignment) is the same for every
fix: counted per fix, as here, it widens each fix by what it may be off, but the graph still averages
the fixes as if their errors were independent.

The result is the *transponder* position (UuvGeometry.usbl_transponder on the
UUV); the navigation removes that lever arm with its own attitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coopnav import geometry


@dataclass(frozen=True)
class Mounts:
    transceiver_position_b: np.ndarray  # p_T, m, body FRD
    transceiver_rotation_bT: np.ndarray  # R_bT, transceiver -> body
    gnss_position_b: np.ndarray  # p_G, m, body FRD


@dataclass(frozen=True)
class FixNoise:
    range_std_m: float
    horizontal_angle_std_rad: float
    vertical_angle_std_rad: float
    gnss_horizontal_std_m: float
    gnss_vertical_std_m: float
    attitude_std_rad: tuple[float, float, float]  # roll, pitch, yaw 1-sigma
    range_scale_std: float = 0.0  # relative 1-sigma of the range scale: the sound speed's uncertainty / its value
    misalignment_std_rad: float = 0.0  # 1-sigma of the transceiver's mounting error about each of its axes


def direction(alpha: float, beta: float) -> np.ndarray:
    cb = math.cos(beta)
    return np.array([cb * math.cos(alpha), cb * math.sin(alpha), math.sin(beta)])


def transceiver_position(antenna_map: np.ndarray, R: np.ndarray, m: Mounts) -> np.ndarray:
    """The USBL transceiver (also the USV's modem transducer) in map, from the GNSS antenna and the attitude R."""
    return antenna_map + R @ (m.transceiver_position_b - m.gnss_position_b)


def transponder_position(
    rho: float, alpha: float, beta: float, antenna_map: np.ndarray, rpy: tuple[float, float, float], m: Mounts
) -> tuple[np.ndarray, np.ndarray]:
    """(transponder position in map, transceiver position in map)."""
    R = geometry.euler_to_rot(*rpy)
    lever = (
        m.transceiver_position_b
        + m.transceiver_rotation_bT @ (rho * direction(alpha, beta))
        - m.gnss_position_b
    )
    return antenna_map + R @ lever, transceiver_position(antenna_map, R, m)


def fix_covariance(
    rho: float, alpha: float, beta: float, rpy: tuple[float, float, float], m: Mounts, noise: FixNoise
) -> np.ndarray:
    R = geometry.euler_to_rot(*rpy)
    ca, sa, cb, sb = math.cos(alpha), math.sin(alpha), math.cos(beta), math.sin(beta)
    du_da = np.array([-cb * sa, cb * ca, 0.0])
    du_db = np.array([-sb * ca, -sb * sa, cb])
    J_z = R @ m.transceiver_rotation_bT @ np.column_stack([direction(alpha, beta), rho * du_da, rho * du_db])
    range_var = noise.range_std_m**2 + (noise.range_scale_std * rho) ** 2  # a range is travel time x sound speed
    S_z = np.diag([range_var, noise.horizontal_angle_std_rad**2, noise.vertical_angle_std_rad**2])

    lever = (
        m.transceiver_position_b
        + m.transceiver_rotation_bT @ (rho * direction(alpha, beta))
        - m.gnss_position_b
    )
    h = 1e-6
    J_e = np.empty((3, 3))
    for k in range(3):
        hi, lo = list(rpy), list(rpy)
        hi[k] += h
        lo[k] -= h
        J_e[:, k] = (geometry.euler_to_rot(*hi) @ lever - geometry.euler_to_rot(*lo) @ lever) / (2 * h)
    S_e = np.diag(np.square(noise.attitude_std_rad))

    S_g = np.diag(
        [noise.gnss_horizontal_std_m**2, noise.gnss_horizontal_std_m**2, noise.gnss_vertical_std_m**2]
    )
    cov = J_z @ S_z @ J_z.T + J_e @ S_e @ J_e.T + S_g
    if noise.misalignment_std_rad > 0:
        # The measured direction in a transceiver frame turned by small angles m: R R_bT (I + [m]x) rho u.
        J_m = -R @ m.transceiver_rotation_bT @ geometry.skew(rho * direction(alpha, beta))
        cov += noise.misalignment_std_rad**2 * (J_m @ J_m.T)
    return 0.5 * (cov + cov.T)
