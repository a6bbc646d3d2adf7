"""A stand-in for QGroundControl with two links to the UUV: the radio and a link marked "High Latency".

    python tools/qgc_links.py --radio 14550 --modem 14551 --wall-s 300

The gateway with `uuv_modem_udp_target = "127.0.0.1:14551"` sends the UUV's radio on the first port and what the
USV's modem relays on the second. This follows QGroundControl's rules for a vehicle's links (its
VehicleLinkManager, read from its source; LinkRules below): a link is the vehicle's once a message of the vehicle
comes on it; a link that is not high latency is lost after 3.5 s without one (checked every second), a high-latency
link never; the first link is a normal link that is not lost, else the high-latency one. When the first link
changes from the high-latency link, MAV_CMD_CONTROL_HIGH_LATENCY 0 goes on it; when it changes to it, 1 goes on it
(QGroundControl's Vehicle: up to 3 tries, 120 s apart on a high-latency link, 3 s on another). Like a default
QGroundControl it signs nothing (the gateway signs) and sends its GCS HEARTBEAT every second on the normal link.

Prints one JSON line per event (wall seconds since the start, the link, what happened) and a summary line last:
the first link at the end, the UUV's HEARTBEATs and HIGH_LATENCY2s heard on each link, whether a command waits.
"""

from __future__ import annotations

import argparse
import json
import os
import select
import sys
import time
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav2  # noqa: E402

UUV = 1
RADIO, MODEM = "radio", "modem"  # the normal link and the high-latency one
COMM_LOST_S = 3.5  # QGroundControl's heartbeat timeout on a normal link
CHECK_PERIOD_S = 1.0  # how often it checks
ACK_TIMEOUT_S = {RADIO: 3.0, MODEM: 120.0}
MAX_TRIES = 3


@dataclass
class Command:
    link: str
    param1: float
    sent_s: float
    tries: int = 1


@dataclass
class LinkRules:
    """QGroundControl's choice of a vehicle's first link and its CONTROL_HIGH_LATENCY commands (no I/O; now_s in)."""

    heard_s: dict = field(default_factory=dict)  # link -> when the vehicle was last heard on it
    lost: set = field(default_factory=set)
    primary: str | None = None
    pending: Command | None = None
    next_check_s: float = 0.0
    events: list = field(default_factory=list)  # (now_s, link, what)

    def on_message(self, link: str, now_s: float) -> list[Command]:
        new = link not in self.heard_s
        self.heard_s[link] = now_s
        if new:
            self.events.append((now_s, link, "vehicle heard"))
            return self._update_primary(now_s)
        if link in self.lost:
            self.lost.discard(link)
            self.events.append((now_s, link, "communication regained"))
            return self._update_primary(now_s)
        return []

    def on_ack(self, now_s: float, result: int) -> None:
        if self.pending is not None:
            p = self.pending
            self.events.append((now_s, p.link, f"CONTROL_HIGH_LATENCY {p.param1:g} answered {result} after "
                                               f"{now_s - p.sent_s:.1f} s ({p.tries} tries)"))  # fmt: skip
            self.pending = None

    def tick(self, now_s: float) -> list[Command]:
        """The periodic check: lost links, the first link, a command to try again."""
        out = []
        if self.pending is not None and now_s - self.pending.sent_s > ACK_TIMEOUT_S[self.pending.link] * self.pending.tries:
            if self.pending.tries >= MAX_TRIES:
                self.events.append((now_s, self.pending.link, "CONTROL_HIGH_LATENCY unanswered"))
                self.pending = None
            else:
                self.pending.tries += 1
                out.append(self.pending)
        if now_s < self.next_check_s:
            return out
        self.next_check_s = now_s + CHECK_PERIOD_S
        for link, heard in self.heard_s.items():
            if link != MODEM and link not in self.lost and now_s - heard > COMM_LOST_S:
                self.lost.add(link)
                self.events.append((now_s, link, "communication lost"))
        return out + self._update_primary(now_s)

    def _best(self) -> str | None:
        if RADIO in self.heard_s and RADIO not in self.lost:
            return RADIO
        return MODEM if MODEM in self.heard_s else None

    def _update_primary(self, now_s: float) -> list[Command]:
        if self.primary == RADIO and RADIO not in self.lost:
            return []
        best = self._best()
        if best is None or best == self.primary:
            return []
        out = []
        if self.primary == MODEM:
            out.append(Command(MODEM, 0.0, now_s))  # stop the reports on the link it leaves
        self.primary = best
        self.events.append((now_s, best, "first link"))
        if best == MODEM:
            out.append(Command(MODEM, 1.0, now_s))  # start them on the link it takes
        if out:
            self.pending = out[-1]
        return out


def listen(radio_port: int, modem_port: int, wall_s: float, on_event=None, stop=None) -> tuple[LinkRules, dict]:
    """Play QGroundControl on the two UDP ports for wall_s (or until stop, a threading.Event, is set); on_event(t,
    link, what) for each event as it happens. Returns the rules' final state and the UUV's HEARTBEATs and
    HIGH_LATENCY2s heard on each link."""
    from pymavlink import mavutil

    conns = {link: mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                              dialect="common")  # fmt: skip
             for link, port in ((RADIO, radio_port), (MODEM, modem_port))}
    rules, t0, beats, told = LinkRules(), time.monotonic(), {RADIO: 0, MODEM: 0}, 0
    next_beat = 0.0

    def send(c: Command) -> None:
        conns[c.link].mav.command_long_send(UUV, 1, mav2.MAV_CMD_CONTROL_HIGH_LATENCY, 0, c.param1, 0, 0, 0, 0, 0, 0)
        rules.events.append((time.monotonic() - t0, c.link, f"CONTROL_HIGH_LATENCY {c.param1:g} sent (try {c.tries})"))

    try:
        while (now := time.monotonic() - t0) < wall_s and not (stop is not None and stop.is_set()):
            ready, _, _ = select.select([c.port for c in conns.values()], [], [], 0.05)
            for link, conn in conns.items():
                if conn.port not in ready:
                    continue
                while (m := conn.recv_msg()) is not None:
                    if m.get_srcSystem() != UUV or m.get_type() == "BAD_DATA":
                        continue
                    for c in rules.on_message(link, now):
                        send(c)
                    if m.get_type() in ("HEARTBEAT", "HIGH_LATENCY2"):
                        beats[link] += 1
                    if m.get_type() == "COMMAND_ACK" and m.command == mav2.MAV_CMD_CONTROL_HIGH_LATENCY:
                        rules.on_ack(now, m.result)
            for c in rules.tick(now):
                send(c)
            if now >= next_beat:  # QGroundControl's GCS heartbeat, on the normal link only
                conns[RADIO].mav.heartbeat_send(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                next_beat = now + 1.0
            for event in rules.events[told:]:
                if on_event is not None:
                    on_event(*event)
            told = len(rules.events)
    finally:
        for conn in conns.values():
            conn.close()
    return rules, beats


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--radio", type=int, default=14550, help="UDP port of the normal link (the gateway's udp_target)")
    ap.add_argument("--modem", type=int, default=14551, help="UDP port of the high-latency link (uuv_modem_udp_target)")
    ap.add_argument("--wall-s", type=float, default=300.0, help="how long to listen, wall seconds")
    a = ap.parse_args()

    def show(t: float, link: str, what: str) -> None:
        print(json.dumps({"t_wall_s": round(t, 2), "link": link, "event": what}), flush=True)

    rules, beats = listen(a.radio, a.modem, a.wall_s, show)
    print(json.dumps({"summary": True, "first_link": rules.primary, "heartbeats": beats,
                      "pending": rules.pending is not None}), flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
