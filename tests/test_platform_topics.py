"""The topic table is the single source of who publishes what."""

from __future__ import annotations

import importlib
import re
from collections import Counter
from pathlib import Path

import pytest

from coopnav import SCHEMA_DIR, schemas, topics

SERVICES_DIR = Path(__file__).resolve().parents[1] / "services"
SERVICE_NAMES = sorted(p.parent.name for p in SERVICES_DIR.glob("*/__main__.py") if p.parent.name != "router")
# Nodes outside services/: the supervisor (sys/events) and the ground-station CLI.
NON_SERVICE_PUBLISHERS = {"supervisor", "gcs", "*"}
VEHICLE_SIDES = {"uuv", "usv"}


def spec(name: str):
    return importlib.import_module(f"services.{name}.__main__").SPEC


def test_every_type_exists():
    known = set(schemas.message_names())
    for t in topics.table():
        if t.type.startswith("foxglove."):
            assert schemas.foxglove_class(t.type).get_schema().name == t.type
        else:
            assert t.type in known, f"{t.key}: unknown type {t.type}"


def test_every_key_has_exactly_one_publisher():
    counts = Counter(t.key for t in topics.table())
    assert [k for k, n in counts.items() if n > 1] == []
    for t in topics.table():
        assert t.side in topics.SIDES, f"{t.key}: side {t.side!r} not one of {topics.SIDES}"


@pytest.mark.parametrize("name", SERVICE_NAMES)
def test_service_declarations_match_table(name):
    s = spec(name)
    assert s.name == name
    table_pubs = {t.key for t in topics.table() if t.publisher == name}
    declared = {k for k in s.publishes if not (k.startswith("sys/") and topics.lookup(k).publisher == "*")}
    assert declared == table_pubs, f"{name}: declared publications differ from schemas/topics.toml"
    for key in s.subscribes:
        if key == "**":
            continue
        assert any(t.matches(key) or _template_equal(t.key, key) for t in topics.table()), f"{name} subscribes {key}: not in table"


def _template_equal(a: str, b: str) -> bool:
    return re.sub(r"\{\w+\}", "*", a) == re.sub(r"\{\w+\}", "*", b)


def test_table_publishers_are_services():
    names = set(SERVICE_NAMES) | NON_SERVICE_PUBLISHERS
    assert {t.publisher for t in topics.table()} <= names


@pytest.mark.parametrize("name", SERVICE_NAMES)
def test_vehicle_sides_only_meet_through_the_acoustic_link(name):
    """A uuv-side service reads only uuv/** (and the clock); a usv-side one only usv/**."""
    s = spec(name)
    if s.side in VEHICLE_SIDES:
        for key in s.subscribes:
            assert topics.side_of(key) == s.side, f"{name} ({s.side}) subscribes {key}"
        for key in s.publishes:
            assert topics.side_of(key) in {s.side, "sys"}, f"{name} ({s.side}) publishes {key}"
    # Publishing across sides is only for the simulator (sensors) and the link emulator.
    sides = {topics.side_of(k) for k in s.publishes} & VEHICLE_SIDES
    if sides == VEHICLE_SIDES:
        assert s.side in {"sim", "link", "gcs"}, f"{name} publishes on both vehicle sides"


@pytest.mark.parametrize("name", SERVICE_NAMES)
def test_no_navigation_or_autonomy_reads_ground_truth(name):
    s = spec(name)
    reads_truth = any(k.startswith("sim/truth") or k in ("**", "sim/**") for k in s.subscribes)
    if reads_truth:
        assert s.side in {"sim", "link", "sys"}, f"{name} ({s.side}) subscribes to ground truth"


def test_every_proto_field_documents_units_or_meaning():
    """Each field carries a comment (units and frame), on its line or the line above.

    Exempt: `Header header` (documented once in common.proto) and the components of
    Vector3/Quaternion, whose unit and frame the using field states.
    """
    field = re.compile(r"^\s*(repeated\s+|map<[^>]+>\s+)?([\w.]+)\s+\w+\s*=\s*\d+;")
    message = re.compile(r"^\s*message\s+(\w+)")
    missing = []
    for path in sorted(SCHEMA_DIR.glob("*.proto")):
        lines = path.read_text().splitlines()
        current = ""
        for i, line in enumerate(lines):
            if m := message.match(line):
                current = m.group(1)
            f = field.match(line)
            if not f or f.group(2) == "Header" or current in {"Vector3", "Quaternion"}:
                continue
            if "//" not in line and not lines[i - 1].strip().startswith("//"):
                missing.append(f"{path.name}:{i + 1}: {current}: {line.strip()}")
    assert missing == []


def test_every_message_has_header_and_version():
    for name in schemas.message_names():
        short = name.rsplit(".", 1)[-1]
        assert name in schemas.versions(), f"{short} has no // @version tag"
        fields = {f.name for f in schemas.message_class(name).DESCRIPTOR.fields}
        if short not in {"Header", "Vector3", "Quaternion", "Pose", "Keyframe"}:
            assert "header" in fields, f"{short} has no header"
