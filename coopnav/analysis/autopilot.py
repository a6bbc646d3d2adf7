"""What the UUV's autopilot did: its modes over the run (uuv/autopilot/status, 1 Hz) and what it said
(MAVLink STATUSTEXT on uuv/mavlink/out: a battery failsafe, home reached, ...).

report.json's "autopilot": {"modes": [{"mode", "from_s", "to_s", "reason", "to"}], "texts": [{"t_s", "severity",
"text"}], "home_m": [north, east] (absent while unknown), "dark_s": when the UUV's battery cut-off switched it off
(absent if never)}; report.md's "UUV autopilot" section.
"""

from __future__ import annotations

from coopnav.acoustic.mavlink_frames import split_frames
from coopnav.mavlink import MavlinkCodec, mavlink2

STATUSTEXT_ID = mavlink2.MAVLINK_MSG_ID_STATUSTEXT
SEVERITIES = {v: k.removeprefix("MAV_SEVERITY_").lower() for k, v in vars(mavlink2).items()
              if k.startswith("MAV_SEVERITY_") and isinstance(v, int)}  # fmt: skip
_V2_MAGIC = 0xFD


def frames_with_ids(data: bytes, msg_ids) -> bytes:
    """The frames of these message ids among the MAVLink v2 frames in `data`, picked by their headers (a parse of
    every frame on a telemetry topic would cost the analysis ~1 s per hour of recording)."""
    return b"".join(f for f in split_frames(data) if f[0] == _V2_MAGIC and int.from_bytes(f[7:10], "little") in msg_ids)


def statustext_frames(data: bytes) -> bytes:
    """The STATUSTEXT frames among the MAVLink v2 frames in `data`."""
    return frames_with_ids(data, (STATUSTEXT_ID,))


class AutopilotLog:
    """Collects the recording's autopilot status changes and STATUSTEXTs (fed by the reader)."""

    def __init__(self):
        self.changes: list[tuple[float, str, str, str]] = []  # (t s, mode, return reason, to) where one changed
        self.last_t = 0.0
        self.home: tuple[float, float] | None = None
        self.texts: list[tuple[float, int, str]] = []
        self._codec = MavlinkCodec(255, 190, None, require_signed=False)  # reading only: no key to verify with

    def on_status(self, status, t_s: float) -> None:
        key = (status.mode, status.return_reason, status.return_to)
        if not self.changes or self.changes[-1][1:] != key:
            self.changes.append((t_s, *key))
        self.last_t = t_s
        if status.home_set:
            self.home = (status.home_north_m, status.home_east_m)

    def on_frames(self, data: bytes, t_s: float) -> None:
        frames = statustext_frames(data)
        if frames:
            for m in self._codec.parse(frames):
                self.texts.append((t_s, m.severity, m.text))

    def report(self) -> dict:
        if not self.changes:
            return {}
        ends = [t for t, *_ in self.changes[1:]] + [self.last_t]
        modes = [{"mode": mode, "from_s": t, "to_s": end, "reason": reason, "to": to}
                 for (t, mode, reason, to), end in zip(self.changes, ends, strict=True)]  # fmt: skip
        texts = [{"t_s": t, "severity": SEVERITIES.get(sev, str(sev)), "text": text} for t, sev, text in self.texts]
        return {"modes": modes, "texts": texts} | ({"home_m": list(self.home)} if self.home else {})


def autopilot_section(autopilot: dict) -> list[str]:
    """report.md's "UUV autopilot": the modes in order with their sim-time spans, then what it said."""
    if not autopilot.get("modes"):
        return []
    def why(m: dict) -> str:
        said = ", ".join(x for x in (m["reason"], f"to {m['to']}" if m.get("to") else "") if x)
        return f" ({said})" if said else ""

    spans = [f"{m['mode']}{why(m)} {m['from_s']:.0f}–{m['to_s']:.0f} s" for m in autopilot["modes"]]
    if "dark_s" in autopilot:
        spans.append(f"dark (battery cut off) from {autopilot['dark_s']:.0f} s")
    out = ["## UUV autopilot", "", "Modes (uuv/autopilot/status, sim time): " + " → ".join(spans) + "."]
    if "home_m" in autopilot:
        out[-1] += f" Home at north {autopilot['home_m'][0]:.1f} m, east {autopilot['home_m'][1]:.1f} m."
    out += [""] + [f"- {t['t_s']:.1f} s ({t['severity']}): {t['text']}" for t in autopilot.get("texts", [])]
    return [*out, ""] if autopilot.get("texts") else out
