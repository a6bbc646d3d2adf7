"""Store and forward of a mission upload at the USV's relay (services/usv_usbl/upload_store.py,
upload_delivery.py, relay.py): the ground station's upload is answered at once in the UUV's name, and the relay
hands it on to the UUV's own autopilot (AutopilotCore, as in the vehicle) through a modem stand-in that delays,
drops and duplicates chosen transmissions."""

from __future__ import annotations

import heapq

from coopnav import mission as M
from coopnav.acoustic.mavlink_frames import TIMEOUT_NS, Fragmenter, Reassembler
from coopnav.geoframe import TangentPlane
from coopnav.mavlink import COMP_GCS, LINK_OPERATOR, SYSID_GCS, MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2
from coopnav.mission_upload import MissionUpload
from coopnav.survey import MissionSpec, plan_lawnmower
from services.usv_usbl import relay_storage
from services.usv_usbl.relay import MavlinkRelay
from services.usv_usbl.upload_delivery import UploadDelivery
from services.usv_usbl.upload_store import StoredUpload
from services.uuv_autopilot.config import AutopilotConfig
from services.uuv_autopilot.core import AutopilotCore

KEY = bytes(range(32))
GEO = TangentPlane((37.5, 129.5))
S = 1_000_000_000
STEP_NS = S // 10  # the clock's ticks


def survey_items(east_m=(0, 60)):
    return plan_lawnmower(MissionSpec(area_north_m=(20, 120), area_east_m=east_m, altitude_m=20), GEO).items


def verdict_s(ground: Ground) -> float:
    """The delivery's time from the relay's verdict ("UUV took the mission: N items, T s")."""
    return float(ground.texts()[-1].split(", ")[1].split(" s")[0])


def make_relay(frame_bytes: int = 64, **kw) -> MavlinkRelay:
    args = dict(fragment_interval_ns=512_000_000, store_uploads=True, reply_age_ns=2 * S, retry_ns=30 * S, tries=5)
    return MavlinkRelay(KEY, frame_bytes, S, TIMEOUT_NS, resend_min_ns=5 * S, **{**args, **kw})


class Ground:
    """A ground station by radio: its frames to the relay, the relay's answers back at once."""

    def __init__(self, relay: MavlinkRelay):
        self.relay = relay
        self.codec = MavlinkCodec(SYSID_GCS, COMP_GCS, KEY, LINK_OPERATOR)
        self.heard: list = []

    def hear(self, data: bytes) -> list:
        msgs = self.codec.parse(data)
        self.heard += msgs
        return msgs

    def upload(self, items, t_ns: int, mission_type: int = M.MISSION_TYPE) -> int:
        up = MissionUpload(self.codec.mav, 1, items, mission_type)
        out, rounds = self.codec.pack(up.last), 0
        while up.result is None:
            answers = self.hear(self.relay.down(out, t_ns, t_ns))
            out = b"".join(self.codec.pack(n) for n in map(up.on_message, answers) if n is not None)
            rounds += 1
            assert out or up.result is not None, "the relay's handshake stalled"
        assert rounds == len(items) + 1  # every answer came at once, by radio
        return up.result

    def texts(self) -> list[str]:
        return [m.text for m in self.heard if m.get_type() == "STATUSTEXT"]


class Modem:
    """The acoustic link between the relay and the UUV's autopilot: a fixed delay each way; the k-th transmission
    down (or up) dropped if in drop_down (drop_up), every one down delivered twice with duplicate_down, the k-th up
    later by slow_up[k]."""

    def __init__(self, relay: MavlinkRelay, uuv: AutopilotCore, ground: Ground, delay_ns: int = S,
                 drop_down=(), drop_up=(), duplicate_down: bool = False, slow_up=None):  # fmt: skip
        self.relay, self.uuv, self.ground, self.delay_ns = relay, uuv, ground, delay_ns
        self.drop = {"down": set(drop_down), "up": set(drop_up)}
        self.duplicate_down = duplicate_down
        self.slow_up = slow_up or {}  # k-th transmission up -> extra delay, ns
        self.sent = {"down": 0, "up": 0}
        self.in_flight: list = []  # (rx, order, direction, fragment)
        self.order = 0
        self._uuv_rx, self._uuv_tx = Reassembler(TIMEOUT_NS), Fragmenter(64)
        self.frames_to_uuv: list = []  # every message the UUV took, in order

    def _transmit(self, direction: str, fragment: bytes, tx_ns: int) -> None:
        self.sent[direction] += 1
        if self.sent[direction] in self.drop[direction]:
            return
        extra = self.slow_up.get(self.sent[direction], 0) if direction == "up" else 0
        for _ in range(2 if direction == "down" and self.duplicate_down else 1):
            self.order += 1
            heapq.heappush(self.in_flight, (tx_ns + self.delay_ns + extra, self.order, direction, fragment))

    def run(self, start_ns: int, end_ns: int) -> None:
        for t in range(start_ns, end_ns, STEP_NS):
            self.ground.hear(self.relay.tick(t)[0])
            for tx, f in self.relay.release(t):
                self._transmit("down", f, tx)
            while self.in_flight and self.in_flight[0][0] <= t:
                rx, _, direction, f = heapq.heappop(self.in_flight)
                if direction == "up":
                    self.ground.hear(self.relay.up(f, rx))
                    continue
                frame = self._uuv_rx.add(f, rx)
                if frame is None:
                    continue
                self.frames_to_uuv += MavlinkCodec(0, 0, KEY).parse(frame)
                for g in self._uuv_tx.fragments(self.uuv.on_mavlink(frame, self.uuv.acoustic_codec)):
                    self._transmit("up", g, t)


def setup(window: int = 1, **modem_kw):
    relay = make_relay(window=window)
    uuv = AutopilotCore(AutopilotConfig(), GEO, KEY)
    ground = Ground(relay)
    return relay, uuv, ground, Modem(relay, uuv, ground, **modem_kw)


def stored_on_the_uuv(uuv: AutopilotCore, items) -> bool:
    codec = MavlinkCodec(255, 190, KEY, 1)
    return uuv.server.items == [M.from_item_int(M.to_item_int(codec.mav, it, 1, 1)) for it in items]


def items_sent(modem: Modem) -> list[int]:
    return [m.seq for m in modem.frames_to_uuv if m.get_type() == "MISSION_ITEM_INT"]


def test_the_ground_stations_upload_is_taken_at_once_and_the_uuv_gets_it_through_the_modem():
    relay, uuv, ground, modem = setup()
    items = survey_items()
    assert ground.upload(items, 100 * S) == mav2.MAV_MISSION_ACCEPTED
    assert ground.texts() == [f"stored at the USV for the UUV: {len(items)} items"]
    assert uuv.server.items == []  # nothing has crossed yet
    modem.run(100 * S, 400 * S)
    assert stored_on_the_uuv(uuv, items)
    assert items_sent(modem) == list(range(len(items)))  # each item once, in order
    (verdict,) = ground.texts()[1:]
    assert verdict.startswith(f"UUV took the mission: {len(items)} items, ") and verdict.endswith(" s")
    counters = relay.all_counters()
    assert (counters["upload_stored"], counters["upload_delivered"], counters["upload_resends"]) == (1, 1, 0)
    # each round trip: the 1 s relay latency or 2 s reply age, a 1 s delay each way, the item's two fragments
    elapsed = float(verdict.split(", ")[1].split(" s")[0])
    assert 4 * (len(items) + 1) <= elapsed <= 6 * (len(items) + 1)
    assert relay.idle


def test_lost_transmissions_are_sent_again_after_the_silence_and_a_lost_last_ack_is_answered_again():
    items = survey_items()
    n_up = len(items) + 1  # the UUV's requests and its ACK, one fragment each
    # down: the count's fragment (the 1st) and one of an item's (the 6th); up: the UUV's last ACK
    relay, uuv, ground, modem = setup(drop_down={1, 6}, drop_up={n_up})
    ground.upload(items, 0)
    modem.run(0, 600 * S)
    assert stored_on_the_uuv(uuv, items)
    assert ground.texts()[-1].startswith(f"UUV took the mission: {len(items)} items")
    counters = relay.all_counters()
    # one-fragment frames (64-byte modem frames) go again as fresh copies: the last item's, which the UUV had, is
    # answered with its ACK again
    assert counters["upload_delivered"] == 1 and counters["upload_resends"] == 3
    assert items_sent(modem).count(len(items) - 1) == 2


def test_duplicated_deliveries_are_dropped_by_the_uuvs_reassembler():
    items = survey_items()
    relay, uuv, ground, modem = setup(duplicate_down=True)
    ground.upload(items, 0)
    modem.run(0, 400 * S)
    assert stored_on_the_uuv(uuv, items)
    assert relay._as_relay.counters["sent"] == 1 + len(items)  # the count and every item once
    assert modem._uuv_rx.counters["fragment_duplicate"] == modem.sent["down"]  # each second copy


def test_a_late_answer_and_the_echo_of_the_resend_it_caused_do_not_double_the_items_after_it():
    items = survey_items()
    relay, uuv, ground, modem = setup(slow_up={2: 40 * S})  # the UUV's request for item 1 comes 40 s late
    ground.upload(items, 0)
    modem.run(0, 400 * S)
    assert stored_on_the_uuv(uuv, items)
    # item 0 went again after 30 s of silence; the UUV asked for item 1 again; its first request, late, is older
    # than that in the UUV's signing stream: refused by the relay's replay window
    assert items_sent(modem) == [0, 0, *range(1, len(items))]
    counters = relay.all_counters()
    assert (counters["upload_resends"], counters["up:replayed"]) == (1, 1)


def test_a_repeated_request_is_not_answered_only_a_later_one_or_the_silence():
    relay = make_relay()
    uuv = MavlinkCodec(1, 1, KEY, 4)
    delivery = UploadDelivery(relay._as_relay.mav, StoredUpload(survey_items(), M.MISSION_TYPE, (255, 190), 0), 0,
                              30 * S, 2)  # fmt: skip

    def request(seq: int):
        return uuv.parse(uuv.pack(uuv.mav.mission_request_int_encode(2, 191, seq, M.MISSION_TYPE)))[0]

    assert delivery.on_reply(request(1), S) == []  # before the first item was asked for: an older upload's
    assert [m.seq for m in delivery.on_reply(request(0), S)] == [0]
    assert [m.seq for m in delivery.on_reply(request(1), 2 * S)] == [1]
    assert delivery.on_reply(request(1), 3 * S) == [] and delivery.repeated_requests == 1
    assert delivery.deadline_ns == 32 * S and [m.seq for m in delivery.on_silence(32 * S)] == [1]
    assert delivery.on_silence(62 * S) == [] and delivery.failed  # two sends of it: given up


def test_the_uuvs_refusal_comes_to_the_ground_station_as_a_statustext():
    relay, uuv, ground, modem = setup()
    items = survey_items()
    items[2] = M.waypoint(items[2].seq, 37.5, 129.5, 5000.0)  # an altitude beyond the UUV's limits
    assert ground.upload(items, 0) == mav2.MAV_MISSION_ACCEPTED  # stored: the relay does not know the UUV's limits
    modem.run(0, 200 * S)
    assert uuv.server.items == [] and ground.texts()[-1] == "UUV refused the mission: INVALID_PARAM7"
    assert relay.all_counters()["upload_refused"] == 1


def test_a_silent_uuv_fails_the_delivery_after_its_tries():
    relay, uuv, ground, modem = setup(drop_down=set(range(1, 100)))
    ground.upload(survey_items(), 0)
    modem.run(0, 200 * S)
    assert ground.texts()[-1] == "mission not delivered: UUV silent after count"
    assert modem.sent["down"] == 5 and relay.all_counters()["upload_failed"] == 1 and relay.idle
    # sent at 1, 31, 61, 91 and 121 s of data time (the 1 s latency, then every 30 s); given up at 151 s


def test_a_new_upload_replaces_the_one_on_its_way():
    relay, uuv, ground, modem = setup()
    first, second = survey_items(), survey_items()[:4]
    ground.upload(first, 0)
    modem.run(0, 20 * S)
    ground.upload(second, 20 * S)
    modem.run(20 * S, 200 * S)
    assert stored_on_the_uuv(uuv, second)
    counters = relay.all_counters()
    assert (counters["upload_superseded"], counters["upload_delivered"]) == (1, 1)


def test_the_store_answers_as_the_uuvs_mission_server_would():
    relay = make_relay(max_items=10)
    g = Ground(relay)
    codec = g.codec

    def send(*msgs):
        return g.hear(relay.down(codec.pack_all(msgs), 0, 0))

    (ack,) = send(codec.mav.mission_count_encode(1, 1, 11, M.MISSION_TYPE))
    assert (ack.get_type(), ack.type) == ("MISSION_ACK", mav2.MAV_MISSION_NO_SPACE)
    assert (ack.get_srcSystem(), ack.target_system) == (1, SYSID_GCS)  # in the UUV's name, to the ground station
    (req,) = send(codec.mav.mission_count_encode(1, 1, 2, M.MISSION_TYPE))
    assert (req.get_type(), req.seq) == ("MISSION_REQUEST_INT", 0)
    items = [M.to_item_int(codec.mav, it, 1, 1) for it in survey_items()[:2]]
    (req,) = send(items[1])  # skipped one: asked for again
    assert req.seq == 0
    assert [m.seq for m in send(items[0])] == [1]
    ack, text = send(items[1])
    assert (ack.type, text.text) == (mav2.MAV_MISSION_ACCEPTED, "stored at the USV for the UUV: 2 items")
    (again,) = send(items[1])  # its ACK lost on the radio: the last item again is answered again
    assert again.get_type() == "MISSION_ACK" and again.type == mav2.MAV_MISSION_ACCEPTED
    assert relay.all_counters()["upload_stored"] == 1
    # downloads and clears are the UUV's: relayed, not answered here
    assert send(codec.mav.mission_request_list_encode(1, 1, M.MISSION_TYPE)) == []
    assert send(codec.mav.mission_clear_all_encode(1, 1, M.MISSION_TYPE)) == []
    assert relay.counters["relayed_down"] == 2


def test_rally_points_are_stored_and_delivered_the_same_way():
    relay, uuv, ground, modem = setup()
    rally = [M.rally_point(0, 37.5005, 129.5005), M.rally_point(1, 37.501, 129.4995)]
    assert ground.upload(rally, 0, M.RALLY_TYPE) == mav2.MAV_MISSION_ACCEPTED
    modem.run(0, 100 * S)
    assert len(uuv.server.rally_ne) == 2 and uuv.server.items == []
    assert ground.texts()[-1].startswith("UUV took the rally list: 2 items")


def test_a_window_of_items_crosses_at_once_and_a_loss_goes_back_to_the_first_item_missing():
    items = survey_items(east_m=(0, 150))  # 10 items
    times = {}
    for window in (1, 4):
        relay, uuv, ground, modem = setup(window)
        ground.upload(items, 0)
        modem.run(0, 400 * S)
        assert stored_on_the_uuv(uuv, items) and items_sent(modem) == list(range(len(items)))
        times[window] = verdict_s(ground)
    assert times[4] < 0.5 * times[1], times  # the round trips overlap
    # item 2 lost: items 3.. came early and were kept by the UUV, which asked for 2 again; at its second repeat
    # item 2 went again (not after 20 s of silence), and the third repeat was not answered; then the UUV had 0-5
    relay, uuv, ground, modem = setup(4, drop_down={4})  # after the count and items 0 and 1 (a 64-byte frame each)
    ground.upload(items, 0)
    modem.run(0, 400 * S)
    assert stored_on_the_uuv(uuv, items) and modem.sent["down"] == 1 + len(items) + 1
    assert items_sent(modem) == [0, 1, 3, 4, 5, 2, *range(6, len(items))]
    counters = relay.all_counters()
    assert (counters["upload_fast_resends"], counters["upload_resends"], counters["upload_repeated_requests"]) == (1, 0, 3)
    assert verdict_s(ground) < times[4] + 10  # the silence would have cost 20 s


def test_a_restarted_relay_hands_the_stored_upload_on_again_and_the_uuv_takes_it_without_a_change():
    items = survey_items()
    relay, uuv, ground, modem = setup(4)
    ground.upload(items, 0)
    assert relay.stored_changed and relay.pending_upload is not None
    kept = relay_storage.encode(relay.pending_upload, "short/seed 1")
    modem.run(0, 200 * S)
    assert stored_on_the_uuv(uuv, items) and relay.pending_upload is None
    assert relay_storage.decode(relay_storage.encode(None, "k"))["upload"] is None  # what is kept once it is done
    version = uuv.server.version
    # the process died before the UUV's ACK came (say): its successor finds the upload and hands it on again
    state = relay_storage.decode(kept)
    assert state["run_key"] == "short/seed 1" and state["upload"].items == relay_storage.decode(kept)["upload"].items
    again = make_relay(window=4)
    modem2 = Modem(again, uuv, Ground(again))
    again.resume(state["upload"], 300 * S)
    modem2.run(300 * S, 400 * S)
    assert modem2.ground.texts()[-1].startswith(f"UUV took the mission: {len(items)} items")
    assert uuv.server.version == version  # the same mission again: no change for the UUV (it goes on with it)


def test_the_echoes_of_a_go_back_do_not_send_the_next_window_twice():
    """The UUV's requests for items 1-4 lost: after the silence the window goes again from item 0, which the UUV
    had; each copy makes it ask for item 4 again, but too soon after item 5 went to answer it: not a loss."""
    items = survey_items(east_m=(0, 150))
    relay, uuv, ground, modem = setup(4, drop_up={2, 3, 4, 5})
    ground.upload(items, 0)
    modem.run(0, 600 * S)
    assert stored_on_the_uuv(uuv, items)
    assert items_sent(modem) == [0, 1, 2, 3, 0, 1, 2, 3, *range(4, len(items))]
    counters = relay.all_counters()
    assert (counters["upload_resends"], counters["upload_fast_resends"], counters["upload_repeated_requests"]) == (1, 0, 3)


def test_qgroundcontrols_upload_through_the_gateway_is_stored_and_its_answers_come_back_to_it():
    """QGroundControl's side over UDP (unsigned, the gateway re-signs it), the gateway with uuv_via_usv, the relay:
    the upload is answered at once in the UUV's name, and the relay's STATUSTEXTs reach QGroundControl."""
    from services.mavlink_gateway.core import GatewayCore

    gateway = GatewayCore(KEY, ["uuv", "usv"], accept_unsigned=True, telemetry_max_hz=10.0, uuv_via_usv=True)
    relay, uuv, _, modem = setup(4)
    qgc = MavlinkCodec(SYSID_GCS, COMP_GCS, None, require_signed=False)
    heard: list = []

    class Qgc:  # what the gateway sends to UDP, parsed by QGroundControl
        def hear(self, data: bytes) -> None:
            heard.extend(qgc.parse(gateway.vehicle_to_udp("uuv", data, 0.0, via_modem=True)))

    modem.ground = Qgc()
    items = survey_items()
    up = MissionUpload(qgc.mav, 1, items)
    out = qgc.pack(up.last)
    while up.result is None:
        (frames,) = gateway.udp_to_vehicles(out).values()  # to usv/mavlink/in/qgc
        n = len(heard)
        Qgc().hear(relay.down(frames, 0, 0))
        out = b"".join(qgc.pack(m) for m in map(up.on_message, heard[n:]) if m is not None)
    assert up.result == mav2.MAV_MISSION_ACCEPTED
    modem.run(0, 200 * S)
    assert stored_on_the_uuv(uuv, items)
    texts = [m.text for m in heard if m.get_type() == "STATUSTEXT"]
    assert texts[0] == f"stored at the USV for the UUV: {len(items)} items" and texts[-1].startswith("UUV took the")



def test_stopping_and_waiting_a_resend_of_the_same_bytes_completes_an_item_from_the_fragments_of_both_copies():
    """32-byte modem frames (harsh): an item is three fragments. Its first copy loses its second fragment, the copy
    sent again its first: a fresh copy would be lost too; the same bytes complete it."""
    relay = make_relay(frame_bytes=32)
    uuv = AutopilotCore(AutopilotConfig(), GEO, KEY)
    ground = Ground(relay)
    count_fragments = len(Fragmenter(32).fragments(relay._as_relay.pack(
        relay._as_relay.mav.mission_count_encode(1, 1, 5, 0))))  # fmt: skip
    first = count_fragments + 1  # item 0's first fragment
    modem = Modem(relay, uuv, ground, drop_down={first + 1, first + 3})  # its 2nd; then, sent again, its 1st
    modem._uuv_tx = Fragmenter(32)
    items = survey_items()
    ground.upload(items, 0)
    modem.run(0, 300 * S)
    assert stored_on_the_uuv(uuv, items)
    assert relay.all_counters()["upload_resends"] == 1 and items_sent(modem) == list(range(len(items)))
    assert modem._uuv_rx.counters["fragment_duplicate"] == 1  # the 3rd fragment, in both copies


def test_every_verdict_fits_a_statustext():
    """STATUSTEXT carries 50 characters: the longest lists and times still fit."""
    mav = MavlinkCodec(2, 191, KEY, 5).mav
    for mission_type, n in ((M.MISSION_TYPE, 500), (M.RALLY_TYPE, 20)):
        upload = StoredUpload([M.waypoint(k, 37.5, 129.5, 20.0) for k in range(n)], mission_type, (255, 190), 0)
        took = UploadDelivery(mav, upload, 0, 20 * S, 1)
        took._up.result = mav2.MAV_MISSION_ACCEPTED
        refused = UploadDelivery(mav, upload, 0, 20 * S, 1)
        refused._up.result = mav2.MAV_MISSION_UNSUPPORTED_FRAME
        silent = UploadDelivery(mav, upload, 0, 20 * S, 1)
        silent._asked, silent.failed = n - 1, True
        for text in (took.verdict(9999.0), refused.verdict(0.0), silent.verdict(0.0)):
            assert len(text) <= 50, text


def test_the_refusal_of_the_upload_before_on_its_way_is_not_taken_as_the_new_ones_verdict():
    """The UUV refuses an upload; while its MISSION_ACK is on its way up, the ground station uploads a new mission.
    That ACK comes sooner after the new count than an answer to it could (under RTT_SHARE of the shortest round
    trip): the relay sets it aside and hands the new mission on."""
    relay, uuv, ground, modem = setup()
    first = survey_items()
    first[2] = M.waypoint(first[2].seq, 37.5, 129.5, 5000.0)  # beyond the UUV's limits: refused at item 2
    ground.upload(first, 0)
    t = 0
    while not uuv.server.last_result.startswith("refused"):  # the UUV has just sent its error ACK
        modem.run(t, t + STEP_NS)
        t += STEP_NS
        assert t < 100 * S
    second = survey_items()[:4]
    ground.upload(second, t)
    modem.run(t, 200 * S)
    assert stored_on_the_uuv(uuv, second) and ground.texts()[-1].startswith("UUV took the mission: 4 items")
    counters = relay.all_counters()
    assert (counters["upload_stale_acks"], counters["upload_refused"], counters["upload_delivered"]) == (1, 0, 1)
