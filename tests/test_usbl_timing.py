"""USBL timing: the simulator's acoustic legs while both vehicles move, and the fix turned into the map
with the pose at the reply's arrival (services/sim/sensors/usbl.py, services/usv_usbl/core.py)."""

import math

import numpy as np
import pytest

from coopnav import geometry
from coopnav.profiles import UsblNoise
from coopnav.vehicles import Mount
from services.sim.body import VehicleState
from services.sim.sensors.usbl import UsblModel, usbl_geometry
from services.usv_usbl.core import Measurement, UsblCore
from services.usv_usbl.fixmodel import Mounts
from tests.test_usbl_fix import noise_of

C = 1500.0
STEP_NS = 20_000_000  # the simulator's physics step
TX_LEVER, TP_LEVER = np.array([0.5, 0.0, 0.6]), np.array([-0.2, 0.0, -0.13])
QUIET = UsblNoise(range_std_m=0.0, horizontal_angle_std_rad=0.0, vertical_angle_std_rad=0.0, max_range_m=1000.0)


def yawing(t_s: float, rate: float, p0=(0.0, 0.0, -0.3), v=(0.0, 0.0, 0.0), yaw0: float = 0.2) -> VehicleState:
    """A body on a straight line at v, turning at a constant yaw rate (exact under first order over a step)."""
    R = geometry.euler_to_rot(0.0, 0.0, yaw0 + rate * t_s)
    p = np.asarray(p0, dtype=float) + np.asarray(v, dtype=float) * t_s
    return VehicleState(p, geometry.rot_to_quat(R), R, np.asarray(v, dtype=float), np.array([0.0, 0.0, rate]),
                        np.zeros(3), np.zeros(3))  # fmt: skip


class Body:
    def __init__(self, at):
        self.at, self.t_s = at, 0.0

    @property
    def state(self):
        return self.at(self.t_s)


def run_ping(model: UsblModel, usv: Body, uuv: Body, t_ping_ns: int = 10 * STEP_NS):
    """Step the model every physics step from a ping until its measurement is out."""
    now = t_ping_ns
    usv.t_s = uuv.t_s = now * 1e-9
    model.ping(usv.state, uuv.state, now)
    for _ in range(200):
        now += STEP_NS
        usv.t_s = uuv.t_s = now * 1e-9
        out = model.released(now, usv, uuv)
        if out:
            return out[0], now
    raise AssertionError("no measurement")


def model(timing: str, turnaround_s: float = 0.0) -> UsblModel:
    return UsblModel(Mount(position_m=tuple(TX_LEVER)), Mount(position_m=tuple(TP_LEVER)), QUIET,
                     np.random.default_rng(0), C, turnaround_s, timing=timing)  # fmt: skip


def test_acoustic_timing_measures_where_the_uuv_replied_from_in_the_attitude_the_reply_arrived_in():
    rate, turnaround = 0.2, 0.05  # a USV yawing 11 deg/s (rolling in waves turns it as fast)
    uuv_at = lambda t: yawing(t, 0.0, p0=(80.0, -40.0, 35.0), v=(0.0, 1.0, 0.0), yaw0=math.pi / 2)  # noqa: E731
    usv, uuv = Body(lambda t: yawing(t, rate)), Body(uuv_at)
    m, _ = run_ping(model("acoustic", turnaround), usv, uuv)
    t0 = m.header.sample_ns * 1e-9
    # the legs, solved exactly: out to the UUV, the turnaround, back to the turned, unmoved transceiver
    tx = usv.at(t0).point(TX_LEVER)
    t1 = t0 + np.linalg.norm(uuv_at(t0).point(TP_LEVER) - tx) / C
    for _ in range(5):
        t1 = t0 + np.linalg.norm(uuv_at(t1).point(TP_LEVER) - tx) / C
    t2 = t1 + turnaround
    replied = uuv_at(t2).point(TP_LEVER)
    t3 = t2 + np.linalg.norm(replied - tx) / C  # the transceiver stays put: the USV only turns
    for _ in range(5):
        t3 = t2 + np.linalg.norm(replied - usv.at(t3).point(TX_LEVER)) / C
    assert m.travel_time_s == pytest.approx(t3 - t0, abs=1e-7)
    assert m.slant_range_m == pytest.approx(C * (t3 - t0 - turnaround) / 2, abs=1e-4)
    at_arrival = usv.at(t3)
    _, h, v = usbl_geometry(at_arrival.R.T @ (replied - at_arrival.point(TX_LEVER)))
    assert m.horizontal_angle_rad == pytest.approx(h, abs=2e-6) and m.vertical_angle_rad == pytest.approx(v, abs=2e-6)
    # the instant timing sees the ping time's geometry: the head 0.2 rad/s x 0.17 s less turned
    i, _ = run_ping(model("instant", turnaround), usv, uuv)
    assert abs(i.horizontal_angle_rad - m.horizontal_angle_rad) > 0.02


def test_out_of_range_pings_get_no_reply_under_acoustic_timing():
    short = UsblModel(Mount(position_m=tuple(TX_LEVER)), Mount(position_m=tuple(TP_LEVER)),
                      QUIET.model_copy(update={"max_range_m": 50.0}), np.random.default_rng(0), C, 0.0,
                      timing="acoustic")  # fmt: skip
    m, released = run_ping(short, Body(lambda t: yawing(t, 0.0)), Body(lambda t: yawing(t, 0.0, p0=(80.0, 0.0, 30.0))))
    assert not m.valid and math.isnan(m.slant_range_m)
    assert m.travel_time_s == pytest.approx(2 * 50.0 / C)


MOUNTS = Mounts(transceiver_position_b=TX_LEVER, transceiver_rotation_bT=np.eye(3), gnss_position_b=np.array([0.0, 0.0, -1.2]))


# reception: what is left is the range, the two legs' mean, which the UUV's motion during the turnaround
# makes a few millimetres longer than the leg back
@pytest.mark.parametrize("compensation, expected_error_m", [("reception", (0.0, 0.01)), ("ping", (5.0, 10.0))])
def test_a_fix_turned_with_the_pose_at_the_reply_arrival_lands_on_the_uuv(compensation, expected_error_m):
    """A USV yawing at 0.2 rad/s (its AHRS at 10 Hz, slerp exact for one axis): the ping time's attitude
    is 0.05 rad off by the reply's arrival 0.25 s later, 7 m at 150 m; the arrival's puts the fix on the UUV
    where it replied from, stamped then."""
    rate, turnaround = 0.2, 0.05
    uuv_at = lambda t: yawing(t, 0.0, p0=(120.0, -80.0, 40.0), v=(0.0, 1.0, 0.0), yaw0=math.pi / 2)  # noqa: E731
    usv, uuv = Body(lambda t: yawing(t, rate)), Body(uuv_at)
    m, _ = run_ping(model("acoustic", turnaround), usv, uuv)
    core = UsblCore(MOUNTS, noise_of("high-cost"), compensation=compensation, turnaround_ns=int(turnaround * 1e9))
    for k in range(0, 60):  # 6 s of GNSS and AHRS at 10 Hz
        s = usv.at(k * 0.1)
        core.add_gnss(int(round(k * 0.1e9)), s.point(MOUNTS.gnss_position_b))
        core.add_ahrs(int(round(k * 0.1e9)), s.quat)
    core.add_measurement(Measurement(m.ping_id, m.header.sample_ns, m.slant_range_m, m.horizontal_angle_rad,
                                     m.vertical_angle_rad, travel_time_s=m.travel_time_s))  # fmt: skip
    (fix,) = core.poll(int(6e9))
    t0, travel = m.header.sample_ns * 1e-9, m.travel_time_s
    t_fix = t0 + turnaround + (travel - turnaround) / 2 if compensation == "reception" else t0
    assert fix.sample_ns == pytest.approx(t_fix * 1e9, abs=1)
    error = np.linalg.norm(fix.position - uuv_at(t_fix).point(TP_LEVER))
    assert expected_error_m[0] <= error <= expected_error_m[1]
