"""Message classes built at run time from schemas/*.proto (the single source of truth).

The .proto files are compiled with the protoc bundled in grpcio-tools into a
FileDescriptorSet, loaded into a private descriptor pool, and turned into message
classes. Foxglove's standard types come from foxglove-sdk (encode()/get_schema()).
"""

from __future__ import annotations

import os
import re
import tempfile
from functools import cache

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from coopnav import SCHEMA_DIR

PACKAGE = "coopnav.v1"
_VERSION_TAG = re.compile(r"//\s*@version\s+(\d+)\s*\n(?:\s*//[^\n]*\n)*\s*message\s+(\w+)")


@cache
def descriptor_set() -> descriptor_pb2.FileDescriptorSet:
    """Compile every schemas/*.proto into one FileDescriptorSet (with imports)."""
    import grpc_tools
    from grpc_tools import protoc

    protos = sorted(p.name for p in SCHEMA_DIR.glob("*.proto"))
    include = os.path.join(os.path.dirname(grpc_tools.__file__), "_proto")
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "schemas.pb")
        rc = protoc.main(
            ["protoc", f"-I{SCHEMA_DIR}", f"-I{include}", f"--descriptor_set_out={out}", "--include_imports", *protos]
        )
        if rc != 0:
            raise RuntimeError(f"protoc failed ({rc}) on {SCHEMA_DIR}")
        with open(out, "rb") as f:
            return descriptor_pb2.FileDescriptorSet.FromString(f.read())


@cache
def _pool() -> descriptor_pool.DescriptorPool:
    pool = descriptor_pool.DescriptorPool()
    for fd in descriptor_set().file:
        pool.Add(fd)
    return pool


@cache
def versions() -> dict[str, int]:
    """Schema version of every message, from the "// @version N" tag above it."""
    out: dict[str, int] = {}
    for path in SCHEMA_DIR.glob("*.proto"):
        for ver, name in _VERSION_TAG.findall(path.read_text()):
            out[f"{PACKAGE}.{name}"] = int(ver)
    return out


@cache
def message_class(full_name: str):
    """Message class for "coopnav.v1.X" (or bare "X")."""
    if "." not in full_name:
        full_name = f"{PACKAGE}.{full_name}"
    return message_factory.GetMessageClass(_pool().FindMessageTypeByName(full_name))


def message_names() -> list[str]:
    return sorted(
        f"{PACKAGE}.{m.name}" for fd in descriptor_set().file if fd.package == PACKAGE for m in fd.message_type
    )


class _Namespace:
    """`msgs.NavPose(...)` shorthand for message_class("coopnav.v1.NavPose")."""

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        return message_class(f"{PACKAGE}.{name}")


msgs = _Namespace()


def file_descriptor_set_for(full_name: str) -> bytes:
    """Serialized FileDescriptorSet holding `full_name` and its dependencies (for MCAP schemas)."""
    if full_name.startswith("foxglove."):
        return foxglove_class(full_name).get_schema().data
    desc = _pool().FindMessageTypeByName(full_name)
    seen: dict[str, descriptor_pb2.FileDescriptorProto] = {}

    def add(file_desc):
        if file_desc.name in seen:
            return
        for dep in file_desc.dependencies:
            add(dep)
        proto = descriptor_pb2.FileDescriptorProto()
        file_desc.CopyToProto(proto)
        seen[file_desc.name] = proto

    add(desc.file)
    return descriptor_pb2.FileDescriptorSet(file=list(seen.values())).SerializeToString()


@cache
def foxglove_class(full_name: str):
    import foxglove.messages as fm

    return getattr(fm, full_name.removeprefix("foxglove."))


@cache
def foxglove_decoder(full_name: str):
    """Protobuf class able to decode a foxglove.* payload (for echo/analysis)."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(foxglove_class(full_name).get_schema().data)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(full_name))


def decode(full_name: str, payload: bytes):
    """Decode a payload of any topic-table type (coopnav.v1.* or foxglove.*)."""
    cls = foxglove_decoder(full_name) if full_name.startswith("foxglove.") else message_class(full_name)
    return cls.FromString(payload)


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    shift = value = 0
    while True:
        b = buf[i]
        i += 1
        value |= (b & 0x7F) << shift
        if not b & 0x80:
            return value, i
        shift += 7


def header_stamp_ns(payload: bytes) -> int | None:
    """Header.stamp_ns of a coopnav.v1 message (field 1 = Header, its field 1 = stamp_ns)."""
    try:
        if not payload or payload[0] != 0x0A:  # field 1, length-delimited
            return None
        length, i = _varint(payload, 1)
        end = i + length
        while i < end:
            tag, i = _varint(payload, i)
            if tag == 0x08:  # field 1, varint
                return _varint(payload, i)[0]
            if tag & 7 == 0:
                _, i = _varint(payload, i)
            elif tag & 7 == 2:
                n, i = _varint(payload, i)
                i += n
            else:
                return None
    except IndexError:
        return None
    return None
