"""Protobuf schemas of the UTSim messages as MCAP stores them.

Every channel's schema is encoding ``protobuf``, named by the full message name
(``utsim.v1.StateFrame``), with data a serialized ``FileDescriptorSet`` holding
``utsim/proto/utsim.proto`` and its imports, so any MCAP tool (Foxglove, mcap's
protobuf decoder) can decode the messages from the file alone.
"""

from __future__ import annotations

from functools import cache

from google.protobuf import descriptor_pb2
from google.protobuf.descriptor import FileDescriptor
from google.protobuf.message import Message
from mcap.well_known import MessageEncoding, SchemaEncoding

from utsim.keys import PROTO_PACKAGE
from utsim.proto import utsim_pb2

MESSAGE_ENCODING = MessageEncoding.Protobuf
SCHEMA_ENCODING = SchemaEncoding.Protobuf


def _add_file(out: descriptor_pb2.FileDescriptorSet, fd: FileDescriptor, seen: set[str]) -> None:
    """Add `fd` after its dependencies (the order descriptor pools want)."""
    if fd.name in seen:
        return
    seen.add(fd.name)
    for dep in fd.dependencies:
        _add_file(out, dep, seen)
    proto = descriptor_pb2.FileDescriptorProto()
    fd.CopyToProto(proto)
    out.file.append(proto)


@cache
def file_descriptor_set() -> bytes:
    """The serialized FileDescriptorSet of utsim.proto (the data of every UTSim schema)."""
    out = descriptor_pb2.FileDescriptorSet()
    _add_file(out, utsim_pb2.DESCRIPTOR, set())
    return out.SerializeToString()


def descriptor_set_of(message_class: type[Message]) -> bytes:
    """The serialized FileDescriptorSet of any generated protobuf class (e.g. Foxglove's well-known schemas)."""
    out = descriptor_pb2.FileDescriptorSet()
    _add_file(out, message_class.DESCRIPTOR.file, set())
    return out.SerializeToString()


def message_names() -> tuple[str, ...]:
    """Full names of every message type utsim.proto defines."""
    return tuple(f"{PROTO_PACKAGE}.{name}" for name in utsim_pb2.DESCRIPTOR.message_types_by_name)


def generated_class(full_name: str) -> type[Message] | None:
    """The generated protobuf class of a UTSim message, None for names utsim.proto lacks."""
    package, _, name = full_name.rpartition(".")
    if package != PROTO_PACKAGE or name not in utsim_pb2.DESCRIPTOR.message_types_by_name:
        return None
    cls = getattr(utsim_pb2, name, None)
    return cls if isinstance(cls, type) and issubclass(cls, Message) else None
