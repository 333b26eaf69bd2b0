"""The recorder: MCAP files with schemas that decode back, and the service's end-of-run protocol."""

from __future__ import annotations

import dataclasses
import io
import logging
import queue
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh
import zstandard
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from helpers.commands import chunks_at_level, rid, utsim
from helpers.fake_world import SCENARIO, STEP_NS, TIMEOUT_S, FakeWorld, Service
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from mcap.writer import Writer
from mcap_protobuf.decoder import DecoderFactory

from recorder import mcap_file
from recorder.mcap_file import McapRecording, RecordingError
from recorder.pipeline import Pipeline, Received
from recorder.service import RecorderConfig, main, out_path
from utsim.errors import UtsimError
from utsim.garbage import DropCounter
from utsim.keys import Keys
from utsim.messages import (
    POWERED,
    AgentStep,
    Event,
    EventBatch,
    MediumStep,
    RecorderStep,
    RunEnd,
    StateFrame,
    UavMessage,
    parse,
)
from utsim.recording import RecordingReadError, is_complete, iter_messages, read_attachments, read_metadata
from utsim.schemas import message_names
from utsim.seal import RunSeal
from utsim.zconfig import ZenohOptions, free_port, loopback_endpoint, read_sim_time, sim_time_attachment

KEYS = Keys("rec")


def frame(tick: int, answered: tuple[str, ...] = ()) -> StateFrame:
    n = 3
    return StateFrame(tick=tick, sim_time_ns=tick * STEP_NS, step_ns=STEP_NS, lockstep=True, answered=answered,
                      ids=np.arange(1, n + 1, dtype=np.uint32),
                      position=np.arange(3 * n, dtype=np.float32).reshape(n, 3) + tick,
                      velocity=np.zeros((n, 3), np.float32), status=np.full(n, POWERED, np.uint32),
                      battery=np.ones(n, np.float32))


def agent_step(tick: int, host: str = "h1") -> AgentStep:
    return AgentStep(tick=tick, host=host, ids=np.array([1, 2, 3], np.uint32), velocity=np.ones((3, 3), np.float32),
                     flags=np.full(3, POWERED, np.uint32), battery=np.ones(3, np.float32),
                     transmissions=[UavMessage(msg_id=(1 << 32) | tick, sender=1, tick=tick, text="hello")])


def medium_step(tick: int) -> MediumStep:
    return MediumStep.empty(tick, "medium")


def events(tick: int) -> EventBatch:
    return EventBatch(tick=tick, sim_time_ns=tick * STEP_NS, events=[Event(kind=9, uav=1, other="drone 2")])


# ---------------------------------------------------------------------------------------------
# The MCAP file, in memory.

def sample_recording(out: io.BytesIO) -> list[tuple[str, str, int, bytes]]:
    """Write a small recording to `out`; returns what was written (topic, type, log time, data)."""
    written = [
        (KEYS.state, "utsim.v1.StateFrame", 0, frame(0).encode()),
        (KEYS.step("agents", "h1"), "utsim.v1.AgentStep", 0, agent_step(0).encode()),
        (KEYS.step("medium", "medium"), "utsim.v1.MediumStep", 0, medium_step(0).encode()),
        (KEYS.events, "utsim.v1.EventBatch", STEP_NS, events(1).SerializeToString()),
        (KEYS.state, "utsim.v1.StateFrame", STEP_NS, frame(1).encode()),
        (KEYS.step("recorder", "r"), "utsim.v1.RecorderStep", STEP_NS,
         RecorderStep(tick=1, name="r", messages_written=5).SerializeToString()),
        (KEYS.end, "utsim.v1.RunEnd", STEP_NS, RunEnd(tick=1, reason="until").SerializeToString()),
    ]
    recording = McapRecording(out, chunk_size=256, library="test")
    recording.add_metadata("utsim", {"run_id": "rec"})
    recording.add_attachment("basic.xml", "application/xml", SCENARIO.read_bytes())
    for topic, type_name, log_time, data in written:
        recording.write(topic, type_name, log_time, 1_700_000_000_000_000_000 + log_time, data)
    assert recording.messages_written == len(written)
    recording.finish()
    return written


def test_mcap_round_trip_has_a_protobuf_schema_on_every_channel() -> None:
    out = io.BytesIO()
    written = sample_recording(out)
    out.seek(0)
    reader = make_reader(out)
    summary = reader.get_summary()
    assert summary is not None
    assert summary.statistics is not None and summary.statistics.message_count == len(written)
    assert len(summary.chunk_indexes) > 1
    assert {c.topic for c in summary.channels.values()} == {t for t, *_ in written}
    for channel in summary.channels.values():
        assert channel.message_encoding == "protobuf"
        assert channel.schema_id != 0, f"schemaless channel {channel.topic}"
        schema = summary.schemas[channel.schema_id]
        assert schema.encoding == "protobuf"
        assert schema.name == KEYS.message_type(channel.topic)
    assert len(summary.schemas) == len({ty for _, ty, *_ in written})

    got = [(channel.topic, schema.name if schema else "", message.log_time, message.data)
           for schema, channel, message in reader.iter_messages(log_time_order=False)]
    assert got == written
    assert [m.metadata for m in reader.iter_metadata()] == [{"run_id": "rec"}]
    (attachment,) = reader.iter_attachments()
    assert (attachment.name, attachment.media_type, attachment.data) == ("basic.xml", "application/xml",
                                                                         SCENARIO.read_bytes())


def test_mcap_messages_decode_with_the_schema_stored_in_the_file() -> None:
    out = io.BytesIO()
    sample_recording(out)
    out.seek(0)
    reader = make_reader(out)
    for schema, _, message in reader.iter_messages():
        assert schema is not None
        files = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
        assert [f.name for f in files.file] == ["utsim.proto"]
        pool = descriptor_pool.DescriptorPool()  # not the default pool utsim_pb2 registered in
        for f in files.file:
            pool.Add(f)
        cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
        decoded = cls.FromString(message.data)
        if schema.name == "utsim.v1.StateFrame":
            assert list(decoded.ids) == [1, 2, 3] and len(decoded.position) == 9
        if schema.name == "utsim.v1.AgentStep":
            assert list(decoded.sent.text) == ["hello"] and list(decoded.sent.text_of) == [0]
    # mcap's own protobuf decoder, as Foxglove-style tools read the file.
    out.seek(0)
    decoded = [(c.topic, m) for _, c, _, m in make_reader(out, decoder_factories=[DecoderFactory()])
               .iter_decoded_messages()]
    assert [type(m).DESCRIPTOR.full_name for _, m in decoded] == [KEYS.message_type(t) for t, _ in decoded]


def test_every_utsim_message_has_a_schema() -> None:
    assert {"utsim.v1.StateFrame", "utsim.v1.RunEnd", "utsim.v1.DeliveryBatch"} <= set(message_names())



def test_every_schema_holds_each_file_once_after_its_imports_as_mcap_protobuf_writes_it() -> None:
    from foxglove_schemas_protobuf.GeoJSON_pb2 import GeoJSON
    from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from mcap_protobuf.schema import build_file_descriptor_set

    from utsim.proto import utsim_pb2
    from utsim.schemas import descriptor_set_of, file_descriptor_set

    assert file_descriptor_set() == build_file_descriptor_set(utsim_pb2.RunEnd).SerializeToString()
    for message_class in (SceneUpdate, GeoJSON, LocationFix, PointCloud):  # the visual layer's (utsim.foxglove)
        data = descriptor_set_of(message_class)
        assert data == build_file_descriptor_set(message_class).SerializeToString()
        files = descriptor_pb2.FileDescriptorSet.FromString(data).file
        names = [f.name for f in files]
        assert len(set(names)) == len(names) and names[-1] == message_class.DESCRIPTOR.file.name
        assert all(set(f.dependency) <= set(names[:i]) for i, f in enumerate(files))

def test_a_topic_cannot_change_type() -> None:
    recording = McapRecording(io.BytesIO())
    recording.write(KEYS.state, "utsim.v1.StateFrame", 0, 0, frame(0).encode())
    with pytest.raises(RecordingError, match="StateFrame"):
        recording.write(KEYS.state, "utsim.v1.RunEnd", 0, 0, b"")


def test_the_zstd_level_is_the_recordings_own(tmp_path: Path) -> None:
    """mcap's writer has no level setting: ours reaches its chunks, and leaves other writers at zstd's default."""
    data = _wordy(40)  # level 19 packs it tighter than level 1
    sizes = {}
    for level in (1, 19):
        path = tmp_path / f"level{level}.mcap"
        recording = McapRecording.create(path, chunk_size=64 * 1024, zstd_level=level)
        for i, payload in enumerate(data):
            recording.write(KEYS.state, "utsim.v1.StateFrame", i, 0, payload)
        recording.finish()
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            assert [m.data for _, _, m in reader.iter_messages()] == data
            assert {c.compression for c in reader.get_summary().chunk_indexes} == {"zstd"}
        sizes[level] = path.stat().st_size
    assert sizes[19] < 0.8 * sizes[1]

    # a plain mcap writer in the same process: zstd's default level, as before
    assert chunks_at_level(_plain_mcap(data), 3)  # zstandard.compress's level
    with pytest.raises(RecordingError, match="zstd level 0"):
        McapRecording(io.BytesIO(), zstd_level=0)



def _wordy(n: int) -> list[bytes]:
    """`n` payloads of about 5 kB that a higher zstd level packs tighter."""
    rng = np.random.default_rng(3)
    words = [b"alpha", b"beta", b"gamma", b"delta", b"uav", b"move", b"x12", b"y50"]
    return [b" ".join(rng.choice(words, 800)) for _ in range(n)]


def _plain_mcap(data: list[bytes]) -> bytes:
    """`data` written by mcap's own Writer, as another library of the process would write it."""
    out = io.BytesIO()
    writer = Writer(out, chunk_size=64 * 1024)
    writer.start()
    channel = writer.register_channel("t", "raw", writer.register_schema("s", "", b""))
    for i, payload in enumerate(data):
        writer.add_message(channel, i, payload, i)
    writer.finish()
    return out.getvalue()


class _Meanwhile(io.BytesIO):
    """An output that, at its first write once armed, runs `other` to the end in another thread.

    Armed before a call of the recording that closes a chunk, that write comes from inside
    the call, while the recording's level is set (`level_then`).
    """

    def __init__(self, other: Callable[[], None]) -> None:
        super().__init__()
        self.other = other
        self.armed = False
        self.level_then: int | None = None

    def write(self, data: Any) -> int:
        if self.armed:
            self.armed = False
            self.level_then = mcap_file._level.get()
            thread = threading.Thread(target=self.other)
            thread.start()
            thread.join(TIMEOUT_S)
        return super().write(data)


def _chunks(data: bytes) -> list[bytes]:
    """The decompressed contents of every chunk of the MCAP `data`, in file order."""
    chunks = [r for r in StreamReader(io.BytesIO(data), emit_chunks=True).records if isinstance(r, Chunk)]
    return [zstandard.decompress(c.data, max_output_size=c.uncompressed_size) for c in chunks]


def test_two_levels_hold_the_same_records_and_a_plain_writer_at_the_same_time_keeps_zstds_default(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("recorder.mcap_file.FLUSH_INTERVAL_S", float("inf"))  # chunks closed by size alone
    data = _wordy(40)
    alone = _plain_mcap(data)
    files: dict[tuple[int, int], bytes] = {}
    plain: list[bytes] = []
    for level, attempt in ((1, 0), (19, 0), (19, 1)):
        out = _Meanwhile(lambda: plain.append(_plain_mcap(data)))  # another thread's writer, inside our call
        recording = McapRecording(out, chunk_size=64 * 1024, library="test", zstd_level=level)
        other = io.BytesIO()
        interleaved = Writer(other, chunk_size=16 * 1024)  # this thread's, between our calls
        interleaved.start()
        channel = interleaved.register_channel("t", "raw", interleaved.register_schema("s", "", b""))
        for i, payload in enumerate(data):
            recording.write(KEYS.state, "utsim.v1.StateFrame", i, 0, payload)
            interleaved.add_message(channel, i, payload, i)
        out.armed = True
        recording.finish()
        interleaved.finish()
        assert out.level_then == level
        files[level, attempt] = out.getvalue()
        assert len(_chunks(other.getvalue())) > 3 and chunks_at_level(other.getvalue(), 3)
    assert files[19, 0] == files[19, 1]  # the same input at the same level: the same bytes
    fast, tight = files[1, 0], files[19, 0]
    assert len(_chunks(fast)) > 1 and _chunks(fast) == _chunks(tight)  # the same records, chunk by chunk
    assert chunks_at_level(fast, 1) and chunks_at_level(tight, 19) and len(tight) <= len(fast)
    with io.BytesIO(tight) as stream:
        assert [m.data for _, _, m in make_reader(stream).iter_messages()] == data
    assert len(plain) == 3 and all(p == alone for p in plain) and chunks_at_level(alone, 3)

def test_reading_helpers_decode_typed_records(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    recording = McapRecording.create(path, library="test")
    recording.add_metadata("utsim", {"run_id": "rec", "seed": "1"})
    for tick in range(3):
        recording.write(KEYS.state, "utsim.v1.StateFrame", tick * STEP_NS, 0, frame(tick).encode())
        recording.write(KEYS.step("agents", "h1"), "utsim.v1.AgentStep", tick * STEP_NS, 0, agent_step(tick).encode())
    recording.write(KEYS.end, "utsim.v1.RunEnd", 2 * STEP_NS, 0, RunEnd(tick=2).SerializeToString())
    recording.finish()

    with open(path, "rb") as stream:
        assert is_complete(stream)
    got = list(iter_messages(path))
    assert [type(m).__name__ for _, _, m in got] == ["StateFrame", "AgentStep"] * 3 + ["RunEnd"]
    frames = [m for _, _, m in iter_messages(path, topics=[KEYS.state])]
    assert [f.tick for f in frames] == [0, 1, 2]  # type: ignore[union-attr]
    assert np.array_equal(frames[2].position, frame(2).position)  # type: ignore[union-attr]
    assert [t for _, t, _ in got] == [0, 0, STEP_NS, STEP_NS, 2 * STEP_NS, 2 * STEP_NS, 2 * STEP_NS]
    assert read_metadata(path) == {"utsim": {"run_id": "rec", "seed": "1"}}


def test_an_unfinished_recording_reads_up_to_its_last_chunk(tmp_path: Path) -> None:
    """What a SIGKILLed recorder leaves: whole chunks on disk, no summary, no footer."""
    path = tmp_path / "killed.mcap"
    recording = McapRecording.create(path, chunk_size=2048)
    for tick in range(200):
        recording.write(KEYS.state, "utsim.v1.StateFrame", tick * STEP_NS, 0, frame(tick).encode())
    # Not finished: only the chunks completed so far are in the file.
    with open(path, "rb") as stream:
        assert not is_complete(stream)
    ticks = [m.tick for _, _, m in iter_messages(path)]  # type: ignore[union-attr]
    assert 0 < len(ticks) < 200
    assert ticks == list(range(len(ticks)))
    recording.finish()
    assert [m.tick for _, _, m in iter_messages(path)] == list(range(200))  # type: ignore[union-attr]


def test_reading_something_else_than_mcap_fails(tmp_path: Path) -> None:
    path = tmp_path / "not.mcap"
    path.write_bytes(b"<ArrayOfObjectState/>")
    with pytest.raises(RecordingReadError, match="not an MCAP"):
        list(iter_messages(path))


# ---------------------------------------------------------------------------------------------
# The service over zenoh, against a fake world in this test.

@pytest.fixture()
def world(request: pytest.FixtureRequest) -> Iterator[FakeWorld]:
    w = FakeWorld(f"rec-{request.node.name[-24:]}")
    yield w
    w.close()


def recorder_steps(world: FakeWorld) -> queue.Queue[zenoh.Sample]:
    return world.listen(world.keys.step("recorder", "recorder"))


def next_step(steps: queue.Queue[zenoh.Sample]) -> tuple[RecorderStep, int | None]:
    sample = steps.get(timeout=TIMEOUT_S)
    return parse(RecorderStep, sample.payload.to_bytes()), read_sim_time(sample)  # type: ignore[return-value]


def announced(tmp_path: Path, frames: list[StateFrame], every: int) -> list[int]:
    """Ticks the writer announces for `frames` arriving one at a time, then finishing."""
    ticks: list[int] = []
    recording = McapRecording.create(tmp_path / "run.mcap")
    seal = RunSeal.new()
    pipeline = Pipeline(recording, KEYS, "r", lambda tick, sim, written, final: ticks.append(tick), 1.0,
                        DropCounter(logging.getLogger("test")), seal=seal, announce_every=every)
    taken_all = threading.Event()

    class OneAtATime(queue.Queue[Received]):
        """Hands the writer one sample per wake-up, as a live run does when it keeps up."""

        def get(self, block: bool = True, timeout: float | None = None) -> Received:
            item = super().get(block, timeout)
            if self.empty():
                taken_all.set()
            return item

        def get_nowait(self) -> Received:
            raise queue.Empty

    inbox = OneAtATime()
    for f in frames:
        payload = f.encode()
        inbox.put(Received(KEYS.state, payload, seal.attachment(KEYS.state, f.sim_time_ns, payload), 0))
    stop = threading.Event()
    writer = threading.Thread(target=pipeline.run, args=(inbox, stop))
    writer.start()
    assert taken_all.wait(TIMEOUT_S)
    stop.set()  # the last frame taken is handled, then the writer finishes the file
    writer.join(TIMEOUT_S)
    assert not writer.is_alive()
    assert [m.tick for _, _, m in iter_messages(tmp_path / "run.mcap", topics=[KEYS.state])] == [f.tick for f in frames]
    return ticks


def test_in_lockstep_the_writer_announces_every_nth_frame_and_the_last_one_when_it_finishes(tmp_path: Path) -> None:
    assert announced(tmp_path, [frame(tick) for tick in range(26)], every=10) == [0, 10, 20, 25]


def test_in_real_time_the_writer_announces_every_frame(tmp_path: Path) -> None:
    frames = [dataclasses.replace(frame(tick), lockstep=False) for tick in range(5)]
    assert announced(tmp_path, frames, every=10) == [0, 1, 2, 3, 4]


def test_the_writer_refuses_an_announcement_interval_below_one_tick(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="at least 1 tick"):
        Pipeline(McapRecording(io.BytesIO()), KEYS, "r", lambda *_: None, 1.0, DropCounter(logging.getLogger("t")),
                 seal=RunSeal.new(), announce_every=0)


def test_recorder_service_records_a_run_and_stops_on_run_end(world: FakeWorld, tmp_path: Path) -> None:
    keys = world.keys
    out = tmp_path / "runs" / "run.mcap"
    steps = recorder_steps(world)
    service = Service(main, RecorderConfig(run_id=keys.run_id, out_path=str(out), end_timeout_s=TIMEOUT_S,
                                     command_line=("utsim", "run", "basic.xml"), announce_every=1),
                      ZenohOptions(connect=(world.endpoint,)))
    try:
        world.wait_alive("recorder/recorder")
        world.put(keys.state, frame(0).encode(), 0)
        step, sim = next_step(steps)
        assert (step.tick, step.final, sim, step.messages_written) == (0, False, 0, 1)

        world.put(keys.step("agents", "h1"), agent_step(0).encode(), 0)
        world.put(keys.step("medium", "medium"), medium_step(0).encode(), 0)
        world.put(keys.events, b"\xff\xff", STEP_NS)                             # garbage: refused
        world.put(f"{keys.prefix}/somebody/else", b"x", STEP_NS)                 # no UTSim type: not recorded
        world.put(keys.events, events(1).SerializeToString(), STEP_NS)
        answered = ("agents/h1", "medium/medium", "recorder/recorder")
        unsealed, stale = frame(1, answered).encode(), RunSeal.new()              # refused: not of this run
        world.session.put(keys.state, unsealed, attachment=sim_time_attachment(STEP_NS))
        world.session.put(keys.state, unsealed, attachment=stale.attachment(keys.state, STEP_NS, unsealed))
        again = agent_step(0).encode()                                           # refused: sent again
        world.session.put(keys.step("agents", "h1"), again, attachment=world.seal.attachment(
            keys.step("agents", "h1"), 0, again))
        world.put(keys.state, frame(1, answered).encode(), STEP_NS)
        step, sim = next_step(steps)
        assert (step.tick, sim, step.messages_written) == (1, STEP_NS, 5)

        # RunEnd comes before the tick-1 answers it lists: the recorder waits for them.
        world.put(keys.end, RunEnd(tick=1, sim_time_ns=STEP_NS, reason="until",
                                   answered=answered).SerializeToString(), STEP_NS)
        world.put(keys.step("agents", "h1"), agent_step(1).encode(), STEP_NS)
        world.put(keys.step("medium", "medium"), medium_step(1).encode(), STEP_NS)
        step, sim = next_step(steps)
        assert (step.tick, step.final, step.messages_written, sim) == (1, True, 8, STEP_NS)
        assert service.exit_code() == 0
    finally:
        service.close()

    everything = list(iter_messages(out, log_time_order=False))
    refused = [m for topic, _, m in everything if topic == keys.refused("recorder")]
    got = [m for m in everything if m[0].startswith(keys.prefix + "/") and m[0] != keys.refused("recorder")]
    visual = {topic: type(m).DESCRIPTOR.full_name for topic, _, m in everything if topic.startswith("/foxglove/")}
    assert visual == {"/foxglove/scene/static": "foxglove.SceneUpdate", "/foxglove/map/objects": "foxglove.GeoJSON",
                      "/foxglove/scene/uavs": "foxglove.SceneUpdate", "/foxglove/uavs/drone_1/fix": "foxglove.LocationFix",
                      "/foxglove/uavs/drone_2/fix": "foxglove.LocationFix",
                      "/foxglove/uavs/drone_3/fix": "foxglove.LocationFix"}
    assert [(topic.removeprefix(keys.prefix + "/"), t) for topic, t, _ in got] == [
        ("world/state", 0), ("agents/h1/step", 0), ("medium/medium/step", 0), ("world/events", STEP_NS),
        ("world/state", STEP_NS), ("agents/h1/step", STEP_NS), ("medium/medium/step", STEP_NS),
        ("world/end", STEP_NS)]
    assert isinstance(got[1][2], AgentStep) and got[1][2].transmissions[0].text == "hello"
    assert isinstance(got[4][2], StateFrame) and got[4][2].answered == answered
    assert got[-1][2].reason == "until"  # type: ignore[union-attr]

    meta = read_metadata(out)["utsim"]
    assert (meta["run_id"], meta["seed"], meta["scenario"]) == (keys.run_id, "1", "basic.xml")
    assert meta["command_line"] == "utsim run basic.xml"
    assert {"utsim_version", "python_version", "zenoh_version", "mcap_version"} <= set(meta)
    (scenario,) = read_attachments(out)
    assert (scenario.name, scenario.media_type, scenario.data) == ("basic.xml", "application/xml",
                                                                   SCENARIO.read_bytes())
    with open(out, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert all(channel.schema_id for channel in reader.get_summary().channels.values())  # type: ignore[union-attr]
        assert len(list(reader.iter_decoded_messages())) == len(everything)
    stats = read_metadata(out)["utsim.recorder"]
    assert (stats["messages_written"], stats["refused"], stats["unknown_key_samples"]) == ("8", "4", "1")
    assert int(stats["visual_messages"]) == len(everything) - 8 - 4
    assert [(r.key.removeprefix(keys.prefix + "/"), r.reason.split(":")[0]) for r in refused] == [
        ("world/events", "cannot decode utsim.v1.EventBatch"),
        ("world/state", "not sealed for the run (8 attachment bytes, a seal is 24)"),
        ("world/state", "its seal does not check out"), ("agents/h1/step", "sent again")]
    assert refused[1].payload == unsealed and refused[1].attachment == sim_time_attachment(STEP_NS)


def test_recorder_service_finishes_the_file_when_stopped(world: FakeWorld, tmp_path: Path) -> None:
    out = tmp_path / "stopped.mcap"
    steps = recorder_steps(world)
    service = Service(main, RecorderConfig(run_id=world.keys.run_id, out_path=str(out)),
                      ZenohOptions(connect=(world.endpoint,)))
    try:
        world.wait_alive("recorder/recorder")
        world.put(world.keys.state, frame(0).encode(), 0)
        assert next_step(steps)[0].tick == 0
        service.stop.set()
        assert service.exit_code() == 130
    finally:
        service.close()
    with open(out, "rb") as stream:
        assert is_complete(stream)
    assert [m.tick for _, _, m in iter_messages(out, topics=[world.keys.state])] == [0]  # type: ignore[union-attr]


RECORDER_PROCESS = """
import logging, sys
from recorder.service import RecorderConfig, main
from utsim.zconfig import ZenohOptions
logging.basicConfig(level=logging.INFO)
sys.exit(main(RecorderConfig(run_id=sys.argv[1], out_path=sys.argv[2]), ZenohOptions(connect=(sys.argv[3],))))
"""


def test_recorder_process_finishes_the_file_on_sigterm(world: FakeWorld, tmp_path: Path) -> None:
    out = tmp_path / "terminated.mcap"
    steps = recorder_steps(world)
    proc = subprocess.Popen([sys.executable, "-c", RECORDER_PROCESS, world.keys.run_id, str(out), world.endpoint],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        world.wait_alive("recorder/recorder")
        world.put(world.keys.state, frame(0).encode(), 0)
        assert next_step(steps)[0].tick == 0
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(TIMEOUT_S) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        assert proc.stdout is not None
        proc.stdout.close()
    with open(out, "rb") as stream:
        assert is_complete(stream)
    assert [m.tick for _, _, m in iter_messages(out, topics=[world.keys.state])] == [0]  # type: ignore[union-attr]


def test_a_recorder_that_no_world_admits_says_so_in_one_line_exits_2_and_makes_no_file(tmp_path: Path) -> None:
    run_id = rid("recorder-no-world")
    out = tmp_path / "run.mcap"
    result = utsim(["recorder", "--run-id", run_id, "--out", str(out), "--join-timeout", "1",
                    "--listen", loopback_endpoint(free_port())], timeout_s=60)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"utsim recorder: no world answered on utsim/{run_id}/world/join/recorder/recorder within 1 s"]
    assert not out.exists()


def test_a_recorder_continues_only_its_own_run_into_the_next_part(tmp_path: Path) -> None:
    """Same run id and fingerprint: the next part. The same run id reused by another run, or no recording: refused."""
    this_run, other_run = RunSeal.new(), RunSeal.new()
    first = tmp_path / "run.mcap"
    recording = McapRecording.create(first)
    recording.add_metadata("utsim", {"run_id": "demo", "run_fingerprint": this_run.fingerprint})
    recording.finish()
    assert out_path(tmp_path / "new.mcap", "demo", this_run.fingerprint) == tmp_path / "new.mcap"
    assert out_path(first, "demo", this_run.fingerprint) == tmp_path / "run.part2.mcap"
    (tmp_path / "run.part2.mcap").write_bytes(first.read_bytes())
    assert out_path(first, "demo", this_run.fingerprint) == tmp_path / "run.part3.mcap"
    with pytest.raises(UtsimError, match=r"holds another run \(run id demo\)"):
        out_path(first, "demo", other_run.fingerprint)  # `--run-id demo` again: another run all the same
    with pytest.raises(UtsimError, match="holds another run"):
        out_path(first, "other", this_run.fingerprint)
    (tmp_path / "notes.txt").write_text("not a recording")
    with pytest.raises(UtsimError, match="holds no recording of a run"):
        out_path(tmp_path / "notes.txt", "demo", this_run.fingerprint)
