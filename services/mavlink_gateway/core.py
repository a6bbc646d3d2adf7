"""Gateway core (no sockets, no Zenoh): verify, route, re-sign and throttle MAVLink frames.

Vehicle -> UDP: only frames with a valid vehicle signature pass; they are forwarded
byte-for-byte (a GCS without the key accepts signed frames unchecked). Streaming
telemetry is throttled per (system, message) on the wall clock, because at --speed max
the simulation runs many times faster than a GCS expects; everything else (mission
protocol, COMMAND_ACK, MISSION_ITEM_REACHED) always passes.
UDP -> vehicle: frames are routed by target_system (0 = every vehicle; frames without a
target, like the GCS HEARTBEAT, stay here; with uuv_via_usv the UUV's go to the USV, whose modem relays them) and re-signed with the deployment key on
signing link LINK_GATEWAY (signing_link: LINK_GATEWAY_MODEM for the high-latency link's core, another stream
for the same ground station), keeping the GCS's own system/component ids. With
accept_unsigned_udp = false, UDP frames must already carry a valid signature.
A submerged UUV's HEARTBEAT (or its HIGH_LATENCY2, which says the same: coopnav/high_latency.py) comes up the USV's
modem every few seconds (its acoustic telemetry period, 10 s of sim time by default), while a ground station wants one a second (QGroundControl declares a link lost after 3.5 s
without): the last one heard up the modem is sent again every HEARTBEAT_PERIOD_S of wall time, re-signed on
LINK_GATEWAY, for up to heartbeat_hold_s after it came (then the ground station sees the silence), until one comes
by radio again.
"""

from __future__ import annotations

from collections import Counter

from coopnav import high_latency
from coopnav.mavlink import LINK_GATEWAY, SYSID_UUV, VEHICLE_SYSIDS, MavlinkCodec

THROTTLED = {"HEARTBEAT", "SYS_STATUS", "ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "MISSION_CURRENT",
             "ADSB_VEHICLE", "HIGH_LATENCY2"}
HEARTBEAT_PERIOD_S = 1.0  # a held heartbeat's period (MAVLink's 1 Hz), wall clock


class GatewayCore:
    def __init__(self, key: bytes, vehicles: list[str], accept_unsigned: bool, telemetry_max_hz: float,
                 uuv_via_usv: bool = False, heartbeat_hold_s: float = 0.0,
                 signing_link: int = LINK_GATEWAY):  # fmt: skip
        self.key = key
        self.signing_link = signing_link
        self.heartbeat_hold_s = heartbeat_hold_s if uuv_via_usv else 0.0
        self.carriers = {v: ("usv" if v == "uuv" and uuv_via_usv else v) for v in vehicles}  # whose key a frame takes
        self.vehicles = {VEHICLE_SYSIDS[v]: v for v in vehicles}
        self.min_interval = 1.0 / telemetry_max_hz
        self.from_vehicles = {v: MavlinkCodec(0, 0, key, require_signed=True) for v in vehicles}
        self.from_udp = MavlinkCodec(0, 0, key, require_signed=not accept_unsigned)
        self._signers: dict[tuple[int, int], MavlinkCodec] = {}
        self._last_sent: dict[tuple[int, str], float] = {}
        self._modem_heartbeat: tuple[object, float] | None = None  # the UUV's last HEARTBEAT up the modem, wall s
        self._holder: MavlinkCodec | None = None
        self.counters: Counter[str] = Counter()

    def vehicle_to_udp(self, vehicle: str, data: bytes, now_wall_s: float, via_modem: bool = False) -> bytes:
        """A vehicle's frames (from its radio, or via_modem: the UUV's, relayed by the USV) -> the frames for UDP."""
        out = []
        for m in self.from_vehicles[vehicle].parse(data):
            if m.get_srcSystem() != VEHICLE_SYSIDS[vehicle]:
                self.counters["wrong_sysid"] += 1
                continue
            kind = m.get_type()
            if kind in ("HEARTBEAT", "HIGH_LATENCY2") and m.get_srcSystem() == SYSID_UUV:
                beat = m if kind == "HEARTBEAT" else high_latency.heartbeat_fields(m)  # what it says of the heartbeat
                self._modem_heartbeat = (beat, m.get_srcComponent(), now_wall_s) if via_modem else None  # radio: no hold
            if kind in THROTTLED:
                key = (m.get_srcSystem(), kind)
                if now_wall_s - self._last_sent.get(key, -1e9) < self.min_interval:
                    self.counters["throttled"] += 1
                    continue
                self._last_sent[key] = now_wall_s
            out.append(bytes(m.get_msgbuf()))
            self.counters["to_udp"] += 1
        return b"".join(out)

    def held_heartbeat(self, now_wall_s: float) -> bytes:
        """The UUV's last HEARTBEAT heard up the modem, again, if none went to UDP for HEARTBEAT_PERIOD_S and it
        came at most heartbeat_hold_s ago (else b"")."""
        if self._modem_heartbeat is None or not self.heartbeat_hold_s:
            return b""
        hb, compid, heard_s = self._modem_heartbeat
        key = (SYSID_UUV, "HEARTBEAT")
        last_beat = max(self._last_sent.get(key, -1e9), self._last_sent.get((SYSID_UUV, "HIGH_LATENCY2"), -1e9))
        if now_wall_s - heard_s > self.heartbeat_hold_s or now_wall_s - last_beat < HEARTBEAT_PERIOD_S:
            return b""
        self._last_sent[key] = now_wall_s
        if self._holder is None:
            self._holder = MavlinkCodec(SYSID_UUV, compid, self.key, LINK_GATEWAY)
        self.counters["heartbeats_held"] += 1
        return self._holder.pack(self._holder.mav.heartbeat_encode(hb.type, hb.autopilot, hb.base_mode, hb.custom_mode,
                                                                   hb.system_status))  # fmt: skip

    def udp_to_vehicles(self, data: bytes) -> dict[str, bytes]:
        """UDP frames -> {carrier: frames} for <carrier>/mavlink/in/qgc (the target vehicle, or the USV relaying)."""
        out: dict[str, list[bytes]] = {}
        for m in self.from_udp.parse(data):
            target = getattr(m, "target_system", None)
            if target is None:
                self.counters["untargeted"] += 1  # GCS heartbeat etc.: nothing for the vehicles
                continue
            targets = list(self.vehicles) if target == 0 else [target] if target in self.vehicles else []
            if not targets:
                self.counters["unknown_target"] += 1
                continue
            signer = self._signer(m.get_srcSystem(), m.get_srcComponent())
            frame = signer.pack(m)
            for carrier in dict.fromkeys(self.carriers[self.vehicles[sysid]] for sysid in targets):
                out.setdefault(carrier, []).append(frame)  # a broadcast once to the USV (its relay passes none)
                self.counters["to_vehicle"] += 1
        return {v: b"".join(frames) for v, frames in out.items()}

    def _signer(self, sysid: int, compid: int) -> MavlinkCodec:
        codec = self._signers.get((sysid, compid))
        if codec is None:
            codec = self._signers[(sysid, compid)] = MavlinkCodec(sysid, compid, self.key, self.signing_link)
        return codec

    def rejected(self) -> Counter:
        total = Counter()
        for c in (*self.from_vehicles.values(), self.from_udp):
            total.update({k: v for k, v in c.counters.items() if k not in ("accepted", "sent")})
        return total
