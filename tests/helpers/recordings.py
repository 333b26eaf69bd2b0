"""What two recordings are compared by: the payloads of their simulation topics."""

from __future__ import annotations

from pathlib import Path

from utsim.recording import records


def payloads(path: Path) -> dict[str, list[bytes]]:
    """Simulation payloads per topic (without the run id); recorder progress is timing, not simulation."""
    out: dict[str, list[bytes]] = {}
    for record in records(path):
        if record.type_name == "RecorderStep":
            continue
        topic = record.topic.split("/", 2)[2]
        out.setdefault(topic, []).append(record.data)
    return out


def assert_same_payloads(reference: Path, recording: Path) -> None:
    here, there = payloads(reference), payloads(recording)
    assert sorted(here) == sorted(there)
    for topic in here:
        assert here[topic] == there[topic], topic
