"""The ground station's picture of the UUV: how old the newest UUV position a ground station has is, over the run.

A ground station hears of the UUV in three ways, everything the MAVLink gateway passes on: the UUV's own radio
telemetry (uuv/mavlink/out; silent under water with uuv_autopilot.radio_max_depth_m), the UUV's telemetry up the
modem, which the USV's relay passes on (usv/mavlink/relayed), and the USV's report of it as traffic
(ADSB_VEHICLE on usv/mavlink/out). A GLOBAL_POSITION_INT carries its estimate's time (time_boot_ms: sim time), as
does a HIGH_LATENCY2 (timestamp; it is also a heartbeat, as QGroundControl takes it),
an ADSB_VEHICLE the seconds since its position (tslc, whole seconds: up to 1 s older than it says). Heard at
the frame's stamp (the gateway forwards at once; its UDP leg is not in the recording).

report.json's "ground_station": {"positions": {source: n}, "heartbeats": {source: n}, "position_age_s": {"mean",
"p95", "max"} (sampled every second from the first position heard to the end of the run), "radio_silent_s" (of
those seconds, how many had no radio position in the last RADIO_SILENT_S), "position_age_radio_silent_s" (the age
over them), "heartbeat_gap_max_s" (the longest wait for a UUV HEARTBEAT by any path)}; {} without any.
"""

from __future__ import annotations

import numpy as np

from coopnav.analysis.autopilot import frames_with_ids
from coopnav.mavlink import SYSID_UUV, MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2

SOURCES = {"uuv/mavlink/out": "radio", "usv/mavlink/relayed": "modem", "usv/mavlink/out": "traffic"}
_UUV_IDS = (mav2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mav2.MAVLINK_MSG_ID_HEARTBEAT, mav2.MAVLINK_MSG_ID_HIGH_LATENCY2)
IDS = {
    "radio": _UUV_IDS,
    "modem": _UUV_IDS,
    "traffic": (mav2.MAVLINK_MSG_ID_ADSB_VEHICLE,),
}
RADIO_SILENT_S = 2.0  # no radio position for this long: the ground station depends on the modem and the USV
SAMPLE_S = 1.0


class GcsView:
    """Collects what a ground station heard of the UUV (fed by the reader, topic by topic)."""

    def __init__(self):
        self.positions: list[tuple[float, float, str]] = []  # (heard s, position's time s, source)
        self.heartbeats: list[tuple[float, str]] = []  # (heard s, source)
        self._codec = MavlinkCodec(255, 190, None, require_signed=False)  # reading only

    def on_frames(self, topic: str, data: bytes, heard_s: float) -> None:
        source = SOURCES[topic]
        frames = frames_with_ids(data, IDS[source])
        for m in self._codec.parse(frames) if frames else ():
            kind = m.get_type()
            if kind == "ADSB_VEHICLE":
                if m.ICAO_address == SYSID_UUV:
                    self.positions.append((heard_s, heard_s - m.tslc, source))
            elif m.get_srcSystem() != SYSID_UUV:
                continue
            elif kind == "GLOBAL_POSITION_INT":
                self.positions.append((heard_s, m.time_boot_ms / 1e3, source))
            elif kind == "HEARTBEAT":
                self.heartbeats.append((heard_s, source))
            elif kind == "HIGH_LATENCY2":  # both in one: what the UUV sends up the modem by default
                self.positions.append((heard_s, m.timestamp / 1e3, source))
                self.heartbeats.append((heard_s, source))

    def report(self, end_s: float) -> dict:
        if not self.positions:
            return {}
        heard = sorted(self.positions)
        t_heard = np.array([h for h, _, _ in heard])
        newest = np.maximum.accumulate([p for _, p, _ in heard])  # the newest position known once each is heard
        radio = np.array([h for h, _, s in heard if s == "radio"])
        t = np.arange(t_heard[0], max(end_s, t_heard[0]) + 1e-9, SAMPLE_S)
        age = t - newest[np.searchsorted(t_heard, t, side="right") - 1]
        last_radio = radio[np.maximum(np.searchsorted(radio, t, side="right") - 1, 0)] if len(radio) else None
        silent = np.ones(len(t), bool) if last_radio is None else (t - last_radio > RADIO_SILENT_S) | (t < radio[0])
        beats = sorted(h for h, _ in self.heartbeats)
        out = {
            "positions": {s: sum(1 for *_, x in heard if x == s) for s in SOURCES.values()},
            "heartbeats": {s: sum(1 for _, x in self.heartbeats if x == s) for s in ("radio", "modem")},
            "position_age_s": _stats(age),
            "radio_silent_s": float(silent.sum() * SAMPLE_S),
            "heartbeat_gap_max_s": float(np.max(np.diff([*beats, end_s]))) if beats else None,
        }
        if silent.any():
            out["position_age_radio_silent_s"] = _stats(age[silent])
        return out


def _stats(v: np.ndarray) -> dict:
    return {"mean": float(np.mean(v)), "p95": float(np.percentile(v, 95)), "max": float(np.max(v))}


def gcs_figures(view: dict) -> dict:
    """sweep.csv's gcs_* (sweep_def.GCS_METRICS) of report.json's "ground_station"; None where it has none."""
    silent = view.get("position_age_radio_silent_s")
    return {"position_age_s": view["position_age_s"]["mean"] if view else None,
            "position_age_radio_silent_s": silent["mean"] if silent else None,
            "heartbeat_gap_max_s": view.get("heartbeat_gap_max_s")}  # fmt: skip


def gcs_view_section(view: dict) -> list[str]:
    """report.md's "The ground station's view of the UUV"."""
    if not view:
        return []
    age, n = view["position_age_s"], view["positions"]
    line = (f"The newest UUV position a ground station had was {age['mean']:.1f} s old on average (p95 {age['p95']:.1f} "
            f"s, at most {age['max']:.1f} s; heard {n['radio']} times by radio, {n['modem']} up the modem, {n['traffic']} "
            "as the USV's traffic report)")
    silent = view.get("position_age_radio_silent_s")
    if silent:
        line += (f"; over the {view['radio_silent_s']:.0f} s without the UUV's radio {silent['mean']:.1f} s on average, at "
                 f"most {silent['max']:.1f} s")
    if view["heartbeat_gap_max_s"] is not None:
        line += f". The longest wait for a UUV HEARTBEAT: {view['heartbeat_gap_max_s']:.1f} s"
    return ["## The ground station's view of the UUV", "", line + ".", ""]
