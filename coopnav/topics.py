"""The topic table (schemas/topics.toml): key -> type -> publisher -> rate."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import cache

from coopnav import SCHEMA_DIR

SIDES = ("sim", "uuv", "usv", "link", "sys")


@dataclass(frozen=True)
class Topic:
    key: str  # template, may contain {instance} / {node}
    type: str
    publisher: str
    rate_hz: float

    @property
    def side(self) -> str:
        return side_of(self.key)

    def matches(self, key: str) -> bool:
        return _template_match(self.key.split("/"), key.split("/"))


def side_of(key: str) -> str:
    return key.split("/", 1)[0]


def _template_match(tpl: list[str], parts: list[str]) -> bool:
    if len(tpl) != len(parts):
        return False
    for t, p in zip(tpl, parts, strict=True):
        if t.startswith("{") and t.endswith("}"):
            continue
        if t != p and p != "*":
            return False
    return True


@cache
def table() -> tuple[Topic, ...]:
    with open(SCHEMA_DIR / "topics.toml", "rb") as f:
        data = tomllib.load(f)
    return tuple(Topic(t["key"], t["type"], t["publisher"], float(t["rate_hz"])) for t in data["topic"])


def node_id(service: str, instance: str = "") -> str:
    """Node identity: the service name, or "service-instance" for instanced services."""
    return f"{service}-{instance}" if instance else service


def resolve(template: str, service: str, instance: str = "") -> str:
    return template.replace("{instance}", instance).replace("{node}", node_id(service, instance))


@cache
def lookup(key: str) -> Topic:
    """The table entry a concrete key belongs to (KeyError if none)."""
    for t in table():
        if t.matches(key):
            return t
    raise KeyError(f"key {key!r} is not in the topic table (schemas/topics.toml)")


def type_of(key: str) -> str:
    return lookup(key).type
