"""The MCAP file of a run, written with mcap's low-level writer.

Chunked (about 1 MB a chunk), ZSTD-compressed (level `ZSTD_LEVEL` unless told), with
every index and the summary.
One channel per zenoh key, registered the first time the key is seen, with the
protobuf schema of its message type (one schema per type); a key that later claims
another type is refused. Written chunks reach the OS at once (:class:`WriteThroughFile`),
and a chunk is closed at least every FLUSH_INTERVAL_S of wall time, so a recording
whose process is killed stays readable up to its last whole chunk, at most about a
second behind.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import IO, Any, cast

import mcap.writer
import zstandard
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, IndexType, Writer

from utsim.errors import UtsimError
from utsim.recording import zstd_level_problem
from utsim.schemas import MESSAGE_ENCODING, SCHEMA_ENCODING, file_descriptor_set, generated_class

log = logging.getLogger(__name__)

CHUNK_SIZE_BYTES = 1024 * 1024
FLUSH_INTERVAL_S = 1.0
"""Longest wall time a written message may wait in an open chunk."""
SCENARIO_MEDIA_TYPE = "application/xml"
RUN_METADATA = "utsim"
"""The metadata record of what ran: run id, seed, scenario, versions, command line, zstd level."""
ZSTD_LEVEL = 1
"""Chunk compression level: zstd's fastest standard level. At 10,000 UAVs it compresses
2.5 times faster than level 3 (zstd's and mcap's default) for files about a fifth bigger."""
ZSTD_DEFAULT_LEVEL = 3
"""zstd's own default, what mcap's writer uses when the level cannot be set."""

_level: ContextVar[int | None] = ContextVar("utsim_zstd_level", default=None)


class _LeveledZstandard:
    """Stands in for the zstandard module inside mcap's writer.

    mcap's writer (1.6) compresses each chunk with ``zstandard.compress`` at zstd's
    default level and has no setting for it: no level argument, no compression hook,
    and the compressing sits in its private ``__finalize_chunk`` with the rest of the
    chunk's writing, which a subclass could replace only by copying it. This compresses
    at the level of the McapRecording that is writing (a ContextVar set around each of
    its calls into the writer, so only in that thread or task), and exactly as before
    for any other writer in the process, one writing at the same time included.
    """

    def __getattr__(self, name: str) -> Any:
        return getattr(zstandard, name)

    @staticmethod
    def compress(data: bytes, *args: Any, **kwargs: Any) -> bytes:
        level = _level.get()
        if level is None:
            return zstandard.compress(data, *args, **kwargs)
        return zstandard.ZstdCompressor(level=level).compress(data)


LEVEL_SETTABLE = getattr(mcap.writer, "zstandard", None) is zstandard
"""Whether this mcap version compresses through its module's `zstandard` (else chunks get zstd's default level)."""
if LEVEL_SETTABLE:
    mcap.writer.zstandard = _LeveledZstandard()  # type: ignore[attr-defined, assignment]


class RecordingError(UtsimError):
    """The recording cannot take what it was given (a key changing type, a closed file)."""


def check_zstd_level(level: int) -> None:
    problem = zstd_level_problem(level)
    if problem:
        raise RecordingError(problem)


class WriteThroughFile:
    """A binary file that hands every write to the OS at once.

    mcap's writer only writes to its stream when a chunk (or a metadata or attachment
    record) is complete, so flushing after each write means flushing after each chunk.
    It is deliberately not an ``io.RawIOBase``: mcap would wrap that in a buffer.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self._file = open(path, "wb")

    def write(self, data: bytes) -> int:
        n = self._file.write(data)
        self._file.flush()
        return n

    def tell(self) -> int:
        return self._file.tell()

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()

    @property
    def closed(self) -> bool:
        return self._file.closed


class McapRecording:
    """One MCAP file being written; not thread-safe (the recorder writes from one thread)."""

    def __init__(self, output: IO[bytes] | WriteThroughFile, *, chunk_size: int = CHUNK_SIZE_BYTES,
                 library: str = "", close_output: bool = False, zstd_level: int = ZSTD_LEVEL) -> None:
        """Start an MCAP file on `output` (a binary stream with write and tell).

        `library` names the writing program in the header; `close_output` closes
        `output` in :meth:`finish`; `zstd_level` (1-22) trades speed for size.
        """
        self.zstd_level = ZSTD_DEFAULT_LEVEL
        """The level chunks are compressed at from here on (see :meth:`use_level`)."""
        self.use_level(zstd_level)
        self._output = output
        self._close_output = close_output
        self._writer = Writer(cast(IO[Any], output), chunk_size=chunk_size, compression=CompressionType.ZSTD,
                              index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True,
                              use_chunking=True, use_statistics=True, use_summary_offsets=True)
        self._writer.start(profile="", library=f"{library} {LIBRARY_IDENTIFIER}".strip())
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._sequence: dict[int, int] = {}
        self._finished = False
        self.messages_written = 0
        self._flushed_at = time.monotonic()

    def use_level(self, level: int) -> None:
        """Compress the chunks from here on at zstd `level` (1-22), if this mcap version lets it be set."""
        check_zstd_level(level)
        if LEVEL_SETTABLE:
            self.zstd_level = level
        elif level != ZSTD_DEFAULT_LEVEL:
            log.warning("this mcap version compresses chunks at zstd's default level, not %d", level)

    @contextmanager
    def _at_level(self) -> Iterator[None]:
        """Around a call into the writer that may close a chunk: it is compressed at this recording's level."""
        token = _level.set(self.zstd_level)
        try:
            yield
        finally:
            _level.reset(token)

    @classmethod
    def create(cls, path: str | os.PathLike[str], *, chunk_size: int = CHUNK_SIZE_BYTES,
               library: str = "", zstd_level: int = ZSTD_LEVEL) -> McapRecording:
        """A recording into a new file at `path` (parent folders are made)."""
        check_zstd_level(zstd_level)  # before the file exists
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        return cls(WriteThroughFile(path), chunk_size=chunk_size, library=library, close_output=True,
                   zstd_level=zstd_level)

    @property
    def finished(self) -> bool:
        return self._finished

    @property
    def topics(self) -> dict[str, str]:
        """Message type of every channel registered so far, by topic."""
        return {topic: type_name for topic, (_, type_name) in self._channels.items()}

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._check_open()
        self._writer.add_metadata(name, data)  # outside chunks: never compressed

    def add_attachment(self, name: str, media_type: str, data: bytes, *, log_time_ns: int = 0,
                       create_time_ns: int = 0) -> None:
        self._check_open()
        self._writer.add_attachment(create_time=create_time_ns, log_time=log_time_ns, name=name,  # never compressed
                                    media_type=media_type, data=data)

    def write(self, topic: str, type_name: str, log_time_ns: int, publish_time_ns: int, data: bytes, *,
              schema_data: bytes | None = None) -> None:
        """Add one message of protobuf type `type_name` (full name) on channel `topic`.

        `schema_data` is the FileDescriptorSet of a type utsim.proto does not define
        (Foxglove's schemas, or a schema copied from another recording).
        """
        self._check_open()
        with self._at_level():
            channel_id = self._channel(topic, type_name, schema_data)
            sequence = self._sequence[channel_id] = (self._sequence[channel_id] + 1) & 0xFFFFFFFF
            self._writer.add_message(channel_id=channel_id, log_time=log_time_ns, data=data,
                                     publish_time=publish_time_ns, sequence=sequence)
            self.messages_written += 1
            now = time.monotonic()
            if now - self._flushed_at >= FLUSH_INTERVAL_S:
                self._writer.flush()
                self._flushed_at = now

    def finish(self) -> None:
        """Write the last chunk, the indexes and the summary; close the file if owned."""
        if self._finished:
            return
        self._finished = True
        with self._at_level():
            self._writer.finish()
        if self._close_output:
            self._output.close()
        else:
            self._output.flush()

    def _channel(self, topic: str, type_name: str, schema_data: bytes | None = None) -> int:
        known = self._channels.get(topic)
        if known is not None:
            channel_id, known_type = known
            if known_type != type_name:
                raise RecordingError(f"topic {topic!r} carries {known_type}, refusing a {type_name} message")
            return channel_id
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            if schema_data is None:
                if generated_class(type_name) is None:
                    raise RecordingError(f"no schema for {type_name} messages on {topic!r}")
                schema_data = file_descriptor_set()
            schema_id = self._writer.register_schema(name=type_name, encoding=SCHEMA_ENCODING, data=schema_data)
            self._schemas[type_name] = schema_id
        channel_id = self._writer.register_channel(topic=topic, message_encoding=MESSAGE_ENCODING,
                                                   schema_id=schema_id)
        self._channels[topic] = (channel_id, type_name)
        self._sequence[channel_id] = 0
        return channel_id

    def _check_open(self) -> None:
        if self._finished:
            raise RecordingError("the recording is finished")
