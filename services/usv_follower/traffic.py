"""The submerged UUV as the USV knows it, for the ground station (pure): MAVLink ADSB_VEHICLE "traffic".

A ground station's radio does not reach the UUV under water (uuv_autopilot.radio_max_depth_m), but the USV
hears of it: its USBL fixes (the transponder's position, usv/usbl/fix, 1 Hz) and the UUV's own acoustic status
packet (coopnav.uuv_status, every 10 s: its heading, speed and flags). The USV reports that as traffic in its own
name (sysid 2: it does not sign as the UUV), as QGroundControl draws ADS-B traffic on its map: ICAO address =
the UUV's sysid, callsign "UUV1", position from the newest of the fix and the status's estimate, altitude
the negative depth (geometric, mm), heading and speed from the status, tslc = seconds since that position,
squawk = the status's flags byte (bit 0 armed, 1 mission, 2 hold, 3 abort, 4 complete, 5 bottom lock,
6 returning), ADSB_FLAGS_SIMULATED set.
"""

from __future__ import annotations

import math

from coopnav.geoframe import GeoFrame
from coopnav.mavlink import SYSID_UUV
from coopnav.mavlink import mavlink2 as mav2

CALLSIGN = b"UUV1"
VALID = (mav2.ADSB_FLAGS_VALID_COORDS | mav2.ADSB_FLAGS_VALID_ALTITUDE | mav2.ADSB_FLAGS_VALID_CALLSIGN
         | mav2.ADSB_FLAGS_SIMULATED)  # fmt: skip
MAX_TSLC_S = 255


class UuvTraffic:
    def __init__(self, geo: GeoFrame):
        self.geo = geo
        self.position: tuple[float, float, float, float] | None = None  # (t s, north, east, depth) newest known
        self.status = None  # the latest UuvStatus

    def on_fix(self, t_s: float, north: float, east: float, depth: float) -> None:
        if self.position is None or t_s >= self.position[0]:
            self.position = (t_s, north, east, depth)

    def on_status(self, status) -> None:
        self.status = status
        t_s = status.time_ms / 1e3  # when the UUV's own estimate was made
        if self.position is None or t_s > self.position[0]:
            self.position = (t_s, status.north_m, status.east_m, status.depth_m)

    def message(self, mav, now_s: float):
        """The ADSB_VEHICLE to send now, or None before anything is known."""
        if self.position is None or not all(math.isfinite(v) for v in self.position):
            return None
        t_s, north, east, depth = self.position
        lat, lon = self.geo.to_geodetic(north, east)
        flags, heading, speed, squawk = VALID, 0, 0, 0
        if self.status is not None:
            flags |= mav2.ADSB_FLAGS_VALID_HEADING | mav2.ADSB_FLAGS_VALID_VELOCITY | mav2.ADSB_FLAGS_VALID_SQUAWK
            heading = round(math.degrees(self.status.heading_rad) % 360 * 100) % 36000
            speed, squawk = min(65535, round(self.status.speed_mps * 100)), self.status.flags
        tslc = int(min(MAX_TSLC_S, max(0.0, now_s - t_s)))
        return mav.adsb_vehicle_encode(SYSID_UUV, round(lat * 1e7), round(lon * 1e7), mav2.ADSB_ALTITUDE_TYPE_GEOMETRIC,
                                       round(-depth * 1000), heading, speed, 0, CALLSIGN,
                                       mav2.ADSB_EMITTER_TYPE_NO_INFO, tslc, flags, squawk)  # fmt: skip
