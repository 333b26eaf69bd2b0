"""Typed records for every UTSim wire message, each with one encode and one decode.

Struct-of-arrays messages (StateFrame, AgentStep, MediumStep, DeliveryBatch) are
dataclasses holding numpy arrays and use the numpy codec in :mod:`utsim.wire`;
small control messages are the generated protobuf classes themselves. Both produce
the protobuf wire format of ``proto/utsim.proto``.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, TypeVar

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
UspaceStep = pb.UspaceStep
OperationalIntent = pb.OperationalIntent

MessageKind = pb.MessageKind
EventKind = pb.EventKind
LinkOutcome = pb.LinkOutcome

POWERED = pb.STATUS_POWERED
AIRBORNE = pb.STATUS_AIRBORNE
COLLIDED = pb.STATUS_COLLIDED
LOST = pb.STATUS_LOST
PLAN_DONE = pb.STATUS_PLAN_DONE
EMERGENCY = pb.STATUS_EMERGENCY
MOTORS = pb.STATUS_MOTORS
ATTENDED = pb.STATUS_ATTENDED
AWAITING = pb.STATUS_AWAITING
AGENT_FLAGS = POWERED | PLAN_DONE | EMERGENCY | MOTORS | ATTENDED | AWAITING
"""The status bits an agent host owns and reports in AgentStep.flags."""

UAV_COUNTS = ("active", "airborne", "on_ground", "powered", "collided", "lost")
"""How a fleet is counted, with one meaning wherever a count is shown (summary, logs, report, view):

active      still in the run: neither collided nor lost (the paper's active UAVs: it removes collided ones)
airborne    active and in the air
on_ground   active and on the ground (not taken off yet, or landed)
powered     active and switched on (a landed UAV may be off)
collided    collided with a UAV, an object or the ground
lost        flown by an agent host the world lost
"""


def uav_counts(status: np.ndarray) -> dict[str, int]:
    """The UAV_COUNTS of a frame's status words."""
    status = np.asarray(status, np.uint32)
    active = (status & (COLLIDED | LOST)) == 0
    airborne = active & ((status & AIRBORNE) != 0)
    return {"active": int(active.sum()), "airborne": int(airborne.sum()), "on_ground": int((active & ~airborne).sum()),
            "powered": int((active & ((status & POWERED) != 0)).sum()),
            "collided": int(((status & COLLIDED) != 0).sum()), "lost": int(((status & LOST) != 0).sum())}


KIND_NAMES: dict[int, str] = {
    pb.MESSAGE_PERIODIC: "periodic",
    pb.MESSAGE_STATUS: "status",
    pb.MESSAGE_REQUEST: "request",
    pb.MESSAGE_ACK: "ack",
    pb.MESSAGE_EMERGENCY: "emergency",
    pb.MESSAGE_ADVISORY: "advisory",
    pb.MESSAGE_REMOTE_ID: "remote_id",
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


C = TypeVar("C", bound="Columns")


class Columns:
    """Row operations for a dataclass of equal-length arrays, row k of every field being item k."""

    __dataclass_fields__: ClassVar[dict[str, Any]]

    def take(self: C, index: np.ndarray) -> C:
        """The rows at `index` (int positions or a bool mask), in that order."""
        return type(self)(**{name: getattr(self, name)[index] for name in self.__dataclass_fields__})

    @classmethod
    def concatenate(cls: type[C], parts: Sequence[C]) -> C:
        return cls(**{name: np.concatenate([getattr(p, name) for p in parts]) for name in cls.__dataclass_fields__})

    def put(self: C, index: np.ndarray, other: C) -> None:
        """Overwrite rows `index` with `other`'s rows, in order."""
        for name in self.__dataclass_fields__:
            getattr(self, name)[index] = getattr(other, name)

    def insert(self: C, index: np.ndarray, other: C) -> C:
        """New columns with `other`'s rows inserted before positions `index` (np.insert)."""
        return type(self)(**{name: np.insert(getattr(self, name), index, getattr(other, name), axis=0)
                             for name in self.__dataclass_fields__})


_U64, _U32, _F32 = np.uint64, np.uint32, np.float32
_TX_COLUMNS = {  # name: (field number, dtype, values per message)
    "msg_id": (1, _U64, 1), "kind": (2, _U32, 1), "sender": (3, _U32, 1), "receiver": (4, _U32, 1),
    "tick": (5, _U64, 1), "sim_time_ns": (6, _U64, 1), "position": (7, _F32, 3), "direction": (8, _F32, 3),
    "speed_mps": (9, _F32, 1), "priority": (10, _U32, 1), "battery": (11, _F32, 1),
    "request_id": (13, _U64, 1), "attempt": (14, _U32, 1), "accepted": (15, _U32, 1), "operator": (17, _F32, 3),
}
_VECTORS = ("position", "direction", "operator")
"""The columns of three values per message (Vec3 in a UavMessage record)."""
_TX_TEXT, _TX_TEXT_OF = 12, 16


@dataclass(eq=False)
class Transmissions(Columns):
    """Messages as columns, row k of every column being message k: UavMessage in struct-of-arrays form.

    This is what AgentStep and DeliveryBatch carry, so a tick's messages are built, routed
    and read with numpy, not one protobuf record each. Iterating (or indexing by an int)
    gives UavMessage records, for the few places that handle messages one by one.
    """

    msg_id: np.ndarray       # (K,) uint64 sender << 32 | sequence
    kind: np.ndarray         # (K,) uint32 MessageKind
    sender: np.ndarray       # (K,) uint32
    receiver: np.ndarray     # (K,) uint32, 0: broadcast
    tick: np.ndarray         # (K,) uint64 tick sent in
    sim_time_ns: np.ndarray  # (K,) uint64
    position: np.ndarray     # (K, 3) float32 metres, the sender's, world frame
    direction: np.ndarray    # (K, 3) float32 unit vector, zero when hovering
    speed_mps: np.ndarray    # (K,) float32
    priority: np.ndarray     # (K,) uint32
    battery: np.ndarray      # (K,) float32 charge 0..1
    request_id: np.ndarray   # (K,) uint64 (requests and acks)
    attempt: np.ndarray      # (K,) uint32 (requests)
    accepted: np.ndarray     # (K,) uint32 0/1 (acks)
    operator: np.ndarray     # (K, 3) float32 metres, world frame (Remote ID: where its operator is)
    text: np.ndarray         # (K,) object: str, "" for none

    @classmethod
    def empty(cls) -> Transmissions:
        return cls(**_NO_MESSAGES)

    @classmethod
    def columns(cls, k: int, **given: np.ndarray) -> Transmissions:
        """K messages from the `given` columns; the others are zero (text: empty)."""
        cols = {}
        for name, (_, dtype, width) in _TX_COLUMNS.items():
            value = given.pop(name, None)
            shape = (k, 3) if width == 3 else (k,)
            cols[name] = np.zeros(shape, dtype) if value is None else np.asarray(value, dtype).reshape(shape)
        text = given.pop("text", None)
        if given:
            raise TypeError(f"Transmissions has no column {sorted(given)[0]!r}")
        cols["text"] = np.full(k, "", dtype=object) if text is None else np.asarray(text, dtype=object).reshape(k)
        return cls(**cols)

    @classmethod
    def of(cls, msgs: Iterable[pb.UavMessage]) -> Transmissions:
        """Columns of UavMessage records, in their order."""
        msgs = list(msgs)
        cols: dict[str, object] = {name: [getattr(m, name) for m in msgs] for name in _TX_COLUMNS
                                   if name not in _VECTORS}
        for name in _VECTORS:
            cols[name] = [(getattr(m, name).x, getattr(m, name).y, getattr(m, name).z) for m in msgs]
        cols["text"] = [m.text for m in msgs]
        return cls.columns(len(msgs), **cols)  # type: ignore[arg-type]

    @classmethod
    def concatenate(cls, parts: Sequence[Transmissions]) -> Transmissions:
        parts = [p for p in parts if len(p)]
        if len(parts) <= 1:
            return parts[0] if parts else cls.empty()
        return super().concatenate(parts)

    def __len__(self) -> int:
        return int(self.msg_id.size)

    def __getitem__(self, k: int) -> pb.UavMessage:
        p, d, o = self.position[k], self.direction[k], self.operator[k]
        return pb.UavMessage(msg_id=int(self.msg_id[k]), kind=int(self.kind[k]), sender=int(self.sender[k]),  # type: ignore[arg-type]
                             receiver=int(self.receiver[k]), tick=int(self.tick[k]),
                             sim_time_ns=int(self.sim_time_ns[k]),
                             position=pb.Vec3(x=float(p[0]), y=float(p[1]), z=float(p[2])) if p.any() else None,
                             direction=pb.Vec3(x=float(d[0]), y=float(d[1]), z=float(d[2])) if d.any() else None,
                             speed_mps=float(self.speed_mps[k]), priority=int(self.priority[k]),
                             battery=float(self.battery[k]), text=str(self.text[k]),
                             request_id=int(self.request_id[k]), attempt=int(self.attempt[k]),
                             accepted=bool(self.accepted[k]),
                             operator=pb.Vec3(x=float(o[0]), y=float(o[1]), z=float(o[2])) if o.any() else None)

    def __iter__(self) -> Iterator[pb.UavMessage]:
        return (self[k] for k in range(len(self)))

    def __eq__(self, other: object) -> bool:
        """Equal to columns, or to a list of UavMessage records, holding the same messages in the same order."""
        if isinstance(other, list | tuple):
            other = Transmissions.of(other)
        if not isinstance(other, Transmissions):
            return NotImplemented
        return len(self) == len(other) and all(np.array_equal(getattr(self, name), getattr(other, name))
                                               for name in self.__dataclass_fields__)

    def encode(self) -> bytes:
        """The Transmissions protobuf message; all-zero columns but msg_id are left out (they read back as zeros)."""
        out = []
        for name, (num, _, _width) in _TX_COLUMNS.items():
            col = getattr(self, name)
            if not col.any() and (name != "msg_id" or not col.size):  # msg_id always: it counts the messages
                continue
            out.append(wire.packed_float(num, col) if col.dtype == _F32 else wire.packed_uint(num, col))
        if len(self):
            has_text = np.flatnonzero(self.text != "")
            if has_text.size:
                out.append(wire.repeated_strings(_TX_TEXT, self.text[has_text].tolist()))
                out.append(wire.packed_uint(_TX_TEXT_OF, has_text))
        return b"".join(out)

    @classmethod
    def decode(cls, data: bytes | memoryview) -> Transmissions:
        numbers = {num: (name, dtype) for name, (num, dtype, _) in _TX_COLUMNS.items()}
        raw: dict[str, np.ndarray] = {}
        texts: list[str] = []
        text_of = np.zeros(0, np.uint64)
        for num, _, value in wire.fields(data):
            if num in numbers:
                name, dtype = numbers[num]
                raw[name] = wire.as_floats(value) if dtype == _F32 else wire.as_uints(value)
            elif num == _TX_TEXT:
                texts.append(wire.as_str(value))
            elif num == _TX_TEXT_OF:
                text_of = wire.as_uints(value)
        k = raw["msg_id"].size if "msg_id" in raw else 0
        cols: dict[str, np.ndarray] = {}
        for name, (_, dtype, width) in _TX_COLUMNS.items():
            column = raw.get(name)
            if column is None:
                continue
            if column.size != width * k:
                raise WireError(f"Transmissions column {name} has {column.size} values for {k} messages")
            if dtype == _F32:
                _finite(column, f"Transmissions column {name}")
            elif dtype == _U32 and column.size and int(column.max()) > 0xFFFFFFFF:
                raise WireError(f"Transmissions column {name} holds a value beyond 32 bits")
            cols[name] = column
        if len(texts) != text_of.size:
            raise WireError(f"Transmissions has {len(texts)} texts for {text_of.size} text indexes")
        if text_of.size and (int(text_of.max()) >= k or (np.diff(text_of.astype(np.int64)) <= 0).any()):
            raise WireError("Transmissions text indexes are not ascending message indexes")
        text = None
        if texts:
            text = np.full(k, "", dtype=object)
            text[text_of.astype(np.int64)] = texts
        return cls.columns(k, text=text, **cols)  # type: ignore[arg-type]


_NO_MESSAGES = {name: np.zeros((0, 3) if width == 3 else 0, dtype) for name, (_, dtype, width) in _TX_COLUMNS.items()}
_NO_MESSAGES["text"] = np.zeros(0, dtype=object)
"""Zero-length columns, shared by every empty Transmissions (nothing can be written into them)."""


def _with_records(records: list[pb.UavMessage], columns: Transmissions) -> Transmissions:
    """A step's or batch's messages: records of an older recording (if any), then the columns."""
    return Transmissions.concatenate([Transmissions.of(records), columns]) if records else columns


def _transmissions(value: object) -> Transmissions:
    """A field given as UavMessage records (a list) or as columns, as columns."""
    return value if isinstance(value, Transmissions) else Transmissions.of(value)  # type: ignore[arg-type]


@dataclass
class StateFrame:
    """The world at control tick `tick` (sim time tick * step_ns): one row per UAV."""

    tick: int
    sim_time_ns: int
    step_ns: int
    """The control period: sim time between two frames, ns."""
    lockstep: bool
    answered: tuple[str, ...]
    ids: np.ndarray          # (N,) uint32
    position: np.ndarray     # (N, 3) float32 metres, world frame
    velocity: np.ndarray     # (N, 3) float32 metres per second
    status: np.ndarray       # (N,) uint32 StatusBit flags
    battery: np.ndarray      # (N,) float32 state of charge 0..1
    yaw: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    """(N,) float32 radians, heading counterclockwise from east (zeros when absent)."""
    thrust: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    """(N, 3) float32 newtons, world frame: the mean thrust over the period that ended (zeros when absent)."""
    physics_step_ns: int = 0
    """The world's physics step, ns (0: equal to step_ns, as in recordings made before it)."""

    def __post_init__(self) -> None:
        n = len(self.ids)  # left out: zeros (a column of another length stays, and its decode is refused)
        if len(self.yaw) == 0:
            self.yaw = np.zeros(n, np.float32)
        if len(self.thrust) == 0:
            self.thrust = np.zeros((n, 3), np.float32)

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
            wire.packed_float(11, self.yaw),
            wire.packed_float(12, self.thrust),
            wire.uint_field(13, self.physics_step_ns),
        ))

    @classmethod
    def decode(cls, data: bytes) -> StateFrame:
        tick = sim = step = physics = 0
        lockstep = False
        answered: list[str] = []
        ids = status = np.zeros(0, np.uint64)
        pos = vel = battery = yaw = thrust = np.zeros(0, np.float32)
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
                case 11: yaw = wire.as_floats(value)
                case 12: thrust = wire.as_floats(value)
                case 13: physics = wire.as_int(value)
        n = ids.size
        if physics and (physics > step or step % physics):
            raise WireError(f"StateFrame step {step} ns is not a whole number of physics steps of {physics} ns")
        return cls(tick, sim, step, lockstep, tuple(answered), ids.astype(np.uint32),
                   _finite(_vectors(pos, n, "position"), "position"),
                   _finite(_vectors(vel, n, "velocity") if vel.size else np.zeros((n, 3), np.float32), "velocity"),
                   _column(status, n, "status", np.uint32), _column(battery, n, "battery", np.float32),
                   _finite(_column(yaw, n, "yaw", np.float32), "yaw"),
                   _finite(_vectors(thrust, n, "thrust") if thrust.size else np.zeros((n, 3), np.float32), "thrust"),
                   physics)


def frame_rows(frame_ids: np.ndarray, ids: np.ndarray, missing: int = -1) -> np.ndarray:
    """(K,) int64 row of each of `ids` among `frame_ids` (a frame's ids, in any order), `missing` where absent."""
    ids = np.asarray(ids, np.int64)
    frame_ids = np.asarray(frame_ids, np.int64)
    if frame_ids.size == 0:
        return np.full(ids.size, missing, np.int64)
    order = np.argsort(frame_ids, kind="stable")
    sorted_ids = frame_ids[order]
    at = np.minimum(np.searchsorted(sorted_ids, ids), sorted_ids.size - 1)
    return np.where(sorted_ids[at] == ids, order[at], missing).astype(np.int64)


@dataclass
class AgentStep:
    """An agent host's answer to one tick: the setpoints of the world's inner loop, and transmissions."""

    tick: int
    host: str
    ids: np.ndarray          # (N,) uint32
    velocity: np.ndarray     # (N, 3) float32 m/s, world frame: the velocity setpoint
    flags: np.ndarray        # (N,) uint32, bits of AGENT_FLAGS (MOTORS: the inner loop flies the setpoint)
    battery: np.ndarray      # (N,) float32
    transmissions: Transmissions = field(default_factory=Transmissions.empty)
    """What the host's UAVs and sites transmit this tick (UavMessage records are accepted and made columns)."""
    sites: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    """(S,) uint32 ids of the radio sites (ground stations, satellites) the host runs."""
    yaw: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    """(N,) float32 radians: the heading setpoint, counterclockwise from east (zeros when absent)."""
    intents: list[pb.OperationalIntent] = field(default_factory=list)
    """Flights asking the U-space service for authorisation (or ending) this tick, in UAV order."""

    def __post_init__(self) -> None:
        self.transmissions = _transmissions(self.transmissions)
        if len(self.yaw) == 0:  # left out: zeros
            self.yaw = np.zeros(len(self.ids), np.float32)

    def encode(self) -> bytes:
        return b"".join((
            wire.uint_field(1, self.tick),
            wire.string_field(2, self.host),
            wire.packed_uint(3, self.ids),
            wire.packed_uint(5, self.flags),
            wire.packed_float(6, self.battery),
            wire.packed_uint(8, self.sites),
            wire.bytes_field(9, self.transmissions.encode()),
            wire.packed_float(10, self.velocity),
            wire.packed_float(11, self.yaw),
            *(wire.bytes_field(12, intent.SerializeToString()) for intent in self.intents),
        ))

    @classmethod
    def decode(cls, data: bytes, transmissions: bool = True) -> AgentStep:
        """`transmissions=False` skips parsing the messages (the world needs only the commands)."""
        tick = 0
        host = ""
        ids = flags = np.zeros(0, np.uint64)
        velocity = battery = yaw = np.zeros(0, np.float32)
        records: list[pb.UavMessage] = []  # field 7, as recordings made before field 9 hold them
        columns = Transmissions.empty()
        sites = np.zeros(0, np.uint64)
        intents: list[pb.OperationalIntent] = []
        for num, _, value in wire.fields(data):
            match num:
                case 1: tick = wire.as_int(value)
                case 2: host = wire.as_str(value)
                case 3: ids = wire.as_uints(value)
                case 5: flags = wire.as_uints(value)
                case 6: battery = wire.as_floats(value)
                case 7:
                    if transmissions:
                        records.append(parse(pb.UavMessage, wire.as_bytes(value)))
                case 8: sites = wire.as_uints(value)
                case 9:
                    if transmissions:
                        columns = Transmissions.decode(wire.as_view(value))
                case 10: velocity = wire.as_floats(value)
                case 11: yaw = wire.as_floats(value)
                case 12:
                    if transmissions:
                        intents.append(parse(pb.OperationalIntent, wire.as_bytes(value)))
        n = ids.size
        return cls(tick, host, ids.astype(np.uint32),
                   _finite(_vectors(velocity, n, "velocity") if velocity.size else np.zeros((n, 3), np.float32),
                           "velocity"),
                   _column(flags, n, "flags", np.uint32),
                   _finite(_column(battery, n, "battery", np.float32), "battery"),
                   _with_records(records, columns), sites.astype(np.uint32),
                   _finite(_column(yaw, n, "yaw", np.float32), "yaw"), intents)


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
    messages: Transmissions = field(default_factory=Transmissions.empty)
    """The messages delivered, each once (UavMessage records are accepted and made columns)."""

    def __post_init__(self) -> None:
        self.messages = _transmissions(self.messages)

    def encode(self) -> bytes:
        return b"".join((
            wire.uint_field(1, self.tick),
            wire.string_field(2, self.host),
            wire.packed_uint(3, self.receivers),
            wire.packed_uint(4, self.message_index),
            wire.bytes_field(6, self.messages.encode()),
        ))

    @classmethod
    def decode(cls, data: bytes) -> DeliveryBatch:
        tick = 0
        host = ""
        receivers = index = np.zeros(0, np.uint64)
        records: list[pb.UavMessage] = []  # field 5, as recordings made before field 6 hold them
        columns = Transmissions.empty()
        for num, _, value in wire.fields(data):
            match num:
                case 1: tick = wire.as_int(value)
                case 2: host = wire.as_str(value)
                case 3: receivers = wire.as_uints(value)
                case 4: index = wire.as_uints(value)
                case 5: records.append(parse(pb.UavMessage, wire.as_bytes(value)))
                case 6: columns = Transmissions.decode(wire.as_view(value))
        messages = _with_records(records, columns)
        if receivers.size != index.size:
            raise WireError(f"DeliveryBatch has {receivers.size} receivers but {index.size} message indexes")
        if index.size and int(index.max()) >= len(messages):
            raise WireError(f"DeliveryBatch indexes message {int(index.max())} of {len(messages)}")
        return cls(tick, host, receivers.astype(np.uint32), index.astype(np.uint32), messages)


def vec3(values: np.ndarray) -> pb.Vec3:
    return pb.Vec3(x=float(values[0]), y=float(values[1]), z=float(values[2]))
