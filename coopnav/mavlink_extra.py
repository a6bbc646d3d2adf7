"""MAVLink messages this pymavlink's common dialect lacks, defined from MAVLink's own definitions and added to the
common dialect's message map, so the vehicles can send them and every codec here reads them:

- PROTOCOL_VERSION (message 300, minimal.xml: three uint16, two uint8[8]; 22 bytes, CRC extra 217). QGroundControl
  asks for it (REQUEST_MESSAGE 300) when it connects on a link that is not high latency; without an answer it takes
  the vehicle to speak MAVLink 1 at most and switches what it sends to MAVLink 1 (its InitialConnectStateMachine
  and Vehicle::_setMaxProtoVersionFromBothSources), whose frames drop the extension fields (a rally list's
  mission_type among them) and cannot be signed.
- AVAILABLE_MODES (message 435, development.xml: two uint32, three uint8, char[35]; CRC extra 134): the names of a
  vehicle's modes (coopnav/mavlink_modes.py). pymavlink has it in its development dialect only, whose import costs
  every process ~15 ms and whose message classes belong to another dialect.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

from coopnav.mavlink import mavlink2

MAVLINK_MSG_ID_PROTOCOL_VERSION = 300
MAVLINK_MSG_ID_AVAILABLE_MODES = 435


class _Message(mavlink2.MAVLink_message):
    """What pymavlink's generated message classes set up in their __init__, once for the messages here."""

    instance_field = None
    instance_offset = -1

    def __init__(self):
        mavlink2.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = self.instance_field
        self._instance_offset = self.instance_offset


class MAVLink_protocol_version_message(_Message):  # noqa: N801 - pymavlink's naming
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

    def __init__(self, version: int, min_version: int, max_version: int, spec_version_hash: Sequence[int],
                 library_version_hash: Sequence[int]):  # fmt: skip
        _Message.__init__(self)
        self.version, self.min_version, self.max_version = version, min_version, max_version
        self.spec_version_hash, self.library_version_hash = spec_version_hash, library_version_hash

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(self.version, self.min_version, self.max_version, *self.spec_version_hash,
                                     *self.library_version_hash)  # fmt: skip
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


class MAVLink_available_modes_message(_Message):  # noqa: N801 - pymavlink's naming
    id = MAVLINK_MSG_ID_AVAILABLE_MODES
    msgname = "AVAILABLE_MODES"
    fieldnames = ["number_modes", "mode_index", "standard_mode", "custom_mode", "properties", "mode_name"]
    ordered_fieldnames = ["custom_mode", "properties", "number_modes", "mode_index", "standard_mode", "mode_name"]
    fieldtypes = ["uint8_t", "uint8_t", "uint8_t", "uint32_t", "uint32_t", "char"]
    fielddisplays_by_name: dict[str, str] = {"properties": "bitmask"}
    fieldenums_by_name: dict[str, str] = {}
    fieldunits_by_name: dict[str, str] = {}
    native_format = bytearray(b"<IIBBBc")
    orders = [2, 3, 4, 0, 1, 5]
    lengths = [1, 1, 1, 1, 1, 1]
    array_lengths = [0, 0, 0, 0, 0, 35]
    crc_extra = 134
    unpacker = struct.Struct("<IIBBB35s")

    def __init__(self, number_modes: int, mode_index: int, standard_mode: int, custom_mode: int, properties: int,
                 mode_name: bytes):  # fmt: skip
        _Message.__init__(self)
        self.number_modes, self.mode_index, self.standard_mode = number_modes, mode_index, standard_mode
        self.custom_mode, self.properties = custom_mode, properties
        self._mode_name_raw = mode_name
        self.mode_name = mode_name.split(b"\x00", 1)[0].decode("ascii", errors="replace")

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(self.custom_mode, self.properties, self.number_modes, self.mode_index,
                                     self.standard_mode, self._mode_name_raw)  # fmt: skip
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


for _message in (MAVLink_protocol_version_message, MAVLink_available_modes_message):
    mavlink2.mavlink_map.setdefault(_message.id, _message)


def protocol_version() -> MAVLink_protocol_version_message:
    """MAVLink 2 only (every frame here is signed, which MAVLink 1 cannot be); no git hashes to give (zeros)."""
    return MAVLink_protocol_version_message(200, 200, 200, [0] * 8, [0] * 8)
