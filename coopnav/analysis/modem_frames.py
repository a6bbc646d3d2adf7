"""MAVLink frames through the acoustic modem: how many each end put together from its fragments, how many of them it
rebuilt from a parity fragment (coopnav/acoustic/mavlink_frames.py), and how many it never completed (more of a
frame's fragments lost than its parity covers), from the last counters the two ends reported on sys/status: the
UUV's autopilot for the frames down (`acoustic:`), the USV's relay for those up (`relay:`). A restarted process
counts from zero again: the figures are then its last life's.

report.json's "modem_frames": {"down": {"frames", "rebuilt", "incomplete"}, "up": {...}}, a direction only if frames
crossed it; {} without any (an `ideal` run's frames cross too, each in one fragment).
"""

from __future__ import annotations

ENDS = {"down": ("uuv_autopilot", "acoustic:"), "up": ("usv_usbl", "relay:")}  # the receiving end of each direction
STATUS_TOPICS = tuple(f"sys/status/{node}" for node, _ in ENDS.values())


def modem_frames(node_counters: dict[str, dict]) -> dict:
    out = {}
    for direction, (node, prefix) in ENDS.items():
        c = node_counters.get(node, {})
        if c.get(prefix + "frames", 0):
            out[direction] = {"frames": c[prefix + "frames"], "rebuilt": c.get(prefix + "frames_rebuilt", 0),
                              "incomplete": c.get(prefix + "frame_incomplete", 0)}  # fmt: skip
    return out


def modem_figures(report: dict) -> dict:
    """sweep.csv's modem_* (sweep_def.MODEM_METRICS) of report.json's "modem_frames"; None where nothing crossed."""
    if not report:
        return dict.fromkeys(("frames_down", "frames_up", "rebuilt_pct", "incomplete_pct"))
    frames = sum(f["frames"] for f in report.values())
    begun = frames + sum(f["incomplete"] for f in report.values())
    return {"frames_down": report.get("down", {}).get("frames", 0), "frames_up": report.get("up", {}).get("frames", 0),
            "rebuilt_pct": 100.0 * sum(f["rebuilt"] for f in report.values()) / frames,
            "incomplete_pct": 100.0 * sum(f["incomplete"] for f in report.values()) / begun}  # fmt: skip


def modem_frames_section(report: dict) -> list[str]:
    """report.md's "MAVLink through the modem"."""
    if not report:
        return []
    words = {"down": "down to the UUV", "up": "up to the USV"}
    parts = [f"{f['frames']} {words[d]} ({f['rebuilt']} of them rebuilt from their parity fragment; {f['incomplete']} "
             "more begun but never completed)" for d, f in report.items()]  # fmt: skip
    return ["## MAVLink through the modem", "", "Frames put together from their fragments: " + "; ".join(parts) + ".", ""]
