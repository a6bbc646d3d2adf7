"""Acoustic payloads shared by both sides of the link (pure: struct + numpy, no zenoh).

`coopnav.acoustic.usbl_fix` — the 30-byte USBL fix frame (USV -> UUV).
`coopnav.acoustic.mavlink_frames` — MAVLink frames in fragments of a modem's frame size (both ways).
"""

from coopnav.acoustic.usbl_fix import KIND as USBL_FIX_KIND
from coopnav.acoustic.usbl_fix import SIZE as USBL_FIX_SIZE
from coopnav.acoustic.usbl_fix import UsblFixPayload, decode, encode

__all__ = ["USBL_FIX_KIND", "USBL_FIX_SIZE", "UsblFixPayload", "decode", "encode"]
