"""Reading a UTSim recording back: messages as typed records, metadata, attachments.

Complete files are read through their summary and indexes (messages in log-time
order); a recording whose writer was killed has no summary and is read linearly up
to its last whole chunk (messages in file order).

Struct-of-arrays messages come back as the records of :mod:`utsim.messages`
(StateFrame, AgentStep, MediumStep, DeliveryBatch), the other UTSim messages as the
generated protobuf classes; a message type UTSim does not know is decoded with the
protobuf schema stored in the file, its class built by mcap's protobuf decoder
(``mcap_protobuf.decoder.DecoderFactory``, files in any order), as MCAP tools build it.
Only the schema's imports are checked here first, so that a set missing an import or
importing in a cycle is named as such (the decoder reports either as a file "not loaded").
"""

from __future__ import annotations

import hashlib
import io
import logging
import os
import struct
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import IO, Any, TypeAlias, TypeVar

from google.protobuf import descriptor_pb2
from google.protobuf.message import DecodeError, Message
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Metadata, Schema
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory

from utsim.errors import UtsimError
from utsim.keys import PROTO_PACKAGE
from utsim.messages import AgentStep, DeliveryBatch, MediumStep, StateFrame, parse
from utsim.schemas import MESSAGE_ENCODING, SCHEMA_ENCODING, generated_class

log = logging.getLogger(__name__)

MCAP_MAGIC = b"\x89MCAP0\r\n"

Decoded: TypeAlias = StateFrame | AgentStep | MediumStep | DeliveryBatch | Message
D = TypeVar("D")
Raw: TypeAlias = tuple[Schema | None, Channel, McapMessage]

TYPED: dict[str, Callable[[bytes], Decoded]] = {
    f"{PROTO_PACKAGE}.StateFrame": StateFrame.decode,
    f"{PROTO_PACKAGE}.AgentStep": AgentStep.decode,
    f"{PROTO_PACKAGE}.MediumStep": MediumStep.decode,
    f"{PROTO_PACKAGE}.DeliveryBatch": DeliveryBatch.decode,
}
"""Decoders of the struct-of-arrays messages, by full message name."""

_TRUNCATED = (McapError, struct.error, EOFError, ValueError)


ZSTD_LEVELS = range(1, 23)
"""The zstd levels a recording's chunks may be written at."""


def zstd_level_problem(level: int) -> str | None:
    """Why `level` cannot be a recording's zstd level (None: it can)."""
    return None if level in ZSTD_LEVELS else f"zstd level {level} is not one of {ZSTD_LEVELS[0]}..{ZSTD_LEVELS[-1]}"


class RecordingReadError(UtsimError):
    """A recording that cannot be read, or a message in it without a usable schema."""


def decode(type_name: str, data: bytes, schema: Schema | None = None) -> Decoded:
    """Decode one message of full type name `type_name`; WireError on garbage.

    UTSim types give typed records; other types need `schema`, the MCAP schema
    record the message was stored with.
    """
    typed = TYPED.get(type_name)
    if typed is not None:
        return typed(data)
    cls = generated_class(type_name)
    if cls is not None:
        return parse(cls, data)
    if schema is None:
        raise RecordingReadError(f"no schema to decode a {type_name or 'schemaless'} message")
    return parse(schema_class(schema), data)


def schema_class(schema: Schema) -> type[Message]:
    """The protobuf class of an MCAP protobuf schema, built from the schema's own FileDescriptorSet."""
    if schema.encoding != SCHEMA_ENCODING:
        raise RecordingReadError(f"schema {schema.name!r} is {schema.encoding!r}, not protobuf")
    return _class_from(bytes(schema.data), schema.name)


@lru_cache(maxsize=64)
def _class_from(descriptor_set: bytes, name: str) -> type[Message]:
    """The class of `name` from a FileDescriptorSet, its files in any order (MCAP asks for none)."""
    try:
        files = descriptor_pb2.FileDescriptorSet.FromString(descriptor_set).file
    except DecodeError as exc:
        raise RecordingReadError(f"the schema of {name} is not a FileDescriptorSet: {exc}") from None
    _check_imports(name, {f.name: f.dependency for f in files})
    schema = Schema(id=0, name=name, encoding=SCHEMA_ENCODING, data=descriptor_set)
    try:
        decoder = DecoderFactory().decoder_for(MESSAGE_ENCODING, schema)
    except (McapError, TypeError, KeyError, ValueError) as exc:  # McapError: no such type, a file held twice
        raise RecordingReadError(f"the schema of {name}: {exc}") from None
    if decoder is None:
        raise RecordingReadError(f"the schema of {name} is not protobuf")
    return type(decoder(b""))  # the decoder parses into the class it built


def _check_imports(name: str, imports: Mapping[str, Sequence[str]]) -> None:
    """RecordingReadError unless every file of the schema of `name` is there for the files importing it, without a cycle.

    `imports` holds the imports of every file of the set, by file name.
    """
    checked: set[str] = set()

    def check(file_name: str, path: tuple[str, ...]) -> None:
        if file_name in checked:
            return
        if file_name in path:
            raise RecordingReadError(f"the schema of {name}: {' -> '.join((*path, file_name))} is an import cycle")
        if file_name not in imports:
            raise RecordingReadError(f"the schema of {name}: {path[-1]} imports {file_name}, which it does not hold")
        for dependency in imports[file_name]:
            check(dependency, (*path, file_name))
        checked.add(file_name)

    for file_name in imports:
        check(file_name, ())


def is_complete(stream: IO[bytes]) -> bool:
    """Whether the MCAP on `stream` ends with its footer and magic (a finished recording)."""
    try:
        stream.seek(-len(MCAP_MAGIC), io.SEEK_END)
    except OSError:
        return False
    if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
        return False
    try:
        stream.seek(0)
        SeekingReader(stream).get_summary()
    except _TRUNCATED:
        return False
    return True


def end_time_ns(path: str | os.PathLike[str]) -> int | None:
    """Log time of the recording's last message, from its summary (None: a file without one)."""
    with _open(path) as stream:
        if not is_complete(stream):
            return None
        stream.seek(0)
        summary = SeekingReader(stream).get_summary()
    return int(summary.statistics.message_end_time) if summary and summary.statistics else None


def _every_record(stream: IO[bytes]) -> Iterator[Any]:
    """Every MCAP record in file order (chunks opened), stopping quietly where the file was cut."""
    stream.seek(0)
    records = StreamReader(stream, skip_magic=False).records
    started = False
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except _TRUNCATED as exc:
            if not started:
                raise RecordingReadError(f"not an MCAP recording: {exc}") from exc
            log.warning("recording ends early (%s); read up to its last whole chunk", exc or type(exc).__name__)
            return
        started = True
        yield record


def salvage(path: str | os.PathLike[str]) -> Iterator[Schema | Channel | McapMessage | Metadata | Attachment]:
    """Every schema, channel, message, metadata and attachment record readable from `path`, in file order.

    Works on complete and on cut recordings (up to the last whole chunk); raises
    RecordingReadError for a file that is not MCAP at all.
    """
    try:
        stream = open(path, "rb")
    except OSError as exc:
        raise RecordingReadError(f"cannot open {os.fspath(path)}: {exc.strerror}") from exc
    with stream:
        for record in _every_record(stream):
            if isinstance(record, (Schema, Channel, McapMessage, Metadata, Attachment)):
                yield record


def _linear(stream: IO[bytes], topics: set[str] | None) -> Iterator[Raw]:
    """Messages in file order, stopping quietly where the file was cut."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    for record in _every_record(stream):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, McapMessage):
            channel = channels.get(record.channel_id)
            if channel is None:
                raise RecordingReadError(f"message on unknown channel {record.channel_id}")
            if topics is None or channel.topic in topics:
                yield schemas.get(channel.schema_id), channel, record


def parts(path: str | os.PathLike[str]) -> list[Path]:
    """The recording at `path`, then the parts a recorder of the same run started again wrote after it, in order.

    A recorder whose ``--out`` already holds the start of its run continues into
    ``<stem>.part2.mcap``, ``<stem>.part3.mcap``, ... beside it (recorder.service).
    """
    first = Path(path)
    found = [first]
    while (part := first.with_name(f"{first.stem}.part{len(found) + 1}{first.suffix}")).is_file():
        found.append(part)
    return found


def iter_raw(path: str | os.PathLike[str], topics: Iterable[str] | None = None, *,
             log_time_order: bool = True) -> Iterator[Raw]:
    """(schema, channel, message) records of the recording at `path` and its parts, optionally of some topics.

    A part holds later sim time than the one before it, so the parts are read one after the other.
    A recorder started again is handed, on each key, the newest sample its publisher kept
    (utsim.zconfig.cached_publisher): one the part before already holds as its last on that
    topic is left out.
    """
    wanted = set(topics) if topics is not None else None
    found = parts(path)
    last_before: dict[str, tuple[int, bytes]] = {}
    for index, part in enumerate(found):
        tracked = index + 1 < len(found)
        last: dict[str, tuple[int, bytes]] = {}
        with _open(part) as stream:
            if is_complete(stream):
                stream.seek(0)
                records: Iterator[Raw] = SeekingReader(stream).iter_messages(topics=wanted,
                                                                             log_time_order=log_time_order)
            else:
                records = _linear(stream, wanted)
            for record in records:
                _, channel, message = record
                if last_before:
                    seen = last_before.get(channel.topic)
                    if seen is not None and seen == (message.log_time, _digest(message.data)):
                        continue
                if tracked:
                    last[channel.topic] = (message.log_time, _digest(message.data))
                yield record
        last_before = last


def _digest(data: bytes) -> bytes:
    return hashlib.blake2b(data, digest_size=16).digest()


def iter_messages(path: str | os.PathLike[str], topics: Iterable[str] | None = None, *,
                  log_time_order: bool = True) -> Iterator[tuple[str, int, Decoded]]:
    """(topic, log time in ns of sim time, decoded message) for every message of the recording."""
    for schema, channel, message in iter_raw(path, topics, log_time_order=log_time_order):
        if schema is None:
            raise RecordingReadError(f"channel {channel.topic!r} has no schema")
        yield channel.topic, message.log_time, decode(schema.name, message.data, schema)


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """Every metadata record of the recording, by name."""
    return {m.name: dict(m.metadata) for m in _records(path, Metadata)}


def read_attachments(path: str | os.PathLike[str]) -> list[Attachment]:
    """Every attachment of the recording (the scenario file among them)."""
    return list(_records(path, Attachment))


def _open(path: str | os.PathLike[str]) -> IO[bytes]:
    try:
        return open(path, "rb")
    except OSError as exc:
        raise RecordingReadError(f"cannot open {os.fspath(path)}: {exc.strerror}") from exc


def _records(path: str | os.PathLike[str], kind: type) -> Iterator[Any]:
    with _open(path) as stream:
        if is_complete(stream):
            stream.seek(0)
            reader = SeekingReader(stream)
            yield from (reader.iter_metadata() if kind is Metadata else reader.iter_attachments())
            return
        stream.seek(0)
        records = StreamReader(stream, skip_magic=False).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except _TRUNCATED:
                return
            if isinstance(record, kind):
                yield record


@dataclass(frozen=True)
class Record:
    """One recorded UTSim message, decoded on demand."""

    topic: str
    log_time_ns: int
    type_name: str
    """Short message name, e.g. 'StateFrame'."""
    data: bytes
    publish_time_ns: int = 0
    """Wall clock when the recorder received it, ns since the Unix epoch."""

    def decode(self) -> Decoded:
        return decode(f"{PROTO_PACKAGE}.{self.type_name}", self.data)

    def decode_as(self, kind: type[D]) -> D:
        """The message as `kind` (the record's type; RecordingReadError when it is another)."""
        message = self.decode()
        if not isinstance(message, kind):
            raise RecordingReadError(f"{self.topic}: a {self.type_name}, not a {kind.__name__}")
        return message


def records(path: str | os.PathLike[str], types: Iterable[str] | None = None) -> Iterator[Record]:
    """UTSim messages of the recording (optionally of some short type names), undecoded."""
    wanted = set(types) if types is not None else None
    for schema, channel, message in iter_raw(path):
        name = schema.name.removeprefix(PROTO_PACKAGE + ".") if schema else ""
        if generated_class(f"{PROTO_PACKAGE}.{name}") is None or (wanted is not None and name not in wanted):
            continue
        yield Record(channel.topic, message.log_time, name, bytes(message.data), message.publish_time)


def decoded(path: str | os.PathLike[str], type_name: str) -> Iterator[tuple[int, Any]]:
    """(log time ns, decoded record) of every message of one short type name, e.g. 'StateFrame'."""
    for record in records(path, [type_name]):
        yield record.log_time_ns, record.decode()
