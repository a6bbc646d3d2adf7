"""The scripted fake link does exactly what it is told; the link config resolves profiles."""

import pytest

from coopnav.config import ConfigError, Scenario, ScenarioMeta, build_config
from services.acoustic_link.config import AcousticLinkConfig
from services.acoustic_link.core import Packet
from services.acoustic_link.fake import FakeLink, parse_script

S = 1_000_000_000


def run(link, n, direction="usv_to_uuv", period_s=1.0, size=30):
    for i in range(1, n + 1):
        link.submit(direction, Packet(i, "x", size, i * int(period_s * S)))
    return link.advance(10_000 * S)


def test_drop_range():
    deliveries, records = run(FakeLink("drop 3-7"), 10)
    assert [d.packet.seq for d in deliveries] == [1, 2, 8, 9, 10]
    assert [r.seq for r in records if r.fate == "lost_script"] == [3, 4, 5, 6, 7]
    assert all(d.rx_ns == d.packet.tx_ns for d in deliveries)


def test_delay_everything():
    link = FakeLink(["delay 2.5"])
    link.submit("usv_to_uuv", Packet(1, "x", 30, 10 * S))
    early, records = link.advance(12_499_999_999)
    assert early == []
    assert records[0].delay_s == pytest.approx(2.5)  # the fate is recorded when decided
    deliveries, _ = link.advance(12_500_000_000)
    assert [d.rx_ns for d in deliveries] == [12_500_000_000]


def test_reorder_pairs():
    deliveries, _ = run(FakeLink("reorder pairs"), 6)
    assert [d.packet.seq for d in deliveries] == [2, 1, 4, 3, 6, 5]
    # the odd one is held until its partner was handed over (both at the even one's time)
    assert [d.rx_ns for d in deliveries] == [2 * S, 2 * S, 4 * S, 4 * S, 6 * S, 6 * S]


def test_rules_combine_and_respect_direction():
    link = FakeLink("usv_to_uuv: drop 2; delay 1.0; delay 4 3-3; duplicate 4 0.5")
    deliveries, _ = run(link, 4)
    got = [(d.packet.seq, d.rx_ns, d.duplicate) for d in deliveries]
    assert got == [(1, 2 * S, False), (4, 5 * S, False), (4, 5 * S + S // 2, True), (3, 7 * S, False)]
    other, _ = run(FakeLink("usv_to_uuv: drop 2"), 3, direction="uuv_to_usv")
    assert [d.packet.seq for d in other] == [1, 2, 3]


def test_oversize_refused_like_the_real_link():
    deliveries, records = run(FakeLink("", max_payload_bytes=16), 2, size=17)
    assert deliveries == [] and [r.fate for r in records] == ["oversize", "oversize"]


@pytest.mark.parametrize(
    "bad", ["drop", "drop 7-3", "delay -1", "shuffle all", "sideways: drop 1", "duplicate x"]
)
def test_bad_scripts_are_rejected(bad):
    with pytest.raises(ValueError):
        parse_script(bad)


def test_config_uses_scenario_profile_and_overrides():
    sc = Scenario(scenario=ScenarioMeta(link_profile="harsh"))
    sc.nodes["acoustic_link"] = sc.node("acoustic_link").model_copy(update={"config": {"latency_s": 0.1}})
    cfg = build_config(AcousticLinkConfig, sc, "acoustic_link", ["queue_policy=drop-newest"])
    assert cfg.profile == "harsh" and cfg.bitrate_bps == 250.0
    assert cfg.latency_s == 0.1 and cfg.queue_policy == "drop-newest"
    explicit = build_config(AcousticLinkConfig, sc, "acoustic_link", ["profile=ideal"])
    assert explicit.bitrate_bps is None and explicit.propagation_delay is False
    with pytest.raises(ConfigError, match="unknown link profile"):
        build_config(AcousticLinkConfig, sc, "acoustic_link", ["profile=perfect"])
    with pytest.raises(ConfigError, match="fake_script"):
        build_config(AcousticLinkConfig, sc, "acoustic_link", ['fake_script=["drop sometimes"]'])
    with pytest.raises(ConfigError, match="bitrate"):
        build_config(AcousticLinkConfig, sc, "acoustic_link", ["bitrate_bps=-3"])
