"""Protobuf schemas of the UTSim messages as MCAP stores them.

Every channel's schema is encoding ``protobuf``, named by the full message name
(``utsim.v1.StateFrame``), with data a serialized ``FileDescriptorSet`` holding
``utsim/proto/utsim.proto`` and its imports, so any MCAP tool (Foxglove, mcap's
protobuf decoder) can decode the messages from the file alone. The set is the one
``mcap_protobuf`` (mcap's protobuf support) writes: each file after its imports, each
file once.
"""

from __future__ import annotations

from functools import cache

from google.protobuf.message import Message
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap_protobuf.schema import build_file_descriptor_set

from utsim.keys import PROTO_PACKAGE
from utsim.proto import utsim_pb2

MESSAGE_ENCODING = MessageEncoding.Protobuf
SCHEMA_ENCODING = SchemaEncoding.Protobuf


@cache
def file_descriptor_set() -> bytes:
    """The serialized FileDescriptorSet of utsim.proto (the data of every UTSim schema)."""
    return descriptor_set_of(utsim_pb2.StateFrame)  # any message of utsim.proto: the set is its file's


def descriptor_set_of(message_class: type[Message]) -> bytes:
    """The serialized FileDescriptorSet of any generated protobuf class (e.g. Foxglove's well-known schemas)."""
    return build_file_descriptor_set(message_class).SerializeToString()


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
