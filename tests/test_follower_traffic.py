"""The UUV as the USV knows it (services/usv_follower/traffic.py): ADSB_VEHICLE from the newest of its USBL fix
and its own status packet."""

import math

from coopnav import uuv_status
from coopnav.geoframe import TangentPlane
from coopnav.mavlink import MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2
from services.usv_follower.traffic import UuvTraffic

GEO = TangentPlane((37.5, 129.5))
KEY = bytes(range(32))


def status(time_ms: int, north: float, east: float, depth: float, flags: int = 0) -> uuv_status.UuvStatus:
    return uuv_status.UuvStatus(flags, 3, 10, time_ms, north, east, depth, 12.0, math.radians(90.0), 1.05)


def decoded(traffic: UuvTraffic, now_s: float):
    usv = MavlinkCodec(2, 1, KEY, 0)
    msg = traffic.message(usv.mav, now_s)
    return None if msg is None else MavlinkCodec(0, 0, KEY).parse(usv.pack(msg))[0]


def test_the_newest_of_fix_and_status_is_reported_with_the_statuss_heading_speed_and_flags():
    traffic = UuvTraffic(GEO)
    assert decoded(traffic, 1.0) is None  # nothing heard yet
    traffic.on_fix(20.0, 100.0, 50.0, 40.0)
    m = decoded(traffic, 21.4)
    lat, lon = GEO.to_geodetic(100.0, 50.0)
    assert (m.ICAO_address, m.lat, m.lon, m.altitude, m.tslc) == (1, round(lat * 1e7), round(lon * 1e7), -40000, 1)
    assert m.callsign == "UUV1" and m.altitude_type == mav2.ADSB_ALTITUDE_TYPE_GEOMETRIC
    assert not m.flags & mav2.ADSB_FLAGS_VALID_HEADING and m.flags & mav2.ADSB_FLAGS_SIMULATED
    traffic.on_status(status(18_000, 95.0, 50.0, 39.0, uuv_status.FLAG_ARMED | uuv_status.FLAG_RETURN))  # older
    m = decoded(traffic, 22.0)
    assert m.lat == round(lat * 1e7) and m.tslc == 2  # the fix still
    assert (m.heading, m.hor_velocity, m.squawk) == (9000, 105, uuv_status.FLAG_ARMED | uuv_status.FLAG_RETURN)
    assert m.flags & mav2.ADSB_FLAGS_VALID_HEADING and m.flags & mav2.ADSB_FLAGS_VALID_SQUAWK
    traffic.on_status(status(30_000, 110.0, 52.0, 20.0))  # newer than the fix: the UUV's own estimate
    m = decoded(traffic, 31.0)
    assert (m.lat, m.altitude, m.squawk) == (round(GEO.to_geodetic(110.0, 52.0)[0] * 1e7), -20000, 0)
    traffic.on_fix(25.0, 0.0, 0.0, 0.0)  # an older fix does not move it back
    assert decoded(traffic, 400.0).altitude == -20000 and decoded(traffic, 400.0).tslc == 255


def test_a_status_packet_is_read_from_its_acoustic_packet_and_a_malformed_one_counted():
    from coopnav.schemas import msgs

    good = msgs.AcousticPacket(kind=uuv_status.KIND, payload=uuv_status.pack(status(1000, 1.0, 2.0, 3.0)))
    malformed, other = [], msgs.AcousticPacket(kind="usbl_fix", payload=b"x")
    assert uuv_status.of_packet(good, lambda: malformed.append(1)).north_m == 1.0
    assert uuv_status.of_packet(other, lambda: malformed.append(1)) is None and malformed == []
    bad = msgs.AcousticPacket(kind=uuv_status.KIND, payload=b"\x02" + bytes(uuv_status.SIZE - 1))  # version 2
    assert uuv_status.of_packet(bad, lambda: malformed.append(1)) is None and malformed == [1]
