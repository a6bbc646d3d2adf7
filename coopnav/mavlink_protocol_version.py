"""PROTOCOL_VERSION (MAVLink message 300), which this pymavlink's dialects lack, defined from MAVLink's own
definition (minimal.xml: three uint16, two uint8[8]; 22 bytes, CRC extra 217) and added to the common dialect's
message map, so the vehicles can answer it and any codec here can read it.

QGroundControl asks for it (REQUEST_MESSAGE 300) when it connects on a link that is not high latency; without an
answer it takes the vehicle to speak MAVLink 1 at most and switches what it sends to MAVLink 1 (its
InitialConnectStateMachine and Vehicle::_setMaxProtoVersionFromBothSources), whose frames drop the extension fields
(a rally list's mission_type among them) and cannot be signed.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

from coopnav.mavlink import mavlink2

MAVLINK_MSG_ID_PROTOCOL_VERSION = 300


class MAVLink_protocol_version_message(mavlink2.MAVLink_message):  # noqa: N801 - pymavlink's naming
    id = MAVLINK_MSG_ID_PROTOCOL_VERSION
    msgname = "PROTOCOL_VERSION"
    fieldnames = ["version", "min_version", "max_version", "spec_version_hash", "library_version_hash"]
    ordered_fieldnames = fieldnames
    fieldtypes = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    fielddisplays_by_name: dict[str, str] = {}
    fieldenums_by_name: dict[str, str] = {}
    fieldunits_by_name: dict[str, str] = {}
    native_format = bytearray(b"<HHHBB")
    orders = [0, 1, 2, 3, 4]
    lengths = [1, 1, 1, 8, 8]
    array_lengths = [0, 0, 0, 8, 8]
    crc_extra = 217
    unpacker = struct.Struct("<HHH8B8B")
    instance_field = None
    instance_offset = -1

    def __init__(self, version: int, min_version: int, max_version: int, spec_version_hash: Sequence[int],
                 library_version_hash: Sequence[int]):  # fmt: skip
        mavlink2.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = self.instance_field
        self._instance_offset = self.instance_offset
        self.version, self.min_version, self.max_version = version, min_version, max_version
        self.spec_version_hash, self.library_version_hash = spec_version_hash, library_version_hash

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(self.version, self.min_version, self.max_version, *self.spec_version_hash,
                                     *self.library_version_hash)  # fmt: skip
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


mavlink2.mavlink_map.setdefault(MAVLINK_MSG_ID_PROTOCOL_VERSION, MAVLink_protocol_version_message)


def protocol_version() -> MAVLink_protocol_version_message:
    """MAVLink 2 only (every frame here is signed, which MAVLink 1 cannot be); no git hashes to give (zeros)."""
    return MAVLink_protocol_version_message(200, 200, 200, [0] * 8, [0] * 8)
