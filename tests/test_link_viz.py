"""The acoustic link as Foxglove draws it (services/acoustic_link/viz.py): each transmission a line between the
modems, coloured by fate, shown until a while after its arrival, decoded as a viewer decodes the SceneUpdate."""

from __future__ import annotations

import pytest

from coopnav import schemas
from services.acoustic_link.core import Record
from services.acoustic_link.viz import DELIVERED, LOST, NOT_SENT, link_scene, transmission_entity

S = 1_000_000_000


def decoded(entities):
    return schemas.decode("foxglove.SceneUpdate", link_scene(entities).encode()).entities


def test_a_delivered_packet_is_a_green_line_until_hold_after_its_arrival_a_lost_one_red():
    delivered = Record("usv_to_uuv", 7, "usbl_fix", 30, tx_ns=10 * S, fate="delivered", rx_ns=12 * S + S // 2,
                       range_m=150.0)  # fmt: skip
    lost = Record("uuv_to_usv", 3, "mavlink", 40, tx_ns=11 * S, fate="lost_burst", range_m=160.0)
    dropped = Record("usv_to_uuv", 8, "usbl_fix", 30, tx_ns=11 * S, fate="queue_drop")
    a, b, c = decoded([transmission_entity(delivered, (1.0, 2.0, 0.3), (100.0, 50.0, 40.0), hold_s=2.0),
                       transmission_entity(lost, (100.0, 50.0, 40.0), (1.0, 2.0, 0.3), hold_s=2.0),
                       transmission_entity(dropped, (1.0, 2.0, 0.3), (100.0, 50.0, 40.0), hold_s=2.0)])  # fmt: skip
    assert (a.id, b.id, c.id) == ("usv_to_uuv/7/delivered", "uuv_to_usv/3/lost_burst", "usv_to_uuv/8/queue_drop")
    assert (a.timestamp.seconds, a.timestamp.nanos) == (10, 0) and a.frame_id == "map"
    assert a.lifetime.ToNanoseconds() == 2_500_000_000 + 2 * S  # the 2.5 s on its way, then 2 s
    assert b.lifetime.ToNanoseconds() == 2 * S  # never arrived: from its tx time only
    assert [(p.x, p.y, p.z) for p in a.lines[0].points] == [(1.0, 2.0, 0.3), (100.0, 50.0, 40.0)]
    for entity, color in ((a, DELIVERED), (b, LOST), (c, NOT_SENT)):
        got = entity.lines[0].color
        assert (got.r, got.g, got.b, got.a) == pytest.approx(color)
    meta = {kv.key: kv.value for kv in a.metadata}
    assert meta == {"kind": "usbl_fix", "fate": "delivered", "range_m": "150.0", "delay_s": "2.500"}
