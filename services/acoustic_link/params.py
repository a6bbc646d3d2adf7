"""Acoustic link parameters and the preset profiles (`scenario.link_profile`).

Per transmission (one direction, one packet of n payload bytes, slant range r):

    start       = when the half-duplex channel of that direction is free
                  (one packet on air at a time; the rest wait in a bounded FIFO)
    serialization = 8 n / bitrate_bps                (the channel is busy this long)
    propagation = r / sound_speed_mps                (r from ground truth at `start`)
    latency     ~ latency_distribution(latency_s, latency_jitter_s)  (modem processing;
                  does not occupy the channel)
    arrival     = start + serialization + propagation + latency (+ reorder hold)

Delivery (DUNE-like: falls with distance and with message size):

    r >  max_range_m                 -> lost ("lost_range"), always
    P_ok(r, n) = p_max * (1 - (r / max_range_m) ** range_exponent) * (1 - bit_error_rate) ** (8 n)

The size term is the probability that none of the 8n bits is corrupted; the range
term falls from p_max at r = 0 to 0 at the hard maximum range. With no maximum
range the range term is p_max.

Burst losses (Gilbert-Elliott, one step per transmission): the channel is Good or
Bad. Good -> Bad with p_gb, Bad -> Good with p_bg = 1 / burst_mean_packets, so a
Bad period lasts burst_mean_packets transmissions on average and the stationary
fraction of Bad is burst_fraction = p_gb / (p_gb + p_bg). In Good a packet is lost
with 1 - P_ok ("lost_random"); in Bad with burst_loss ("lost_burst"), else with
1 - P_ok.

Reordering: with reorder_probability a delivered packet is held an extra
U(0, reorder_max_s). Duplicates: with duplicate_probability a delivered packet
arrives a second time duplicate_delay_s later (fate "duplicate").

Priority: packets of `priority_kinds` (the relayed MAVLink commands and answers) wait ahead of the
others, behind earlier priority packets; when the queue is full one of the others makes room (the
oldest under drop-oldest, the newest under drop-newest) and a non-priority packet never displaces a
priority one (it is dropped instead). After `priority_burst` priority packets in a row on a channel,
the first of the others waiting goes next (then priority again): a stream of relayed frames (a ground
station's retries, a mission upload under water) takes at most that share of the channel while fixes
wait, instead of stalling them for as long as it lasts (a number beyond any queue's length: absolute).

Time to live (`ttl_s`, per packet kind, as a modem driver's queue: Goby's DynamicBuffer ttl): a packet
still waiting for the channel more than its kind's ttl after it was handed to the modem is dropped (fate
"expired", its queue_s the ttl) instead of sent, when the channel next picks a packet or the queue
takes a new one; a full queue so makes room with the expired ones first. "*" names every kind not listed;
a kind without a ttl never expires (the default: none do). A packet that finds the channel free starts
at once, whatever its ttl. For a fix the navigation uses at its measurement time (delayed factors), a
late fix is still information; the ttl is for what is only worth its freshness (a fix the USV's
follower or a human reads live, a stream whose newest item supersedes the last).

Scheduler (`scheduler`, scheduler.py): "priority" is the rule above; "dynamic" picks by kind, as a modem
driver's dynamic queue (Goby's acomms queue): the kind whose `value_base` times the time since one of it last
went on air, over its ttl (or 1800 s for a kind without one), is highest sends its oldest packet. A kind that
waits gains on the others, so none is starved, and a backlog shares the channel by value / ttl.

Latency distributions: "constant" = latency_s; "uniform" = latency_s + U(0, jitter);
"normal" = max(0, N(latency_s, jitter)); "exponential" = latency_s + Exp(mean = jitter).

| parameter                | ideal | typical     | harsh            |
|--------------------------|-------|-------------|------------------|
| sound_speed_mps          | 1500  | 1500        | 1500             |
| propagation_delay        | off   | on          | on               |
| latency                  | 0     | 0.4 s ± 0.1 (normal) | 1.5 s + Exp(0.5 s) |
| bitrate_bps              | inf   | 1000        | 250              |
| max_payload_bytes        | 1024  | 64          | 32               |
| max_range_m              | none  | 2000        | 1000             |
| p_max                    | 1     | 0.98        | 0.85             |
| range_exponent           | -     | 2           | 2                |
| bit_error_rate           | 0     | 1e-4        | 2e-4             |
| burst_fraction           | 0     | 0.02        | 0.10             |
| burst_mean_packets       | -     | 3           | 5                |
| burst_loss               | -     | 0.9         | 1.0              |
| queue_max / policy       | 64, drop-oldest | 8, drop-oldest | 2, drop-oldest |
| reorder_probability / max| 0     | 0           | 0.05 / 3 s       |
| duplicate_probability    | 0     | 0           | 0.02 (after 1 s) |
| toa_jitter_s             | 0     | 2e-4 (0.3 m) | 1e-3 (1.5 m)    |
| clock_offset_s           | 0     | 0           | 0                |
| clock_drift_ppm          | 0     | 0           | 0                |
| late_arrival_probability | 0     | 0           | 0.05             |
| late_arrival_max_s       | 0     | 0           | 0.02 (30 m)      |

One-way travel time (OWTT): every delivery carries the time its signal left the sending
transducer (`emitted`, = start) and the time the receiving modem detected its first arrival
(`arrival` = emitted + the physical travel time between the two transducers, the receiver
taken where it is when the wavefront reaches it, + N(0, toa_jitter_s), + U(0, late_arrival_max_s)
with late_arrival_probability (the modem locked onto a reflection), + the receiver's clock minus
the sender's: +-(clock_offset_s + clock_drift_ppm 1e-6 t), + at the UUV), as modems with synchronized
clocks stamp them. The arrival is physical even where
`propagation_delay` is off (that switch only idealises the delivery time).

For a 30-byte USBL fix at 150 m: typical delivers ~93 % after ~0.74 s
(0.24 s on air + 0.1 s travel + 0.4 s latency); harsh ~71 % after ~3.1 s mean
(0.96 s on air + 0.1 s + 2.0 s mean latency), with 1 Hz fixes nearly filling
its channel. `ideal` is the paper: no delay, no loss.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from coopnav.acoustic.sound_speed import SoundSpeedProfile
from coopnav.config import CastPoints, StrictModel


class LinkParams(StrictModel):
    sound_speed_mps: float = Field(1500.0, gt=0)
    sound_speed_profile: CastPoints = Field(
        None, description="[(depth m, speed m/s), ...] the arrival times' travel follows (straight rays through "
        "it, coopnav.acoustic.sound_speed); None = sound_speed_mps everywhere. Delivery times keep sound_speed_mps",
    )
    propagation_delay: bool = True
    latency_distribution: Literal["constant", "uniform", "normal", "exponential"] = "constant"
    latency_s: float = Field(0.0, ge=0)
    latency_jitter_s: float = Field(0.0, ge=0)
    bitrate_bps: float | None = Field(None, gt=0, description="None = no serialization time")
    max_payload_bytes: int = Field(1024, gt=0)
    max_range_m: float | None = Field(None, gt=0, description="None = unlimited")
    p_max: float = Field(1.0, ge=0, le=1)
    range_exponent: float = Field(2.0, gt=0)
    bit_error_rate: float = Field(0.0, ge=0, lt=1)
    burst_fraction: float = Field(0.0, ge=0, lt=1)
    burst_mean_packets: float = Field(1.0, ge=1)
    burst_loss: float = Field(1.0, ge=0, le=1)
    queue_max: int = Field(
        64, ge=0, description="packets waiting for the channel (not counting the one on air)"
    )
    queue_policy: Literal["drop-oldest", "drop-newest"] = "drop-oldest"
    priority_kinds: list[str] = Field(
        default_factory=lambda: ["mavlink"], description="packet kinds the modem sends first: they wait ahead of the "
        "others (behind earlier ones of these kinds), and a full queue drops one of the others to take them",
    )
    priority_burst: int = Field(
        4, ge=1, description="priority packets sent in a row, at most, while one of the others waits (then that one "
        "goes); a number larger than any queue (1000) gives them absolute priority",
    )
    scheduler: Literal["priority", "dynamic"] = Field(
        "priority", description="which waiting packet goes next (scheduler.py): 'priority' (priority_kinds first, "
        "priority_burst) or 'dynamic' (the kind whose value_base x time since it last went / ttl is highest)",
    )
    value_base: dict[str, float] = Field(
        default_factory=dict, description="the 'dynamic' scheduler's value per packet kind ('*' = every kind not "
        "named; 1 for a kind not named at all)",
    )
    ttl_s: dict[str, float] = Field(
        default_factory=dict, description="time to live per packet kind, s: one still waiting for the channel "
        "longer than this after its hand-over is dropped (fate 'expired'); '*' = every kind not named; none: never",
    )
    reorder_probability: float = Field(0.0, ge=0, le=1)
    reorder_max_s: float = Field(0.0, ge=0)
    duplicate_probability: float = Field(0.0, ge=0, le=1)
    duplicate_delay_s: float = Field(1.0, ge=0)
    # One-way travel time: each delivery carries the emission and first-arrival times by the modems'
    # synchronized clocks (e.g. chip-scale atomic clocks); the arrival is stamped with this jitter (s, 1-sigma)
    toa_jitter_s: float = Field(0.0, ge=0, description="arrival-time detection jitter, s (1-sigma)")
    clock_offset_s: float = Field(
        0.0, description="UUV modem clock minus USV modem clock at sim time 0, s (a range bias of c times it: + on the "
        "USV's signals at the UUV, - on the UUV's at the USV)",
    )
    late_arrival_probability: float = Field(
        0.0, ge=0, le=1, description="chance that the receiving modem stamps a later path (a surface or bottom "
        "reflection, the direct one faded): an outlier range, longer by up to c times late_arrival_max_s",
    )
    late_arrival_max_s: float = Field(0.0, ge=0, description="how much later such an arrival is, at most, s (uniform)")
    clock_drift_ppm: float = Field(
        0.0, description="rate of that offset, 1e-6 s/s (a temperature-compensated crystal: ~1; an oven one: ~0.01; "
        "a chip-scale atomic clock: ~1e-4)",
    )

    def ttl_ns(self, kind: str) -> int | None:
        """A packet kind's time to live, ns (None: it never expires)."""
        ttl = self.ttl_s.get(kind, self.ttl_s.get("*"))
        return None if ttl is None else round(ttl * 1e9)

    def value_of(self, kind: str) -> float:
        """A packet kind's value for the 'dynamic' scheduler."""
        return self.value_base.get(kind, self.value_base.get("*", 1.0))

    def clock_offset_at(self, t_s: float) -> float:
        """UUV clock minus USV clock at sim time t_s, s."""
        return self.clock_offset_s + self.clock_drift_ppm * 1e-6 * t_s

    @model_validator(mode="after")
    def _consistent(self):
        if self.reorder_probability > 0 and self.reorder_max_s <= 0:
            raise ValueError("reorder_probability > 0 needs reorder_max_s > 0")
        if self.late_arrival_probability > 0 and self.late_arrival_max_s <= 0:
            raise ValueError("late_arrival_probability > 0 needs late_arrival_max_s > 0")
        bad = {kind: ttl for kind, ttl in self.ttl_s.items() if not 0 < ttl < float("inf")}
        if bad:
            raise ValueError(f"ttl_s must be positive and finite, s: {bad}")
        bad = {kind: v for kind, v in self.value_base.items() if not 0 < v < float("inf")}
        if bad:
            raise ValueError(f"value_base must be positive and finite: {bad}")
        return self

    def sound_speed_model(self) -> SoundSpeedProfile | None:
        """The profile, or None: the constant sound_speed_mps."""
        return None if self.sound_speed_profile is None else SoundSpeedProfile(self.sound_speed_profile)

    # Gilbert-Elliott transition probabilities per transmission.
    @property
    def p_bad_to_good(self) -> float:
        return 1.0 / self.burst_mean_packets

    @property
    def p_good_to_bad(self) -> float:
        pi_b = self.burst_fraction
        return min(1.0, pi_b * self.p_bad_to_good / (1.0 - pi_b))


PROFILES: dict[str, LinkParams] = {
    "ideal": LinkParams(propagation_delay=False, queue_max=64),
    "typical": LinkParams(
        latency_distribution="normal",
        latency_s=0.4,
        latency_jitter_s=0.1,
        bitrate_bps=1000.0,
        max_payload_bytes=64,
        max_range_m=2000.0,
        p_max=0.98,
        range_exponent=2.0,
        bit_error_rate=1e-4,
        burst_fraction=0.02,
        burst_mean_packets=3.0,
        burst_loss=0.9,
        queue_max=8,
        toa_jitter_s=2e-4,
    ),
    "harsh": LinkParams(
        latency_distribution="exponential",
        latency_s=1.5,
        latency_jitter_s=0.5,
        bitrate_bps=250.0,
        max_payload_bytes=32,
        max_range_m=1000.0,
        p_max=0.85,
        range_exponent=2.0,
        bit_error_rate=2e-4,
        burst_fraction=0.10,
        burst_mean_packets=5.0,
        burst_loss=1.0,
        queue_max=2,
        reorder_probability=0.05,
        reorder_max_s=3.0,
        duplicate_probability=0.02,
        duplicate_delay_s=1.0,
        toa_jitter_s=1e-3,
        late_arrival_probability=0.05,
        late_arrival_max_s=0.02,
    ),
}


def link_profile(name: str) -> LinkParams:
    if name not in PROFILES:
        raise ValueError(f"unknown link profile {name!r} (choose {', '.join(PROFILES)})")
    return PROFILES[name].model_copy()
