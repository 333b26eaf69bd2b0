"""Typed records for every UTSim wire message, each with one encode and one decode.

Struct-of-arrays messages (StateFrame, AgentStep, MediumStep, DeliveryBatch) are
dataclasses holding numpy arrays and use the numpy codec in :mod:`utsim.wire`;
small control messages are the generated protobuf classes themselves. Both produce
the protobuf wire format of ``proto/utsim.proto``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from google.protobuf.message import DecodeError, Message

from utsim import wire
from utsim.errors import WireError
from utsim.proto import utsim_pb2 as pb

# Small control messages: the generated classes are the typed records.
UavMessage = pb.UavMessage
Vec3 = pb.Vec3
Event = pb.Event
EventBatch = pb.EventBatch
RecorderStep = pb.RecorderStep
RunEnd = pb.RunEnd
JoinRequest = pb.JoinRequest
JoinReply = pb.JoinReply
ReplayControl = pb.ReplayControl

MessageKind = pb.MessageKind
EventKind = pb.EventKind
LinkOutcome = pb.LinkOutcome

POWERED = pb.STATUS_POWERED
AIRBORNE = pb.STATUS_AIRBORNE
COLLIDED = pb.STATUS_COLLIDED
LOST = pb.STATUS_LOST
PLAN_DONE = pb.STATUS_PLAN_DONE
EMERGENCY = pb.STATUS_EMERGENCY
AGENT_FLAGS = POWERED | PLAN_DONE | EMERGENCY
"""The status bits an agent host owns and reports in AgentStep.flags."""

KIND_NAMES = {
    pb.MESSAGE_PERIODIC: "periodic",
    pb.MESSAGE_STATUS: "status",
    pb.MESSAGE_REQUEST: "request",
    pb.MESSAGE_ACK: "ack",
    pb.MESSAGE_EMERGENCY: "emergency",
    pb.MESSAGE_ADVISORY: "advisory",
}


def parse(message_type: type[Message], data: bytes) -> Message:
    """Decode a small control message, raising WireError on garbage."""
    msg = message_type()
    try:
        msg.ParseFromString(data)
    except (DecodeError, ValueError) as exc:
        raise WireError(f"cannot decode {message_type.DESCRIPTOR.full_name}: {exc}") from exc
    return msg


def _vectors(values: np.ndarray, n: int, what: str) -> np.ndarray:
    if values.size != 3 * n:
        raise WireError(f"{what} has {values.size} values for {n} UAVs, expected {3 * n}")
    return values.reshape(n, 3)


def _column(values: np.ndarray, n: int, what: str, dtype: type) -> np.ndarray:
    if values.size == 0 and n:
        return np.zeros(n, dtype=dtype)
    if values.size != n:
        raise WireError(f"{what} has {values.size} values for {n} UAVs")
    return values.astype(dtype, copy=False)


def _finite(values: np.ndarray, what: str) -> np.ndarray:
    if values.size and not np.isfinite(values).all():
        raise WireError(f"{what} holds NaN or infinite values")
    return values


@dataclass
class StateFrame:
    """The world after `tick` physics steps: one row per UAV."""

    tick: int
    sim_time_ns: int
    step_ns: int
    lockstep: bool
    answered: tuple[str, ...]
    ids: np.ndarray          # (N,) uint32
    position: np.ndarray     # (N, 3) float32 metres, world frame
    velocity: np.ndarray     # (N, 3) float32 metres per second
    status: np.ndarray       # (N,) uint32 StatusBit flags
    battery: np.ndarray      # (N,) float32 state of charge 0..1

    def encode(self) -> bytes:
        return b"".join((
            wire.uint_field(1, self.tick),
            wire.uint_field(2, self.sim_time_ns),
            wire.uint_field(3, self.step_ns),
            wire.uint_field(4, int(self.lockstep)),
            wire.repeated_strings(5, self.answered),
            wire.packed_uint(6, self.ids),
            wire.packed_float(7, self.position),
            wire.packed_float(8, self.velocity),
            wire.packed_uint(9, self.status),
            wire.packed_float(10, self.battery),
        ))

    @classmethod
    def decode(cls, data: bytes) -> StateFrame:
        tick = sim = step = 0
        lockstep = False
        answered: list[str] = []
        ids = status = np.zeros(0, np.uint64)
        pos = vel = battery = np.zeros(0, np.float32)
        for num, _, value in wire.fields(data):
            match num:
                case 1: tick = wire.as_int(value)
                case 2: sim = wire.as_int(value)
                case 3: step = wire.as_int(value)
                case 4: lockstep = bool(wire.as_int(value))
                case 5: answered.append(wire.as_str(value))
                case 6: ids = wire.as_uints(value)
                case 7: pos = wire.as_floats(value)
                case 8: vel = wire.as_floats(value)
                case 9: status = wire.as_uints(value)
                case 10: battery = wire.as_floats(value)
        n = ids.size
        return cls(tick, sim, step, lockstep, tuple(answered), ids.astype(np.uint32),
                   _finite(_vectors(pos, n, "position"), "position"),
                   _finite(_vectors(vel, n, "velocity") if vel.size else np.zeros((n, 3), np.float32), "velocity"),
                   _column(status, n, "status", np.uint32), _column(battery, n, "battery", np.float32))


@dataclass
class AgentStep:
    """An agent host's answer to one tick."""

    tick: int
    host: str
    ids: np.ndarray          # (N,) uint32
    force: np.ndarray        # (N, 3) float32 newtons, world frame
    flags: np.ndarray        # (N,) uint32, bits of AGENT_FLAGS
    battery: np.ndarray      # (N,) float32
    transmissions: list[pb.UavMessage] = field(default_factory=list)
    sites: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    """(S,) uint32 ids of the radio sites (ground stations, satellites) the host runs."""

    def encode(self) -> bytes:
        return b"".join((
            wire.uint_field(1, self.tick),
            wire.string_field(2, self.host),
            wire.packed_uint(3, self.ids),
            wire.packed_float(4, self.force),
            wire.packed_uint(5, self.flags),
            wire.packed_float(6, self.battery),
            wire.repeated_messages(7, (m.SerializeToString() for m in self.transmissions)),
            wire.packed_uint(8, self.sites),
        ))

    @classmethod
    def decode(cls, data: bytes, transmissions: bool = True) -> AgentStep:
        """`transmissions=False` skips parsing the messages (the world needs only the commands)."""
        tick = 0
        host = ""
        ids = flags = np.zeros(0, np.uint64)
        force = battery = np.zeros(0, np.float32)
        tx: list[pb.UavMessage] = []
        sites = np.zeros(0, np.uint64)
        for num, _, value in wire.fields(data):
            match num:
                case 1: tick = wire.as_int(value)
                case 2: host = wire.as_str(value)
                case 3: ids = wire.as_uints(value)
                case 4: force = wire.as_floats(value)
                case 5: flags = wire.as_uints(value)
                case 6: battery = wire.as_floats(value)
                case 7:
                    if transmissions:
                        tx.append(parse(pb.UavMessage, wire.as_bytes(value)))
                case 8: sites = wire.as_uints(value)
        n = ids.size
        return cls(tick, host, ids.astype(np.uint32),
                   _finite(_vectors(force, n, "force") if force.size else np.zeros((n, 3), np.float32), "force"),
                   _column(flags, n, "flags", np.uint32),
                   _finite(_column(battery, n, "battery", np.float32), "battery"), tx, sites.astype(np.uint32))


@dataclass
class MediumStep:
    """The medium's answer to one tick: the outcome of every message it handled."""

    tick: int
    name: str
    msg_ids: np.ndarray      # (M,) uint64
    kinds: np.ndarray        # (M,) uint32 MessageKind
    senders: np.ndarray      # (M,) uint32
    priorities: np.ndarray   # (M,) uint32
    delivered: np.ndarray    # (M,) uint32 receivers reached
    dropped: np.ndarray      # (M,) uint32 receivers missed, for any reason
    sent_ticks: np.ndarray   # (M,) uint64
    faded: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    """(M,) uint32: of `dropped`, receivers in range that fading lost (zeros when absent)."""
    congested: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    """(M,) uint32: of `dropped`, receivers with no capacity left in the slot."""
    missed_message: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    """(K,) uint32 index into msg_ids: one entry per receiver in range that the message missed."""
    missed_receiver: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    """(K,) uint32 UAV id of that receiver."""
    missed_outcome: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    """(K,) uint32 LinkOutcome (faded, congested)."""

    @classmethod
    def empty(cls, tick: int, name: str) -> MediumStep:
        z32 = np.zeros(0, np.uint32)
        z64 = np.zeros(0, np.uint64)
        return cls(tick, name, z64, z32, z32, z32, z32, z32, z64, z32, z32, z32, z32, z32)

    def encode(self) -> bytes:
        return b"".join((
            wire.uint_field(1, self.tick),
            wire.string_field(2, self.name),
            wire.packed_uint(3, self.msg_ids),
            wire.packed_uint(4, self.kinds),
            wire.packed_uint(5, self.senders),
            wire.packed_uint(6, self.priorities),
            wire.packed_uint(7, self.delivered),
            wire.packed_uint(8, self.dropped),
            wire.packed_uint(9, self.sent_ticks),
            wire.packed_uint(10, self.faded),
            wire.packed_uint(11, self.congested),
            wire.packed_uint(12, self.missed_message),
            wire.packed_uint(13, self.missed_receiver),
            wire.packed_uint(14, self.missed_outcome),
        ))

    @classmethod
    def decode(cls, data: bytes) -> MediumStep:
        tick = 0
        name = ""
        cols: dict[int, np.ndarray] = {}
        for num, _, value in wire.fields(data):
            if num == 1:
                tick = wire.as_int(value)
            elif num == 2:
                name = wire.as_str(value)
            elif 3 <= num <= 14:
                cols[num] = wire.as_uints(value)
        m = cols.get(3, np.zeros(0, np.uint64)).size

        def col(num: int, dtype: type) -> np.ndarray:
            return _column(cols.get(num, np.zeros(0, np.uint64)), m, f"MediumStep field {num}", dtype)

        k = cols.get(12, np.zeros(0, np.uint64)).size

        def missed(num: int) -> np.ndarray:
            return _column(cols.get(num, np.zeros(0, np.uint64)), k, f"MediumStep field {num}", np.uint32)

        if k and int(cols[12].max()) >= m:
            raise WireError(f"MediumStep names message {int(cols[12].max())} of {m}")
        return cls(tick, name, col(3, np.uint64), col(4, np.uint32), col(5, np.uint32), col(6, np.uint32),
                   col(7, np.uint32), col(8, np.uint32), col(9, np.uint64), col(10, np.uint32), col(11, np.uint32),
                   missed(12), missed(13), missed(14))


@dataclass
class DeliveryBatch:
    """Messages delivered to the UAVs of one agent host in one medium tick."""

    tick: int
    host: str
    receivers: np.ndarray       # (D,) uint32 receiving UAV ids
    message_index: np.ndarray   # (D,) uint32 index into messages
    messages: list[pb.UavMessage] = field(default_factory=list)

    def encode(self) -> bytes:
        return b"".join((
            wire.uint_field(1, self.tick),
            wire.string_field(2, self.host),
            wire.packed_uint(3, self.receivers),
            wire.packed_uint(4, self.message_index),
            wire.repeated_messages(5, (m.SerializeToString() for m in self.messages)),
        ))

    @classmethod
    def decode(cls, data: bytes) -> DeliveryBatch:
        tick = 0
        host = ""
        receivers = index = np.zeros(0, np.uint64)
        messages: list[pb.UavMessage] = []
        for num, _, value in wire.fields(data):
            match num:
                case 1: tick = wire.as_int(value)
                case 2: host = wire.as_str(value)
                case 3: receivers = wire.as_uints(value)
                case 4: index = wire.as_uints(value)
                case 5: messages.append(parse(pb.UavMessage, wire.as_bytes(value)))
        if receivers.size != index.size:
            raise WireError(f"DeliveryBatch has {receivers.size} receivers but {index.size} message indexes")
        if index.size and int(index.max()) >= len(messages):
            raise WireError(f"DeliveryBatch indexes message {int(index.max())} of {len(messages)}")
        return cls(tick, host, receivers.astype(np.uint32), index.astype(np.uint32), messages)


def vec3(values: np.ndarray) -> pb.Vec3:
    return pb.Vec3(x=float(values[0]), y=float(values[1]), z=float(values[2]))
