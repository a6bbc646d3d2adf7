"""The acoustic link as Foxglove draws it (link/viz, foxglove.SceneUpdate, frame "map"): each transmission a line
from the sender's transducer to the receiver's, coloured by its fate, shown from its hand-over until `hold_s` after
it arrived (or would have): the traffic between the vehicles, and where in the geometry packets are lost.

Entity ids are "<direction>/<seq>/<fate>" (a duplicate delivery of one seq is its own line); metadata carries the
kind, fate, slant range and delay, as link/transmissions does.
"""

from __future__ import annotations

from foxglove import messages as fm

from coopnav.foxglove_parts import color, point, stamp

# (r, g, b, a) per fate
DELIVERED = (0.2, 0.85, 0.3, 0.9)
LOST = (0.95, 0.2, 0.15, 0.9)
NOT_SENT = (0.95, 0.65, 0.1, 0.9)  # never on the air: dropped from a full queue, expired, too big
FATE_COLORS = {"delivered": DELIVERED, "duplicate": (0.3, 0.5, 1.0, 0.9), "queue_drop": NOT_SENT,
               "expired": NOT_SENT, "oversize": NOT_SENT}  # fmt: skip


def transmission_entity(record, sender, receiver, hold_s: float) -> fm.SceneEntity:
    """One Record (services/acoustic_link/core.py) as a line sender -> receiver, transducer positions in the map (m),
    from its tx time until hold_s after its arrival."""
    end_ns = record.rx_ns if record.rx_ns > record.tx_ns else record.tx_ns
    return fm.SceneEntity(
        timestamp=stamp(record.tx_ns), frame_id="map", id=f"{record.direction}/{record.seq}/{record.fate}",
        lifetime=fm.Duration.from_secs((end_ns - record.tx_ns) / 1e9 + hold_s), frame_locked=False,
        metadata=[fm.KeyValuePair(key="kind", value=record.kind), fm.KeyValuePair(key="fate", value=record.fate),
                  fm.KeyValuePair(key="range_m", value=f"{record.range_m:.1f}"),
                  fm.KeyValuePair(key="delay_s", value=f"{record.delay_s:.3f}")],
        lines=[fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=3.0, scale_invariant=True,
                                points=[point(sender), point(receiver)], color=color(FATE_COLORS.get(record.fate, LOST)))],
    )  # fmt: skip


def link_scene(entities: list[fm.SceneEntity]) -> fm.SceneUpdate:
    return fm.SceneUpdate(entities=entities)
