"""`utsim recover`: a cut recording rewritten into a complete, indexed MCAP file.

A recorder killed with SIGKILL (or a full disk, or a power cut) leaves whole chunks
on disk but no summary, no indexes and no footer: most tools refuse such a file.
:func:`recover` reads every record that is still readable (up to the last whole
chunk, :func:`utsim.recording.salvage`) and writes them, with their original
schemas, channels, log and publish times, metadata and attachments, into a new file
with chunk indexes, statistics and summary. It adds a ``utsim.recover`` metadata
record saying where the messages came from. A complete file can be recovered too
(the copy is equivalent).
"""

from __future__ import annotations

import itertools
import logging
import os
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Attachment, Channel, Message, Metadata, Schema

from recorder.mcap_file import RUN_METADATA, McapRecording
from utsim.errors import UtsimError
from utsim.recording import RecordingReadError, is_complete, salvage

log = logging.getLogger(__name__)

RECOVER_METADATA = "utsim.recover"


@dataclass(frozen=True)
class Recovered:
    messages: int
    channels: int
    metadata: int
    attachments: int
    skipped_schemaless: int
    source_complete: bool
    last_log_time_ns: int


def recover(source: str | os.PathLike[str], out: str | os.PathLike[str]) -> Recovered:
    """Rewrite what is readable of `source` into a complete recording at `out`."""
    src, dst = Path(source), Path(out)
    if not src.is_file():
        raise RecordingReadError(f"{src}: no such file")
    if dst.exists() and dst.resolve() == src.resolve():
        raise UtsimError(f"{dst}: refusing to overwrite the recording being recovered")
    with open(src, "rb") as stream:
        complete = is_complete(stream)
    records = salvage(src)
    first = next(records, None)  # a non-MCAP file fails here, before the output exists
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages = metadata = attachments = schemaless = 0
    last = 0
    recording = McapRecording.create(dst, library="utsim-recover")
    try:
        for record in itertools.chain([first] if first is not None else [], records):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                schema = schemas.get(channel.schema_id) if channel is not None else None
                if channel is None or schema is None:
                    schemaless += 1
                    continue
                recording.write(channel.topic, schema.name, record.log_time, record.publish_time, bytes(record.data),
                                schema_data=bytes(schema.data))
                messages += 1
                last = max(last, record.log_time)
            elif isinstance(record, Metadata):
                if record.name != RECOVER_METADATA:
                    recording.add_metadata(record.name, dict(record.metadata))
                    metadata += 1
                    _keep_level(recording, record)
            elif isinstance(record, Attachment):
                recording.add_attachment(record.name, record.media_type, bytes(record.data),
                                         log_time_ns=record.log_time, create_time_ns=record.create_time)
                attachments += 1
        result = Recovered(messages, len(recording.topics), metadata, attachments, schemaless, complete, last)
        recording.add_metadata(RECOVER_METADATA, {
            "source": str(src), "source_complete": str(complete).lower(), "messages": str(messages),
            "last_log_time_ns": str(last), "skipped_schemaless": str(schemaless)})
    finally:
        recording.finish()
    if schemaless:
        log.warning("%d messages without a channel or schema could not be kept", schemaless)
    return result


def _keep_level(recording: McapRecording, record: Metadata) -> None:
    """The recovered file goes on at the level the recorder wrote (its ``utsim`` metadata says which)."""
    if record.name != RUN_METADATA:
        return
    try:
        recording.use_level(int(record.metadata.get("zstd_level", "")))
    except (ValueError, UtsimError):
        return
