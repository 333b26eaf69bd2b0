"""The numpy codec writes real protobuf: the generated classes read it, and it reads theirs."""

import numpy as np
import pytest

from utsim import wire
from utsim.errors import WireError
from utsim.messages import AgentStep, DeliveryBatch, MediumStep, StateFrame, Transmissions, UavMessage, Vec3
from utsim.proto import utsim_pb2 as pb


def frame(n: int) -> StateFrame:
    rng = np.random.default_rng(n)
    return StateFrame(tick=7, sim_time_ns=140_000_000, step_ns=20_000_000, lockstep=True,
                      answered=("agents/a", "medium/medium"), ids=np.arange(1, n + 1, dtype=np.uint32),
                      position=rng.normal(size=(n, 3)).astype(np.float32) * 1000,
                      velocity=rng.normal(size=(n, 3)).astype(np.float32),
                      status=rng.integers(0, 64, n).astype(np.uint32),
                      battery=rng.random(n).astype(np.float32))


@pytest.mark.parametrize("n", [0, 1, 3, 200, 10_000])
def test_state_frame_is_valid_protobuf(n: int) -> None:
    original = frame(n)
    parsed = pb.StateFrame()
    parsed.ParseFromString(original.encode())
    assert parsed.tick == 7 and parsed.sim_time_ns == 140_000_000 and parsed.lockstep
    assert list(parsed.answered) == ["agents/a", "medium/medium"]
    assert list(parsed.ids) == list(range(1, n + 1))
    np.testing.assert_array_equal(np.array(parsed.position, np.float32).reshape(n, 3), original.position)
    np.testing.assert_array_equal(np.array(parsed.status, np.uint32), original.status)


@pytest.mark.parametrize("n", [0, 5, 1000])
def test_state_frame_round_trip_and_reads_generated(n: int) -> None:
    original = frame(n)
    back = StateFrame.decode(original.encode())
    np.testing.assert_array_equal(back.position, original.position)
    np.testing.assert_array_equal(back.ids, original.ids)
    np.testing.assert_array_equal(back.battery, original.battery)
    generated = pb.StateFrame(tick=3, ids=original.ids.tolist(), position=original.position.ravel().tolist(),
                              velocity=original.velocity.ravel().tolist(), status=original.status.tolist(),
                              battery=original.battery.tolist())
    again = StateFrame.decode(generated.SerializeToString())
    assert again.tick == 3
    np.testing.assert_array_equal(again.position, original.position)
    np.testing.assert_array_equal(again.status, original.status)


def test_agent_step_with_transmissions() -> None:
    msg = UavMessage(msg_id=(3 << 32) | 1, kind=pb.MESSAGE_PERIODIC, sender=3, position=Vec3(x=1, y=2, z=3),
                     speed_mps=5.0)
    step = AgentStep(tick=9, host="h", ids=np.array([1, 3], np.uint32),
                     velocity=np.array([[0, 0, 14.7], [1, 2, 3]], np.float32), flags=np.array([1, 17], np.uint32),
                     battery=np.array([0.5, 1.0], np.float32), transmissions=[msg])
    parsed = pb.AgentStep()
    parsed.ParseFromString(step.encode())
    assert parsed.host == "h" and list(parsed.sent.msg_id) == [msg.msg_id] and list(parsed.sent.position) == [1, 2, 3]
    back = AgentStep.decode(step.encode())
    assert back.transmissions == [msg] and back.flags.tolist() == [1, 17]
    np.testing.assert_array_equal(back.velocity, step.velocity)


def test_transmissions_are_columns_that_the_generated_class_reads_message_by_message() -> None:
    msgs = [UavMessage(msg_id=(2 << 32) | 7, kind=pb.MESSAGE_STATUS, sender=2, tick=4, sim_time_ns=80_000_000,
                       position=Vec3(x=1.5, y=-2, z=30), direction=Vec3(x=0, y=1, z=0), speed_mps=5, priority=3,
                       battery=0.75, text="altitude"),
            UavMessage(msg_id=(9 << 32) | 1, kind=pb.MESSAGE_ACK, sender=9, receiver=2, request_id=(2 << 32) | 5,
                       accepted=True),
            UavMessage(msg_id=(2 << 32) | 8, kind=pb.MESSAGE_REQUEST, sender=2, receiver=9, attempt=2,
                       text="setAltitude 40")]
    columns = Transmissions.of(msgs)
    assert columns.sender.tolist() == [2, 9, 2] and columns.position.shape == (3, 3) and len(columns) == 3
    parsed = pb.Transmissions()
    parsed.ParseFromString(columns.encode())
    assert list(parsed.text) == ["altitude", "setAltitude 40"] and list(parsed.text_of) == [0, 2]
    assert list(parsed.accepted) == [False, True, False] and list(parsed.attempt) == [0, 0, 2]
    assert Transmissions.decode(columns.encode()) == msgs
    assert list(columns.take(np.array([2, 0]))) == [msgs[2], msgs[0]]


def test_steps_and_batches_of_older_recordings_still_read() -> None:
    """Before field 9 (AgentStep) and field 6 (DeliveryBatch), messages travelled as UavMessage records."""
    msg = UavMessage(msg_id=(4 << 32) | 1, kind=pb.MESSAGE_PERIODIC, sender=4, text="old")
    old_step = pb.AgentStep(tick=3, host="h", ids=[4], force=[0, 0, 1], flags=[1], battery=[1.0], transmissions=[msg])
    assert AgentStep.decode(old_step.SerializeToString()).transmissions == [msg]
    old_batch = pb.DeliveryBatch(tick=3, host="h", receivers=[5], message_index=[0], messages=[msg])
    assert DeliveryBatch.decode(old_batch.SerializeToString()).messages == [msg]


@pytest.mark.parametrize("garbage", [
    pb.Transmissions(msg_id=[1, 2], sender=[1]),                       # a column shorter than the messages
    pb.Transmissions(msg_id=[1], position=[0, 0]),                      # a vector column of the wrong size
    pb.Transmissions(msg_id=[1], battery=[float("nan")]),               # not a number
    pb.Transmissions(msg_id=[1, 2], text=["a"], text_of=[5]),           # a text for a message that is not there
    pb.Transmissions(msg_id=[1, 2], text=["a", "b"], text_of=[1, 1]),   # two texts for one message
    pb.Transmissions(msg_id=[1], text=["a", "b"], text_of=[0]),         # more texts than indexes
])
def test_malformed_transmissions_raise_wire_error(garbage: pb.Transmissions) -> None:
    with pytest.raises(WireError):
        Transmissions.decode(garbage.SerializeToString())


def test_medium_step_and_delivery_batch_round_trip() -> None:
    step = MediumStep(4, "medium", np.array([1 << 40, 5], np.uint64), np.array([1, 5], np.uint32),
                      np.array([256, 2], np.uint32), np.array([1, 3], np.uint32), np.array([2, 0], np.uint32),
                      np.array([0, 9], np.uint32), np.array([3, 3], np.uint64))
    back = MediumStep.decode(step.encode())
    assert back.msg_ids.tolist() == [1 << 40, 5] and back.senders.tolist() == [256, 2]
    parsed = pb.MediumStep()
    parsed.ParseFromString(step.encode())
    assert list(parsed.msg_ids) == [1 << 40, 5]
    batch = DeliveryBatch(5, "h", np.array([2, 3], np.uint32), np.array([0, 0], np.uint32),
                          [UavMessage(msg_id=1, sender=1)])
    assert DeliveryBatch.decode(batch.encode()).receivers.tolist() == [2, 3]


@pytest.mark.parametrize("values", [[0], [1, 127, 128, 300, 2**32 - 1, 2**63 + 5]])
def test_varints(values: list[int]) -> None:
    data = wire.packed_uint(1, np.array(values, np.uint64))
    (field, _, value), = list(wire.fields(data))
    assert field == 1 and wire.as_uints(value).tolist() == values


@pytest.mark.parametrize("garbage", [b"\xff", b"\x0a\x05ab", b"\x3a\x03abc", b"\x07", bytes(range(256))])
def test_garbage_raises_wire_error(garbage: bytes) -> None:
    with pytest.raises(WireError):
        StateFrame.decode(garbage)


def test_nan_positions_are_refused() -> None:
    bad = frame(2)
    bad.position[0, 0] = np.nan
    with pytest.raises(WireError, match="NaN"):
        StateFrame.decode(bad.encode())


def test_unknown_fields_are_skipped() -> None:
    data = frame(2).encode() + wire.uint_field(99, 5) + wire.bytes_field(98, b"future")
    assert StateFrame.decode(data).ids.tolist() == [1, 2]


def test_medium_step_outcome_breakdown_round_trips_and_old_steps_read_as_zero() -> None:
    full = MediumStep(4, "m", np.array([7], np.uint64), np.array([1], np.uint32), np.array([2], np.uint32),
                      np.array([1], np.uint32), np.array([3], np.uint32), np.array([5], np.uint32),
                      np.array([3], np.uint64), np.array([2], np.uint32), np.array([1], np.uint32))
    back = MediumStep.decode(full.encode())
    assert back.faded.tolist() == [2] and back.congested.tolist() == [1]
    old = full.encode().split(wire.packed_uint(10, full.faded))[0]  # what a reader before fields 10-11 wrote
    assert MediumStep.decode(old).faded.tolist() == [0]


@pytest.mark.parametrize("decoder", [AgentStep.decode, DeliveryBatch.decode])
def test_a_message_field_sent_as_a_huge_varint_is_refused(decoder: object) -> None:
    field = 7 if decoder == AgentStep.decode else 5
    with pytest.raises(WireError, match="length-delimited"):
        decoder(wire.uint_field(field, 2**62))  # type: ignore[operator]


def test_varints_beyond_64_bits_are_wire_errors() -> None:
    with pytest.raises(WireError, match="64 bits"):
        AgentStep.decode(b"\x18" + b"\xff" * 9 + b"\x03")  # field 3 (ids), one unpacked varint of 65 bits


def test_a_step_whose_messages_field_is_not_a_message_raises_wire_error() -> None:
    with pytest.raises(WireError):
        AgentStep.decode(wire.uint_field(1, 3) + wire.uint_field(9, 5))
    with pytest.raises(WireError):
        DeliveryBatch.decode(wire.uint_field(6, 5))


def test_a_large_array_encodes_the_same_when_repeated_and_anew_when_changed() -> None:
    ids = np.arange(1, 5001, dtype=np.uint32)
    first = wire.packed_uint(6, ids)
    assert wire.packed_uint(6, ids) == first
    ids[7] = 70_000  # the same array object, other content
    (_, _, value), = list(wire.fields(wire.packed_uint(6, ids)))
    assert wire.as_uints(value).tolist() == ids.tolist()


def test_a_large_array_decodes_alike_when_repeated_and_a_change_to_one_copy_stays_there() -> None:
    ids = np.arange(1, 5001, dtype=np.uint32)
    (_, _, value), = list(wire.fields(wire.packed_uint(6, ids)))
    first = wire.as_uints(value)
    first[0] = 99
    assert wire.as_uints(value).tolist() == ids.tolist()
    with pytest.raises(WireError):
        wire.as_uints(value[:-1])  # truncated: refused, not remembered


def test_messages_whose_columns_are_all_zero_still_count() -> None:
    """The count of messages is the length of msg_id, which is written even when every id is 0."""
    assert len(Transmissions.decode(Transmissions.columns(3).encode())) == 3
    step = AgentStep(tick=1, host="h", ids=np.array([1], np.uint32), velocity=np.zeros((1, 3), np.float32),
                     flags=np.ones(1, np.uint32), battery=np.ones(1, np.float32),
                     transmissions=[UavMessage(kind=pb.MESSAGE_PERIODIC, sender=1)] * 2)
    assert AgentStep.decode(step.encode()).transmissions.kind.tolist() == [pb.MESSAGE_PERIODIC] * 2

