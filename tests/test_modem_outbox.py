"""The USV relay's outbox for the modem (services/usv_usbl/modem_outbox.py): one fragment per frame's air time,
released at most its lead ahead of the clock, and a full outbox that drops whole frames, never the one going."""

from services.usv_usbl.modem_outbox import MAX_FRAGMENTS, ModemOutbox

S = 1_000_000_000


def test_fragments_take_one_air_time_each_from_their_due_time_and_leave_their_lead_ahead_of_the_clock():
    box = ModemOutbox(interval_ns=S, lead_ns=S // 2)
    box.put([b"a0", b"a1", b"a2"], due_ns=10 * S)
    box.put([b"b0"], due_ns=11 * S)  # due while a's fragments still go: after them
    box.put([b"c0"], due_ns=30 * S)  # due after a pause: at its own time
    assert box.release(9 * S) == []
    assert box.release(10 * S) == [(10 * S, b"a0")]  # a1 at 11 s is more than the lead ahead
    assert box.release(int(10.6 * S)) == [(11 * S, b"a1")]
    assert box.release(20 * S) == [(20 * S, b"a2"), (20 * S, b"b0")]  # the process ran late: stamped now
    assert box.late == 2 and len(box) == 1
    assert box.release(30 * S) == [(30 * S, b"c0")] and box.dropped == 0


def test_a_full_outbox_drops_the_oldest_frame_not_going_whole():
    box = ModemOutbox(interval_ns=S)
    box.put([b"going0", b"going1", b"going2"], due_ns=0)
    assert box.release(0) == [(0, b"going0")]  # frame 1 has begun to go
    frames = [[f"f{k}.{i}".encode() for i in range(3)] for k in range(2, 25)]
    for fragments in frames[:21]:  # 2 + 63 = 65 > 64: frame 2 makes room
        box.put(fragments, due_ns=0)
    assert box.dropped == 3 and len(box) == MAX_FRAGMENTS - 2
    for fragments in frames[21:]:  # 62 + 6: frames 3 and 4 go too
        box.put(fragments, due_ns=0)
    assert box.dropped == 9 and len(box) <= MAX_FRAGMENTS
    sent = [f for _, f in box.release(10**6 * S)]
    assert sent[:2] == [b"going1", b"going2"]  # the frame going ends whole
    names = sorted({f.split(b".")[0] for f in sent[2:]})
    assert names == sorted(f"f{k}".encode() for k in range(5, 25))
    assert all(sum(f.startswith(n + b".") for f in sent) == 3 for n in names)  # every frame whole
