"""USBL fixes: exact geometry, covariance vs Monte-Carlo spread, pose interpolation, shell output."""

from collections import defaultdict
from types import SimpleNamespace

import numpy as np
import pytest

from coopnav import geometry
from coopnav.acoustic import usbl_fix
from coopnav.config import Scenario, ScenarioMeta, build_config
from coopnav.schemas import msgs
from coopnav.vehicles import Mount, UsvGeometry
from services.usv_usbl.__main__ import UsblService
from services.usv_usbl.config import UsblServiceConfig
from services.usv_usbl.core import Measurement, UsblCore
from services.usv_usbl.fixmodel import FixNoise, Mounts, fix_covariance, transponder_position

S = 1_000_000_000
MOUNTS = Mounts(
    transceiver_position_b=np.array([0.5, 0.1, 0.6]),
    transceiver_rotation_bT=geometry.euler_to_rot(0.02, -0.03, 0.4),  # a slightly mis-mounted, rotated head
    gnss_position_b=np.array([0.0, 0.0, -1.2]),
)


def measure(p_true, antenna, rpy, m=MOUNTS):
    """Exact (rho, alpha, beta) of a transponder at p_true seen from a USV pose."""
    R = geometry.euler_to_rot(*rpy)
    body_origin = antenna - R @ m.gnss_position_b
    v = m.transceiver_rotation_bT.T @ (R.T @ (p_true - body_origin) - m.transceiver_position_b)
    rho = np.linalg.norm(v)
    return rho, np.arctan2(v[1], v[0]), np.arcsin(v[2] / rho)


def noise_of(name):
    return {
        "high-cost": FixNoise(0.01, 0.000175, 0.000175, 0.0362, 0.0362, (0.0001745,) * 3),
        "low-cost": FixNoise(0.67, 0.00175, 0.00175, 0.0362, 0.0362, (0.002,) * 3),
    }[name]


GEOMETRIES = [  # (transponder true position, antenna position, USV roll/pitch/yaw)
    (np.array([30.0, -10.0, 45.0]), np.array([0.0, 0.0, -1.0]), (0.0, 0.0, 0.0)),
    (np.array([250.0, 120.0, 60.0]), np.array([5.0, -3.0, -1.2]), (0.05, -0.03, 2.1)),
    (np.array([2.0, 1.0, 80.0]), np.array([0.0, 0.0, -1.2]), (-0.08, 0.06, -1.0)),  # nearly straight down
    (np.array([-180.0, 200.0, 20.0]), np.array([10.0, 10.0, -1.1]), (0.1, 0.1, 0.7)),  # long, shallow
]


@pytest.mark.parametrize("p_true,antenna,rpy", GEOMETRIES)
def test_noise_free_measurement_gives_the_transponder(p_true, antenna, rpy):
    pos, transceiver = transponder_position(*measure(p_true, antenna, rpy), antenna, rpy, MOUNTS)
    assert np.allclose(pos, p_true, atol=1e-9)
    R = geometry.euler_to_rot(*rpy)
    assert np.allclose(transceiver, antenna + R @ (MOUNTS.transceiver_position_b - MOUNTS.gnss_position_b))


@pytest.mark.parametrize("profile_name", ["low-cost", "high-cost"])
@pytest.mark.parametrize("p_true,antenna,rpy", GEOMETRIES)
def test_covariance_matches_monte_carlo_spread(profile_name, p_true, antenna, rpy):
    noise = noise_of(profile_name)
    rng = np.random.default_rng(17)
    z = np.array(measure(p_true, antenna, rpy))
    n = 4000
    sig_z = np.array([noise.range_std_m, noise.horizontal_angle_std_rad, noise.vertical_angle_std_rad])
    sig_g = np.array([noise.gnss_horizontal_std_m] * 2 + [noise.gnss_vertical_std_m])
    samples = np.empty((n, 3))
    for i in range(n):
        zi = z + rng.normal(0, sig_z)
        ant = antenna + rng.normal(0, sig_g)
        e = np.array(rpy) + rng.normal(0, noise.attitude_std_rad)
        samples[i] = transponder_position(*zi, ant, tuple(e), MOUNTS)[0]
    predicted = fix_covariance(*z, rpy, MOUNTS, noise)
    err = samples - p_true
    assert np.all(np.abs(err.mean(0)) < 4 * np.sqrt(np.diag(predicted) / n) + 1e-6)  # unbiased
    # Whitened sample covariance ~ identity: every direction's variance within ~10 %.
    L = np.linalg.cholesky(predicted)
    w = np.linalg.solve(L, err.T).T
    eig = np.linalg.eigvalsh(np.cov(w.T))
    assert eig.min() > 0.88 and eig.max() < 1.12, eig


def test_a_sound_speed_uncertainty_is_a_range_scale_error_along_the_line_of_sight():
    """range_scale_std: the fix's covariance against the Monte-Carlo spread of fixes whose range is scaled by
    (1 + k), k ~ N(0, 1 %): the extra variance lies along the line of sight, r^2 k^2."""
    noise = noise_of("high-cost")
    scaled = FixNoise(**{**noise.__dict__, "range_scale_std": 0.01})
    p_true, antenna, rpy = GEOMETRIES[1]
    z = np.array(measure(p_true, antenna, rpy))
    rng = np.random.default_rng(5)
    k = rng.normal(0.0, 0.01, 4000)
    samples = np.array([transponder_position(z[0] * (1 + ki), z[1], z[2], antenna, rpy, MOUNTS)[0] for ki in k])
    extra = fix_covariance(*z, rpy, MOUNTS, scaled) - fix_covariance(*z, rpy, MOUNTS, noise)
    line_of_sight = (p_true - transponder_position(0.0, z[1], z[2], antenna, rpy, MOUNTS)[0]) / z[0]
    assert np.allclose(extra, (0.01 * z[0]) ** 2 * np.outer(line_of_sight, line_of_sight), rtol=1e-9, atol=1e-12)
    assert np.allclose(np.cov(samples.T), extra, rtol=0.1, atol=1e-4)  # 2.8 m along it at 278 m
    assert UsblServiceConfig(range_scale_std=0.01).noise().range_scale_std == 0.01


def test_far_fix_is_dominated_by_angle_noise():
    noise = noise_of("low-cost")
    near = fix_covariance(30.0, 0.0, 1.0, (0, 0, 0), MOUNTS, noise)
    far = fix_covariance(290.0, 0.0, 0.2, (0, 0, 0), MOUNTS, noise)
    assert np.trace(far) > 2 * np.trace(near)


def usv_truth(t_s):
    """A USV moving on a straight line at 1.5 m/s, turning at 0.05 rad/s, rolling slowly."""
    heading = 0.3 + 0.05 * t_s
    antenna = np.array([1.5 * t_s, 0.4 * t_s, -1.2])
    return antenna, (0.03 * np.sin(t_s), 0.0, heading)


def make_core(**kw):
    return UsblCore(MOUNTS, noise_of("high-cost"), **kw)


def feed(core, t_end_s):
    for k in range(int(t_end_s * 5) + 1):  # GNSS 5 Hz
        t = k * 0.2
        core.add_gnss(int(t * S), usv_truth(t)[0])
    for k in range(int(t_end_s * 10) + 1):  # AHRS 10 Hz
        t = k * 0.1
        core.add_ahrs(int(t * S), geometry.euler_to_quat(*usv_truth(t)[1]))


def test_core_interpolates_the_pose_at_the_ping_time():
    core = make_core()
    p_true = np.array([60.0, 30.0, 50.0])
    t_ping = 3.33
    antenna, rpy = usv_truth(t_ping)
    core.add_measurement(Measurement(7, int(t_ping * S), *measure(p_true, antenna, rpy)))
    feed(core, 3.3)  # pose only up to 3.3 s: not yet bracketed
    assert core.poll(int(3.4 * S)) == []
    feed(core, 3.6)
    (fix,) = core.poll(int(3.6 * S))
    assert fix.ping_id == 7 and fix.sample_ns == int(t_ping * S)
    # Linear motion interpolates exactly; the slow turn/roll leaves millimetres at 70 m.
    assert np.linalg.norm(fix.position - p_true) < 0.01
    assert core.pending == []


def test_core_extrapolates_briefly_then_gives_up():
    core = make_core(max_wait_ns=S // 2, max_extrapolation_ns=S // 4)
    feed(core, 2.0)
    p_true = np.array([40.0, 0.0, 40.0])
    for ping, t_ping in ((1, 2.1), (2, 2.6)):  # 0.1 s and 0.6 s past the last pose
        antenna, rpy = usv_truth(t_ping)
        core.add_measurement(Measurement(ping, int(t_ping * S), *measure(p_true, antenna, rpy)))
    assert core.poll(int(2.5 * S)) == []  # still waiting for the pose
    fixes = core.poll(int(3.2 * S))
    assert [f.ping_id for f in fixes] == [1]
    assert np.linalg.norm(fixes[0].position - p_true) < 0.02  # constant (angular) velocity extrapolation
    assert core.counters["no_pose"] == 1 and core.counters["extrapolated_pose"] == 1


def test_core_rejects_bad_inputs_and_keeps_running():
    core = make_core()
    core.add_gnss(0, [np.nan, 0, 0])
    core.add_ahrs(0, [0, 0, 0, 0])
    core.add_measurement(Measurement(1, 0, np.nan, 0.0, 0.5))
    core.add_measurement(Measurement(2, 0, -3.0, 0.0, 0.5))
    assert core.counters["bad_gnss"] == core.counters["bad_ahrs"] == 1
    assert core.counters["bad_measurement"] == 2 and core.pending == []


def test_config_defaults_come_from_the_sensor_profile():
    sc = Scenario(scenario=ScenarioMeta(sensor_profile="low-cost"))
    cfg = build_config(UsblServiceConfig, sc, "usv_usbl", ["range_std_m=0.5"])
    assert cfg.range_std_m == 0.5
    assert cfg.horizontal_angle_std_rad == 0.00175 and cfg.attitude_std_rad == 0.002
    assert cfg.gnss_vertical_std_m == cfg.gnss_std_m == 0.0362
    assert cfg.geometry.usbl_transceiver == UsvGeometry().usbl_transceiver


@pytest.mark.parametrize("line_of_sight,attitude", [(False, False), (True, False), (False, True)])
def test_service_publishes_local_fix_and_link_packet(line_of_sight, attitude):
    sc = Scenario(scenario=ScenarioMeta(sensor_profile="high-cost"))
    geom = {"usbl_transceiver": Mount(position_m=(0.5, 0.1, 0.6), rpy_rad=(0.02, -0.03, 0.4)).model_dump()}
    cfg = build_config(UsblServiceConfig, sc, "usv_usbl", [f"send_line_of_sight={str(line_of_sight).lower()}",
                                                          f"send_transceiver_attitude={str(attitude).lower()}"])
    cfg = cfg.model_copy(update={"geometry": UsvGeometry.model_validate(geom)})
    out = []
    node = SimpleNamespace(
        config=cfg,
        scenario=sc,
        now_ns=0,
        counters=defaultdict(int),
        count=lambda *a: None,
        warn_once=lambda *a: None,
        publish=lambda key, msg, sample_ns=None: out.append((key, msg, sample_ns)),
    )
    svc = UsblService(node)
    p_true = np.array([80.0, -20.0, 55.0])
    for k in range(11):
        t = k * 0.1
        antenna, rpy = usv_truth(t)
        g = msgs.GnssFix(valid=True)
        g.header.stamp_ns = int(t * S)
        geometry.set_vec(g.position_map, antenna)
        svc.on_gnss(g)
        a = msgs.AhrsSample()
        a.header.stamp_ns = int(t * S)
        geometry.set_quat(a.orientation, geometry.euler_to_quat(*rpy))
        svc.on_ahrs(a)
    rho, alpha, beta = measure(p_true, *usv_truth(0.5))
    u = msgs.UsblMeasurement(
        ping_id=3, valid=True, slant_range_m=rho, horizontal_angle_rad=alpha, vertical_angle_rad=beta
    )
    u.header.sample_ns, u.header.stamp_ns = int(0.5 * S), int(0.62 * S)
    node.now_ns = int(1.0 * S)
    svc.on_usbl(u)
    (k1, fix, sample), (k_viz, viz, _), (k2, pkt, _) = out
    assert (k1, k_viz, k2, sample, pkt.kind, pkt.source) == (
        "usv/usbl/fix",
        "usv/usbl/viz/fix",  # the fix drawn for Foxglove (tests/test_usbl_viz.py)
        "usv/link/tx",
        int(0.5 * S),
        "usbl_fix",
        "usv",
    )
    assert np.allclose(geometry.vec(fix.position), p_true, atol=0.01)
    decoded = usbl_fix.decode(pkt.payload)
    assert decoded.ping_id == 3 and decoded.sample_ns == int(0.5 * S)
    assert np.allclose(decoded.position, geometry.vec(fix.position), atol=0.0005)
    cov = np.reshape(fix.covariance, (3, 3))
    sig, sig_dec = np.sqrt(np.diag(cov)), np.sqrt(np.diag(decoded.covariance))
    assert np.allclose(sig_dec, sig, rtol=usbl_fix.sigma_relative_bound())
    assert np.allclose(
        decoded.covariance / np.outer(sig_dec, sig_dec), cov / np.outer(sig, sig), atol=0.5 / 127
    )
    if line_of_sight or attitude:  # the vector from the transceiver (its position in the local fix) to the fix
        assert len(pkt.payload) == (usbl_fix.SIZE_ATTITUDE if attitude else usbl_fix.SIZE_LOS)
        los = geometry.vec(fix.position) - geometry.vec(fix.usv_position)
        assert np.all(np.abs(decoded.line_of_sight - los) <= 0.05 + 1e-9) and np.linalg.norm(los) > 50
    if attitude:  # the transceiver frame's attitude: the USV's at the ping turned by the mount
        R = geometry.euler_to_rot(*usv_truth(0.5)[1]) @ geometry.euler_to_rot(0.02, -0.03, 0.4)
        assert np.abs(geometry.euler_to_rot(*decoded.transceiver_rpy) - R).max() < 2e-4
    elif not line_of_sight:
        assert len(pkt.payload) == usbl_fix.SIZE and decoded.line_of_sight is None


def test_usable_measurement_rule_shared_by_usbl_and_follower():
    from coopnav.acoustic.usbl_measurement import usable

    assert usable(True, 120.0, 0.3, -0.8)
    assert not usable(False, 120.0, 0.3, -0.8)  # no reply
    assert not usable(True, 0.0, 0.3, -0.8) and not usable(True, float("nan"), 0.3, -0.8)
    assert not usable(True, 120.0, float("inf"), -0.8)
