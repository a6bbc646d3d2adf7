"""MAVLink v2 (common dialect) without a link: pack, parse, sign and verify frames.

Frames travel as `MavlinkFrame` protobuf messages on Zenoh (vehicle -> GCS on
`<vehicle>/mavlink/out`, GCS -> vehicle on `<vehicle>/mavlink/in/<source>`), so
pymavlink is used only as a codec, never as a connection.

Signing (MAVLink 2 message signing): every frame is signed with the deployment's
32-byte secret key, loaded from `deploy/keys/<name>.key` (see `load_key`; create one
with `coopnav mission keygen`). `MavlinkCodec.parse` verifies every frame itself
(signature first, then the per-stream timestamp) so a forged frame can never advance
a stream's replay window, and counts each rejection by reason:

  bad_data       framing/CRC errors, garbage bytes (pymavlink robust_parsing BAD_DATA)
  truncated      a partial frame at the end of a payload
  unknown        a well-formed frame of a message id outside the common dialect
  unsigned       a valid frame without a signature while signing is required
  bad_signature  wrong key, or bytes changed after signing (tampered)
  replayed       timestamp not newer than the last accepted one of its stream
  stale          a new stream whose timestamp is > 60 s behind the newest seen

System ids (MAVLink sysid / compid) used by coopnav:
  UUV autopilot 1/1, USV follower 2/1, the USV's modem relay 2/191, ground stations 255/190.
Signing link ids separate the senders sharing sysid 255: the coopnav GCS client 1,
the QGroundControl gateway 2, the scripted operator 3; the vehicles sign their telemetry with link id 0, and
what the UUV answers through the acoustic modem with link id 4 (its own stream: those frames arrive seconds
after telemetry signed later, which one stream's replay window would refuse), and its telemetry under water with
link id 6 (answers go to the modem ahead of telemetry signed before them). The USV's relay signs on link id 5:
as 2/191 what it sends the UUV (a stored mission upload), and as 1/1 its answers to a ground station's upload for
the UUV, which it takes in the UUV's place (services/usv_usbl/upload_store.py).
"""

from __future__ import annotations

import hashlib
import os
import secrets
import struct
import time
from collections import Counter
from pathlib import Path
from typing import Annotated

from pydantic import AfterValidator

os.environ.setdefault("MAVLINK20", "1")  # before any pymavlink import
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from coopnav import DEPLOY_DIR  # noqa: E402

SYSID_UUV = 1
SYSID_USV = 2
SYSID_GCS = 255
COMP_AUTOPILOT = mavlink2.MAV_COMP_ID_AUTOPILOT1  # 1
COMP_GCS = mavlink2.MAV_COMP_ID_MISSIONPLANNER  # 190
COMP_RELAY = mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER  # 191: the USV's modem relay, handing uploads on to the UUV
LINK_VEHICLE = 0
LINK_GCS_CLIENT = 1
LINK_GATEWAY = 2
LINK_OPERATOR = 3
LINK_ACOUSTIC = 4
LINK_RELAY = 5
LINK_ACOUSTIC_TELEMETRY = 6
LINK_GATEWAY_MODEM = 7  # the gateway's high-latency link: frames for the UUV by the USV's modem
VEHICLE_SYSIDS = {"uuv": SYSID_UUV, "usv": SYSID_USV}
# HEARTBEAT custom_mode of each vehicle: the index of its autopilot's mode / follower's state.
CUSTOM_MODES = {
    "uuv": ("idle", "mission", "hold", "abort", "complete", "return"),
    "usv": ("wait", "follow", "hold", "seek", "station"),
}

KEY_DIR = DEPLOY_DIR / "keys"
DEFAULT_KEY = "default"
KEY_BYTES = 32
SIGNING_EPOCH_S = 1420070400  # 2015-01-01T00:00:00Z, the MAVLink signing epoch
NEW_STREAM_WINDOW = 6_000_000  # 60 s in 10 us units, as pymavlink / the MAVLink spec
_SIGNED = mavlink2.MAVLINK_IFLAG_SIGNED
_TS = struct.Struct("<IH")


class SigningKeyError(Exception):
    """A missing or malformed key file (one readable line)."""


# ---------------------------------------------------------------------- keys
def key_path(name_or_path: str = DEFAULT_KEY) -> Path:
    """A key name ("default" -> deploy/keys/default.key) or an explicit file path."""
    p = Path(name_or_path)
    if p.suffix == ".key" or os.sep in name_or_path or p.exists():
        return p
    return KEY_DIR / f"{name_or_path}.key"


def load_key(name_or_path: str = DEFAULT_KEY) -> bytes:
    """Read a key file: '#' comment lines and one line of 64 hex digits (32 bytes)."""
    path = key_path(name_or_path)
    try:
        text = path.read_text()
    except OSError as e:
        raise SigningKeyError(
            f"{path}: cannot read MAVLink signing key ({e.strerror}); create one with `coopnav mission keygen`"
        ) from None
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.strip().startswith("#")]
    if len(lines) != 1:
        raise SigningKeyError(f"{path}: expected exactly one line of 64 hex digits, found {len(lines)} non-comment lines")
    try:
        key = bytes.fromhex(lines[0])
    except ValueError:
        raise SigningKeyError(f"{path}: key is not hexadecimal") from None
    if len(key) != KEY_BYTES:
        raise SigningKeyError(f"{path}: key has {len(key)} bytes, expected {KEY_BYTES}")
    return key


def _readable_key(name_or_path: str) -> str:
    try:
        load_key(name_or_path)
    except SigningKeyError as e:
        raise ValueError(str(e)) from None
    return name_or_path


#: Config field type for a signing key name or path: validated by loading the key.
SigningKeyName = Annotated[str, AfterValidator(_readable_key)]


def write_key(path: Path, key: bytes | None = None, overwrite: bool = False, note: str = "") -> Path:
    """Write a new random (or given) key file with mode 0600."""
    key = key if key is not None else secrets.token_bytes(KEY_BYTES)
    path = Path(path)
    if path.exists() and not overwrite:
        raise SigningKeyError(f"{path}: already exists (use --force to replace it)")
    path.parent.mkdir(parents=True, exist_ok=True)
    header = "# coopnav MAVLink 2 signing key (32 bytes, hex). Share it only with this deployment's GCS.\n"
    if note:
        header += f"# {note}\n"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(header + key.hex() + "\n")
    return path


def wall_timestamp() -> int:
    """Signing timestamp now: 10 us units since 2015-01-01 (the GCS side's clock)."""
    return int((time.time() - SIGNING_EPOCH_S) * 100_000)


# ---------------------------------------------------------------------- codec
class _Sink:
    def __init__(self) -> None:
        self.data = bytearray()

    def write(self, b: bytes) -> None:
        self.data += b


class MavlinkCodec:
    """Packs (and signs) outgoing messages; parses and verifies incoming bytes.

    Never raises on input bytes: anything rejected is counted in `counters`.
    """

    def __init__(
        self,
        sysid: int,
        compid: int,
        key: bytes | None,
        link_id: int = 0,
        require_signed: bool = True,
        initial_timestamp: int | None = None,
    ):
        if require_signed and key is None:
            raise ValueError("a key is required to verify signed frames")
        self.key = key
        self.require_signed = require_signed
        self._sink = _Sink()
        self._tx = mavlink2.MAVLink(self._sink, srcSystem=sysid, srcComponent=compid)
        if key is not None:
            self._tx.signing.secret_key = key
            self._tx.signing.link_id = link_id
            self._tx.signing.sign_outgoing = True
            self._tx.signing.timestamp = wall_timestamp() if initial_timestamp is None else initial_timestamp
        # The receiver decodes without pymavlink's own signing check; verify() does it.
        self._rx = mavlink2.MAVLink(None)
        self._rx.robust_parsing = True
        self.stream_timestamps: dict[tuple[int, int, int], int] = {}
        self.newest_timestamp = 0
        self.counters: Counter[str] = Counter()

    @property
    def mav(self) -> mavlink2.MAVLink:
        """The sending MAVLink object: use its `*_encode` helpers to build messages."""
        return self._tx

    @property
    def sysid(self) -> int:
        return self._tx.srcSystem

    def pack(self, msg) -> bytes:
        self._sink.data = bytearray()
        self._tx.send(msg)
        self.counters["sent"] += 1
        return bytes(self._sink.data)

    def pack_all(self, msgs) -> bytes:
        return b"".join(self.pack(m) for m in msgs)

    # ------------------------------------------------------------------ receive
    def parse(self, data: bytes) -> list:
        """Every accepted message in `data` (whole frames; leftovers are dropped)."""
        out = []
        try:
            msgs = self._rx.parse_buffer(bytes(data)) or []
        except Exception:  # pymavlink raises on some corrupt headers even in robust mode
            msgs = []
            self.counters["bad_data"] += 1
        if self._rx.buf_len() > 0:
            self.counters["truncated"] += 1
        self._reset_rx()
        for m in msgs:
            reason = self.verify(m)
            if reason:
                self.counters[reason] += 1
            else:
                self.counters["accepted"] += 1
                out.append(m)
        return out

    def _reset_rx(self) -> None:
        self._rx.buf = bytearray()
        self._rx.buf_index = 0
        self._rx.expected_length = mavlink2.HEADER_LEN_V1 + 2
        self._rx.have_prefix_error = False

    def verify(self, m) -> str:
        """'' if acceptable, else the rejection reason."""
        kind = m.get_type()
        if kind == "BAD_DATA":
            return "bad_data"
        if kind == "UNKNOWN" or isinstance(m, mavlink2.MAVLink_unknown):
            return "unknown"
        buf = bytes(m.get_msgbuf())
        signed = buf[0] == mavlink2.PROTOCOL_MARKER_V2 and (buf[2] & _SIGNED)
        if not signed:
            return "unsigned" if self.require_signed else ""
        if self.key is None:
            return ""  # no key: accept signed frames unchecked (like any unkeyed MAVLink receiver)
        digest = hashlib.sha256(self.key + buf[:-6]).digest()[:6]
        if digest != buf[-6:]:
            return "bad_signature"
        lo, hi = _TS.unpack(buf[-12:-6])
        timestamp = lo | (hi << 32)
        stream = (buf[-13], m.get_srcSystem(), m.get_srcComponent())
        last = self.stream_timestamps.get(stream)
        if last is not None and timestamp <= last:
            return "replayed"
        if last is None and timestamp + NEW_STREAM_WINDOW < self.newest_timestamp:
            return "stale"
        self.stream_timestamps[stream] = timestamp
        self.newest_timestamp = max(self.newest_timestamp, timestamp)
        return ""


def frame_message(data: bytes, source: str):
    """A MavlinkFrame protobuf for `data` (header stamps are filled by the publisher)."""
    from coopnav.schemas import msgs

    return msgs.MavlinkFrame(data=data, source=source)


from coopnav import mavlink_extra  # noqa: E402, F401 - adds the messages the common dialect lacks to its map
