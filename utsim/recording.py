"""Reading a UTSim MCAP recording back into typed records."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from utsim import messages
from utsim.keys import PROTO_PACKAGE

_DECODERS: dict[str, Any] = {
    "StateFrame": messages.StateFrame.decode,
    "AgentStep": messages.AgentStep.decode,
    "MediumStep": messages.MediumStep.decode,
    "DeliveryBatch": messages.DeliveryBatch.decode,
    "EventBatch": lambda data: messages.parse(messages.EventBatch, data),
    "RecorderStep": lambda data: messages.parse(messages.RecorderStep, data),
    "RunEnd": lambda data: messages.parse(messages.RunEnd, data),
}


@dataclass(frozen=True)
class Record:
    topic: str
    log_time_ns: int
    type_name: str
    """Short message name, e.g. 'StateFrame'."""
    data: bytes

    def decode(self) -> Any:
        return _DECODERS[self.type_name](self.data)


def records(path: str | Path, types: Iterable[str] | None = None) -> Iterator[Record]:
    """Every message of a recording in log-time order, optionally only of the given short type names."""
    wanted = set(types) if types is not None else None
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            name = schema.name.removeprefix(PROTO_PACKAGE + ".") if schema else ""
            if name not in _DECODERS or (wanted is not None and name not in wanted):
                continue
            yield Record(channel.topic, message.log_time, name, message.data)


def decoded(path: str | Path, type_name: str) -> Iterator[tuple[int, Any]]:
    """(log time ns, decoded record) of every message of one type."""
    for record in records(path, [type_name]):
        yield record.log_time_ns, record.decode()
