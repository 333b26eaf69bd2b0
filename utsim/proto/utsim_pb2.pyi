from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class StatusBit(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    STATUS_NONE: _ClassVar[StatusBit]
    STATUS_POWERED: _ClassVar[StatusBit]
    STATUS_AIRBORNE: _ClassVar[StatusBit]
    STATUS_COLLIDED: _ClassVar[StatusBit]
    STATUS_LOST: _ClassVar[StatusBit]
    STATUS_PLAN_DONE: _ClassVar[StatusBit]
    STATUS_EMERGENCY: _ClassVar[StatusBit]
    STATUS_MOTORS: _ClassVar[StatusBit]
    STATUS_ATTENDED: _ClassVar[StatusBit]
    STATUS_AWAITING: _ClassVar[StatusBit]

class MessageKind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    MESSAGE_UNKNOWN: _ClassVar[MessageKind]
    MESSAGE_PERIODIC: _ClassVar[MessageKind]
    MESSAGE_STATUS: _ClassVar[MessageKind]
    MESSAGE_REQUEST: _ClassVar[MessageKind]
    MESSAGE_ACK: _ClassVar[MessageKind]
    MESSAGE_EMERGENCY: _ClassVar[MessageKind]
    MESSAGE_ADVISORY: _ClassVar[MessageKind]
    MESSAGE_REMOTE_ID: _ClassVar[MessageKind]

class LinkOutcome(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    LINK_UNKNOWN: _ClassVar[LinkOutcome]
    LINK_FADED: _ClassVar[LinkOutcome]
    LINK_CONGESTED: _ClassVar[LinkOutcome]

class EventKind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    EVENT_UNKNOWN: _ClassVar[EventKind]
    EVENT_PARTICIPANT_JOINED: _ClassVar[EventKind]
    EVENT_PARTICIPANT_LOST: _ClassVar[EventKind]
    EVENT_COLLIDED: _ClassVar[EventKind]
    EVENT_LANDED: _ClassVar[EventKind]
    EVENT_TOOK_OFF: _ClassVar[EventKind]
    EVENT_POWERED_ON: _ClassVar[EventKind]
    EVENT_POWERED_OFF: _ClassVar[EventKind]
    EVENT_PLAN_DONE: _ClassVar[EventKind]
    EVENT_DETECTED: _ClassVar[EventKind]
    EVENT_OUT_OF_RANGE: _ClassVar[EventKind]
    EVENT_RUN_STARTED: _ClassVar[EventKind]
    EVENT_COMMAND: _ClassVar[EventKind]
    EVENT_REQUEST: _ClassVar[EventKind]
    EVENT_EMERGENCY: _ClassVar[EventKind]
    EVENT_AVOIDANCE: _ClassVar[EventKind]
    EVENT_LOS_START: _ClassVar[EventKind]
    EVENT_LOS_END: _ClassVar[EventKind]
    EVENT_NMAC_START: _ClassVar[EventKind]
    EVENT_NMAC_END: _ClassVar[EventKind]
    EVENT_CONFLICT_START: _ClassVar[EventKind]
    EVENT_CONFLICT_END: _ClassVar[EventKind]
    EVENT_MIN_SEPARATION: _ClassVar[EventKind]
    EVENT_ZONE_ENTERED: _ClassVar[EventKind]
    EVENT_ZONE_LEFT: _ClassVar[EventKind]
    EVENT_AUTHORISED: _ClassVar[EventKind]
    EVENT_REJECTED: _ClassVar[EventKind]
    EVENT_NONCONFORMING: _ClassVar[EventKind]
    EVENT_CONFORMING: _ClassVar[EventKind]
    EVENT_CONSTRAINT_ON: _ClassVar[EventKind]
    EVENT_CONSTRAINT_OFF: _ClassVar[EventKind]
STATUS_NONE: StatusBit
STATUS_POWERED: StatusBit
STATUS_AIRBORNE: StatusBit
STATUS_COLLIDED: StatusBit
STATUS_LOST: StatusBit
STATUS_PLAN_DONE: StatusBit
STATUS_EMERGENCY: StatusBit
STATUS_MOTORS: StatusBit
STATUS_ATTENDED: StatusBit
STATUS_AWAITING: StatusBit
MESSAGE_UNKNOWN: MessageKind
MESSAGE_PERIODIC: MessageKind
MESSAGE_STATUS: MessageKind
MESSAGE_REQUEST: MessageKind
MESSAGE_ACK: MessageKind
MESSAGE_EMERGENCY: MessageKind
MESSAGE_ADVISORY: MessageKind
MESSAGE_REMOTE_ID: MessageKind
LINK_UNKNOWN: LinkOutcome
LINK_FADED: LinkOutcome
LINK_CONGESTED: LinkOutcome
EVENT_UNKNOWN: EventKind
EVENT_PARTICIPANT_JOINED: EventKind
EVENT_PARTICIPANT_LOST: EventKind
EVENT_COLLIDED: EventKind
EVENT_LANDED: EventKind
EVENT_TOOK_OFF: EventKind
EVENT_POWERED_ON: EventKind
EVENT_POWERED_OFF: EventKind
EVENT_PLAN_DONE: EventKind
EVENT_DETECTED: EventKind
EVENT_OUT_OF_RANGE: EventKind
EVENT_RUN_STARTED: EventKind
EVENT_COMMAND: EventKind
EVENT_REQUEST: EventKind
EVENT_EMERGENCY: EventKind
EVENT_AVOIDANCE: EventKind
EVENT_LOS_START: EventKind
EVENT_LOS_END: EventKind
EVENT_NMAC_START: EventKind
EVENT_NMAC_END: EventKind
EVENT_CONFLICT_START: EventKind
EVENT_CONFLICT_END: EventKind
EVENT_MIN_SEPARATION: EventKind
EVENT_ZONE_ENTERED: EventKind
EVENT_ZONE_LEFT: EventKind
EVENT_AUTHORISED: EventKind
EVENT_REJECTED: EventKind
EVENT_NONCONFORMING: EventKind
EVENT_CONFORMING: EventKind
EVENT_CONSTRAINT_ON: EventKind
EVENT_CONSTRAINT_OFF: EventKind

class Vec3(_message.Message):
    __slots__ = ("x", "y", "z")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    Z_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    z: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ..., z: _Optional[float] = ...) -> None: ...

class StateFrame(_message.Message):
    __slots__ = ("tick", "sim_time_ns", "step_ns", "lockstep", "answered", "ids", "position", "velocity", "status", "battery", "yaw", "thrust", "physics_step_ns")
    TICK_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    STEP_NS_FIELD_NUMBER: _ClassVar[int]
    LOCKSTEP_FIELD_NUMBER: _ClassVar[int]
    ANSWERED_FIELD_NUMBER: _ClassVar[int]
    IDS_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    BATTERY_FIELD_NUMBER: _ClassVar[int]
    YAW_FIELD_NUMBER: _ClassVar[int]
    THRUST_FIELD_NUMBER: _ClassVar[int]
    PHYSICS_STEP_NS_FIELD_NUMBER: _ClassVar[int]
    tick: int
    sim_time_ns: int
    step_ns: int
    lockstep: bool
    answered: _containers.RepeatedScalarFieldContainer[str]
    ids: _containers.RepeatedScalarFieldContainer[int]
    position: _containers.RepeatedScalarFieldContainer[float]
    velocity: _containers.RepeatedScalarFieldContainer[float]
    status: _containers.RepeatedScalarFieldContainer[int]
    battery: _containers.RepeatedScalarFieldContainer[float]
    yaw: _containers.RepeatedScalarFieldContainer[float]
    thrust: _containers.RepeatedScalarFieldContainer[float]
    physics_step_ns: int
    def __init__(self, tick: _Optional[int] = ..., sim_time_ns: _Optional[int] = ..., step_ns: _Optional[int] = ..., lockstep: _Optional[bool] = ..., answered: _Optional[_Iterable[str]] = ..., ids: _Optional[_Iterable[int]] = ..., position: _Optional[_Iterable[float]] = ..., velocity: _Optional[_Iterable[float]] = ..., status: _Optional[_Iterable[int]] = ..., battery: _Optional[_Iterable[float]] = ..., yaw: _Optional[_Iterable[float]] = ..., thrust: _Optional[_Iterable[float]] = ..., physics_step_ns: _Optional[int] = ...) -> None: ...

class AgentStep(_message.Message):
    __slots__ = ("tick", "host", "ids", "force", "flags", "battery", "transmissions", "sites", "sent", "velocity", "yaw", "intents")
    TICK_FIELD_NUMBER: _ClassVar[int]
    HOST_FIELD_NUMBER: _ClassVar[int]
    IDS_FIELD_NUMBER: _ClassVar[int]
    FORCE_FIELD_NUMBER: _ClassVar[int]
    FLAGS_FIELD_NUMBER: _ClassVar[int]
    BATTERY_FIELD_NUMBER: _ClassVar[int]
    TRANSMISSIONS_FIELD_NUMBER: _ClassVar[int]
    SITES_FIELD_NUMBER: _ClassVar[int]
    SENT_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    YAW_FIELD_NUMBER: _ClassVar[int]
    INTENTS_FIELD_NUMBER: _ClassVar[int]
    tick: int
    host: str
    ids: _containers.RepeatedScalarFieldContainer[int]
    force: _containers.RepeatedScalarFieldContainer[float]
    flags: _containers.RepeatedScalarFieldContainer[int]
    battery: _containers.RepeatedScalarFieldContainer[float]
    transmissions: _containers.RepeatedCompositeFieldContainer[UavMessage]
    sites: _containers.RepeatedScalarFieldContainer[int]
    sent: Transmissions
    velocity: _containers.RepeatedScalarFieldContainer[float]
    yaw: _containers.RepeatedScalarFieldContainer[float]
    intents: _containers.RepeatedCompositeFieldContainer[OperationalIntent]
    def __init__(self, tick: _Optional[int] = ..., host: _Optional[str] = ..., ids: _Optional[_Iterable[int]] = ..., force: _Optional[_Iterable[float]] = ..., flags: _Optional[_Iterable[int]] = ..., battery: _Optional[_Iterable[float]] = ..., transmissions: _Optional[_Iterable[_Union[UavMessage, _Mapping]]] = ..., sites: _Optional[_Iterable[int]] = ..., sent: _Optional[_Union[Transmissions, _Mapping]] = ..., velocity: _Optional[_Iterable[float]] = ..., yaw: _Optional[_Iterable[float]] = ..., intents: _Optional[_Iterable[_Union[OperationalIntent, _Mapping]]] = ...) -> None: ...

class OperationalIntent(_message.Message):
    __slots__ = ("uav", "points", "times_s", "start_s", "latest_start_s", "priority", "ended")
    UAV_FIELD_NUMBER: _ClassVar[int]
    POINTS_FIELD_NUMBER: _ClassVar[int]
    TIMES_S_FIELD_NUMBER: _ClassVar[int]
    START_S_FIELD_NUMBER: _ClassVar[int]
    LATEST_START_S_FIELD_NUMBER: _ClassVar[int]
    PRIORITY_FIELD_NUMBER: _ClassVar[int]
    ENDED_FIELD_NUMBER: _ClassVar[int]
    uav: int
    points: _containers.RepeatedScalarFieldContainer[float]
    times_s: _containers.RepeatedScalarFieldContainer[float]
    start_s: float
    latest_start_s: float
    priority: int
    ended: bool
    def __init__(self, uav: _Optional[int] = ..., points: _Optional[_Iterable[float]] = ..., times_s: _Optional[_Iterable[float]] = ..., start_s: _Optional[float] = ..., latest_start_s: _Optional[float] = ..., priority: _Optional[int] = ..., ended: _Optional[bool] = ...) -> None: ...

class UspaceStep(_message.Message):
    __slots__ = ("tick", "name", "decisions", "constraints")
    TICK_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    DECISIONS_FIELD_NUMBER: _ClassVar[int]
    CONSTRAINTS_FIELD_NUMBER: _ClassVar[int]
    tick: int
    name: str
    decisions: _containers.RepeatedCompositeFieldContainer[Authorisation]
    constraints: _containers.RepeatedCompositeFieldContainer[Constraint]
    def __init__(self, tick: _Optional[int] = ..., name: _Optional[str] = ..., decisions: _Optional[_Iterable[_Union[Authorisation, _Mapping]]] = ..., constraints: _Optional[_Iterable[_Union[Constraint, _Mapping]]] = ...) -> None: ...

class Authorisation(_message.Message):
    __slots__ = ("uav", "approved", "start_s", "delay_s", "why")
    UAV_FIELD_NUMBER: _ClassVar[int]
    APPROVED_FIELD_NUMBER: _ClassVar[int]
    START_S_FIELD_NUMBER: _ClassVar[int]
    DELAY_S_FIELD_NUMBER: _ClassVar[int]
    WHY_FIELD_NUMBER: _ClassVar[int]
    uav: int
    approved: bool
    start_s: float
    delay_s: float
    why: str
    def __init__(self, uav: _Optional[int] = ..., approved: _Optional[bool] = ..., start_s: _Optional[float] = ..., delay_s: _Optional[float] = ..., why: _Optional[str] = ...) -> None: ...

class Constraint(_message.Message):
    __slots__ = ("name", "kind", "floor_m", "ceiling_m", "polygon", "centre_x", "centre_y", "radius_m")
    NAME_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    FLOOR_M_FIELD_NUMBER: _ClassVar[int]
    CEILING_M_FIELD_NUMBER: _ClassVar[int]
    POLYGON_FIELD_NUMBER: _ClassVar[int]
    CENTRE_X_FIELD_NUMBER: _ClassVar[int]
    CENTRE_Y_FIELD_NUMBER: _ClassVar[int]
    RADIUS_M_FIELD_NUMBER: _ClassVar[int]
    name: str
    kind: str
    floor_m: float
    ceiling_m: float
    polygon: _containers.RepeatedScalarFieldContainer[float]
    centre_x: float
    centre_y: float
    radius_m: float
    def __init__(self, name: _Optional[str] = ..., kind: _Optional[str] = ..., floor_m: _Optional[float] = ..., ceiling_m: _Optional[float] = ..., polygon: _Optional[_Iterable[float]] = ..., centre_x: _Optional[float] = ..., centre_y: _Optional[float] = ..., radius_m: _Optional[float] = ...) -> None: ...

class UavMessage(_message.Message):
    __slots__ = ("msg_id", "kind", "sender", "receiver", "tick", "sim_time_ns", "position", "direction", "speed_mps", "priority", "battery", "text", "request_id", "attempt", "accepted", "operator")
    MSG_ID_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    SENDER_FIELD_NUMBER: _ClassVar[int]
    RECEIVER_FIELD_NUMBER: _ClassVar[int]
    TICK_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    DIRECTION_FIELD_NUMBER: _ClassVar[int]
    SPEED_MPS_FIELD_NUMBER: _ClassVar[int]
    PRIORITY_FIELD_NUMBER: _ClassVar[int]
    BATTERY_FIELD_NUMBER: _ClassVar[int]
    TEXT_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    ATTEMPT_FIELD_NUMBER: _ClassVar[int]
    ACCEPTED_FIELD_NUMBER: _ClassVar[int]
    OPERATOR_FIELD_NUMBER: _ClassVar[int]
    msg_id: int
    kind: MessageKind
    sender: int
    receiver: int
    tick: int
    sim_time_ns: int
    position: Vec3
    direction: Vec3
    speed_mps: float
    priority: int
    battery: float
    text: str
    request_id: int
    attempt: int
    accepted: bool
    operator: Vec3
    def __init__(self, msg_id: _Optional[int] = ..., kind: _Optional[_Union[MessageKind, str]] = ..., sender: _Optional[int] = ..., receiver: _Optional[int] = ..., tick: _Optional[int] = ..., sim_time_ns: _Optional[int] = ..., position: _Optional[_Union[Vec3, _Mapping]] = ..., direction: _Optional[_Union[Vec3, _Mapping]] = ..., speed_mps: _Optional[float] = ..., priority: _Optional[int] = ..., battery: _Optional[float] = ..., text: _Optional[str] = ..., request_id: _Optional[int] = ..., attempt: _Optional[int] = ..., accepted: _Optional[bool] = ..., operator: _Optional[_Union[Vec3, _Mapping]] = ...) -> None: ...

class Transmissions(_message.Message):
    __slots__ = ("msg_id", "kind", "sender", "receiver", "tick", "sim_time_ns", "position", "direction", "speed_mps", "priority", "battery", "text", "request_id", "attempt", "accepted", "text_of", "operator")
    MSG_ID_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    SENDER_FIELD_NUMBER: _ClassVar[int]
    RECEIVER_FIELD_NUMBER: _ClassVar[int]
    TICK_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    DIRECTION_FIELD_NUMBER: _ClassVar[int]
    SPEED_MPS_FIELD_NUMBER: _ClassVar[int]
    PRIORITY_FIELD_NUMBER: _ClassVar[int]
    BATTERY_FIELD_NUMBER: _ClassVar[int]
    TEXT_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    ATTEMPT_FIELD_NUMBER: _ClassVar[int]
    ACCEPTED_FIELD_NUMBER: _ClassVar[int]
    TEXT_OF_FIELD_NUMBER: _ClassVar[int]
    OPERATOR_FIELD_NUMBER: _ClassVar[int]
    msg_id: _containers.RepeatedScalarFieldContainer[int]
    kind: _containers.RepeatedScalarFieldContainer[int]
    sender: _containers.RepeatedScalarFieldContainer[int]
    receiver: _containers.RepeatedScalarFieldContainer[int]
    tick: _containers.RepeatedScalarFieldContainer[int]
    sim_time_ns: _containers.RepeatedScalarFieldContainer[int]
    position: _containers.RepeatedScalarFieldContainer[float]
    direction: _containers.RepeatedScalarFieldContainer[float]
    speed_mps: _containers.RepeatedScalarFieldContainer[float]
    priority: _containers.RepeatedScalarFieldContainer[int]
    battery: _containers.RepeatedScalarFieldContainer[float]
    text: _containers.RepeatedScalarFieldContainer[str]
    request_id: _containers.RepeatedScalarFieldContainer[int]
    attempt: _containers.RepeatedScalarFieldContainer[int]
    accepted: _containers.RepeatedScalarFieldContainer[bool]
    text_of: _containers.RepeatedScalarFieldContainer[int]
    operator: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, msg_id: _Optional[_Iterable[int]] = ..., kind: _Optional[_Iterable[int]] = ..., sender: _Optional[_Iterable[int]] = ..., receiver: _Optional[_Iterable[int]] = ..., tick: _Optional[_Iterable[int]] = ..., sim_time_ns: _Optional[_Iterable[int]] = ..., position: _Optional[_Iterable[float]] = ..., direction: _Optional[_Iterable[float]] = ..., speed_mps: _Optional[_Iterable[float]] = ..., priority: _Optional[_Iterable[int]] = ..., battery: _Optional[_Iterable[float]] = ..., text: _Optional[_Iterable[str]] = ..., request_id: _Optional[_Iterable[int]] = ..., attempt: _Optional[_Iterable[int]] = ..., accepted: _Optional[_Iterable[bool]] = ..., text_of: _Optional[_Iterable[int]] = ..., operator: _Optional[_Iterable[float]] = ...) -> None: ...

class MediumStep(_message.Message):
    __slots__ = ("tick", "name", "msg_ids", "kinds", "senders", "priorities", "delivered", "dropped", "sent_ticks", "faded", "congested", "missed_message", "missed_receiver", "missed_outcome")
    TICK_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    MSG_IDS_FIELD_NUMBER: _ClassVar[int]
    KINDS_FIELD_NUMBER: _ClassVar[int]
    SENDERS_FIELD_NUMBER: _ClassVar[int]
    PRIORITIES_FIELD_NUMBER: _ClassVar[int]
    DELIVERED_FIELD_NUMBER: _ClassVar[int]
    DROPPED_FIELD_NUMBER: _ClassVar[int]
    SENT_TICKS_FIELD_NUMBER: _ClassVar[int]
    FADED_FIELD_NUMBER: _ClassVar[int]
    CONGESTED_FIELD_NUMBER: _ClassVar[int]
    MISSED_MESSAGE_FIELD_NUMBER: _ClassVar[int]
    MISSED_RECEIVER_FIELD_NUMBER: _ClassVar[int]
    MISSED_OUTCOME_FIELD_NUMBER: _ClassVar[int]
    tick: int
    name: str
    msg_ids: _containers.RepeatedScalarFieldContainer[int]
    kinds: _containers.RepeatedScalarFieldContainer[int]
    senders: _containers.RepeatedScalarFieldContainer[int]
    priorities: _containers.RepeatedScalarFieldContainer[int]
    delivered: _containers.RepeatedScalarFieldContainer[int]
    dropped: _containers.RepeatedScalarFieldContainer[int]
    sent_ticks: _containers.RepeatedScalarFieldContainer[int]
    faded: _containers.RepeatedScalarFieldContainer[int]
    congested: _containers.RepeatedScalarFieldContainer[int]
    missed_message: _containers.RepeatedScalarFieldContainer[int]
    missed_receiver: _containers.RepeatedScalarFieldContainer[int]
    missed_outcome: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, tick: _Optional[int] = ..., name: _Optional[str] = ..., msg_ids: _Optional[_Iterable[int]] = ..., kinds: _Optional[_Iterable[int]] = ..., senders: _Optional[_Iterable[int]] = ..., priorities: _Optional[_Iterable[int]] = ..., delivered: _Optional[_Iterable[int]] = ..., dropped: _Optional[_Iterable[int]] = ..., sent_ticks: _Optional[_Iterable[int]] = ..., faded: _Optional[_Iterable[int]] = ..., congested: _Optional[_Iterable[int]] = ..., missed_message: _Optional[_Iterable[int]] = ..., missed_receiver: _Optional[_Iterable[int]] = ..., missed_outcome: _Optional[_Iterable[int]] = ...) -> None: ...

class DeliveryBatch(_message.Message):
    __slots__ = ("tick", "host", "receivers", "message_index", "messages", "carried")
    TICK_FIELD_NUMBER: _ClassVar[int]
    HOST_FIELD_NUMBER: _ClassVar[int]
    RECEIVERS_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_INDEX_FIELD_NUMBER: _ClassVar[int]
    MESSAGES_FIELD_NUMBER: _ClassVar[int]
    CARRIED_FIELD_NUMBER: _ClassVar[int]
    tick: int
    host: str
    receivers: _containers.RepeatedScalarFieldContainer[int]
    message_index: _containers.RepeatedScalarFieldContainer[int]
    messages: _containers.RepeatedCompositeFieldContainer[UavMessage]
    carried: Transmissions
    def __init__(self, tick: _Optional[int] = ..., host: _Optional[str] = ..., receivers: _Optional[_Iterable[int]] = ..., message_index: _Optional[_Iterable[int]] = ..., messages: _Optional[_Iterable[_Union[UavMessage, _Mapping]]] = ..., carried: _Optional[_Union[Transmissions, _Mapping]] = ...) -> None: ...

class Event(_message.Message):
    __slots__ = ("kind", "uav", "uav_name", "other", "detail", "position", "sim_time_ns", "distance_m", "other_uav", "seconds")
    KIND_FIELD_NUMBER: _ClassVar[int]
    UAV_FIELD_NUMBER: _ClassVar[int]
    UAV_NAME_FIELD_NUMBER: _ClassVar[int]
    OTHER_FIELD_NUMBER: _ClassVar[int]
    DETAIL_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    OTHER_UAV_FIELD_NUMBER: _ClassVar[int]
    SECONDS_FIELD_NUMBER: _ClassVar[int]
    kind: EventKind
    uav: int
    uav_name: str
    other: str
    detail: str
    position: Vec3
    sim_time_ns: int
    distance_m: float
    other_uav: int
    seconds: float
    def __init__(self, kind: _Optional[_Union[EventKind, str]] = ..., uav: _Optional[int] = ..., uav_name: _Optional[str] = ..., other: _Optional[str] = ..., detail: _Optional[str] = ..., position: _Optional[_Union[Vec3, _Mapping]] = ..., sim_time_ns: _Optional[int] = ..., distance_m: _Optional[float] = ..., other_uav: _Optional[int] = ..., seconds: _Optional[float] = ...) -> None: ...

class PairEvents(_message.Message):
    __slots__ = ("kind", "uav", "other_uav", "sim_time_ns", "distance_m", "severity", "time_to_los_s", "open_at_end")
    KIND_FIELD_NUMBER: _ClassVar[int]
    UAV_FIELD_NUMBER: _ClassVar[int]
    OTHER_UAV_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    SEVERITY_FIELD_NUMBER: _ClassVar[int]
    TIME_TO_LOS_S_FIELD_NUMBER: _ClassVar[int]
    OPEN_AT_END_FIELD_NUMBER: _ClassVar[int]
    kind: _containers.RepeatedScalarFieldContainer[EventKind]
    uav: _containers.RepeatedScalarFieldContainer[int]
    other_uav: _containers.RepeatedScalarFieldContainer[int]
    sim_time_ns: _containers.RepeatedScalarFieldContainer[int]
    distance_m: _containers.RepeatedScalarFieldContainer[float]
    severity: _containers.RepeatedScalarFieldContainer[float]
    time_to_los_s: _containers.RepeatedScalarFieldContainer[float]
    open_at_end: _containers.RepeatedScalarFieldContainer[bool]
    def __init__(self, kind: _Optional[_Iterable[_Union[EventKind, str]]] = ..., uav: _Optional[_Iterable[int]] = ..., other_uav: _Optional[_Iterable[int]] = ..., sim_time_ns: _Optional[_Iterable[int]] = ..., distance_m: _Optional[_Iterable[float]] = ..., severity: _Optional[_Iterable[float]] = ..., time_to_los_s: _Optional[_Iterable[float]] = ..., open_at_end: _Optional[_Iterable[bool]] = ...) -> None: ...

class EventBatch(_message.Message):
    __slots__ = ("tick", "sim_time_ns", "events", "pairs")
    TICK_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    EVENTS_FIELD_NUMBER: _ClassVar[int]
    PAIRS_FIELD_NUMBER: _ClassVar[int]
    tick: int
    sim_time_ns: int
    events: _containers.RepeatedCompositeFieldContainer[Event]
    pairs: PairEvents
    def __init__(self, tick: _Optional[int] = ..., sim_time_ns: _Optional[int] = ..., events: _Optional[_Iterable[_Union[Event, _Mapping]]] = ..., pairs: _Optional[_Union[PairEvents, _Mapping]] = ...) -> None: ...

class RecorderStep(_message.Message):
    __slots__ = ("tick", "name", "final", "messages_written")
    TICK_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    FINAL_FIELD_NUMBER: _ClassVar[int]
    MESSAGES_WRITTEN_FIELD_NUMBER: _ClassVar[int]
    tick: int
    name: str
    final: bool
    messages_written: int
    def __init__(self, tick: _Optional[int] = ..., name: _Optional[str] = ..., final: _Optional[bool] = ..., messages_written: _Optional[int] = ...) -> None: ...

class RunEnd(_message.Message):
    __slots__ = ("tick", "sim_time_ns", "reason", "answered")
    TICK_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    ANSWERED_FIELD_NUMBER: _ClassVar[int]
    tick: int
    sim_time_ns: int
    reason: str
    answered: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, tick: _Optional[int] = ..., sim_time_ns: _Optional[int] = ..., reason: _Optional[str] = ..., answered: _Optional[_Iterable[str]] = ...) -> None: ...

class JoinRequest(_message.Message):
    __slots__ = ("role", "name", "share_index", "share_count")
    ROLE_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    SHARE_INDEX_FIELD_NUMBER: _ClassVar[int]
    SHARE_COUNT_FIELD_NUMBER: _ClassVar[int]
    role: str
    name: str
    share_index: int
    share_count: int
    def __init__(self, role: _Optional[str] = ..., name: _Optional[str] = ..., share_index: _Optional[int] = ..., share_count: _Optional[int] = ...) -> None: ...

class JoinReply(_message.Message):
    __slots__ = ("accepted", "error", "run_id", "scenario_name", "scenario_xml", "seed", "step_ns", "lockstep", "owned_ids", "scenario_dir", "owned_sites", "physics_step_ns", "run_key", "answer_timeout_ns")
    ACCEPTED_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    RUN_ID_FIELD_NUMBER: _ClassVar[int]
    SCENARIO_NAME_FIELD_NUMBER: _ClassVar[int]
    SCENARIO_XML_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    STEP_NS_FIELD_NUMBER: _ClassVar[int]
    LOCKSTEP_FIELD_NUMBER: _ClassVar[int]
    OWNED_IDS_FIELD_NUMBER: _ClassVar[int]
    SCENARIO_DIR_FIELD_NUMBER: _ClassVar[int]
    OWNED_SITES_FIELD_NUMBER: _ClassVar[int]
    PHYSICS_STEP_NS_FIELD_NUMBER: _ClassVar[int]
    RUN_KEY_FIELD_NUMBER: _ClassVar[int]
    ANSWER_TIMEOUT_NS_FIELD_NUMBER: _ClassVar[int]
    accepted: bool
    error: str
    run_id: str
    scenario_name: str
    scenario_xml: bytes
    seed: int
    step_ns: int
    lockstep: bool
    owned_ids: _containers.RepeatedScalarFieldContainer[int]
    scenario_dir: str
    owned_sites: _containers.RepeatedScalarFieldContainer[int]
    physics_step_ns: int
    run_key: bytes
    answer_timeout_ns: int
    def __init__(self, accepted: _Optional[bool] = ..., error: _Optional[str] = ..., run_id: _Optional[str] = ..., scenario_name: _Optional[str] = ..., scenario_xml: _Optional[bytes] = ..., seed: _Optional[int] = ..., step_ns: _Optional[int] = ..., lockstep: _Optional[bool] = ..., owned_ids: _Optional[_Iterable[int]] = ..., scenario_dir: _Optional[str] = ..., owned_sites: _Optional[_Iterable[int]] = ..., physics_step_ns: _Optional[int] = ..., run_key: _Optional[bytes] = ..., answer_timeout_ns: _Optional[int] = ...) -> None: ...

class RefusedSample(_message.Message):
    __slots__ = ("key", "reason", "payload", "attachment")
    KEY_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    PAYLOAD_FIELD_NUMBER: _ClassVar[int]
    ATTACHMENT_FIELD_NUMBER: _ClassVar[int]
    key: str
    reason: str
    payload: bytes
    attachment: bytes
    def __init__(self, key: _Optional[str] = ..., reason: _Optional[str] = ..., payload: _Optional[bytes] = ..., attachment: _Optional[bytes] = ...) -> None: ...

class ReplayControl(_message.Message):
    __slots__ = ("paused", "speed", "sim_time_ns")
    PAUSED_FIELD_NUMBER: _ClassVar[int]
    SPEED_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    paused: bool
    speed: float
    sim_time_ns: int
    def __init__(self, paused: _Optional[bool] = ..., speed: _Optional[float] = ..., sim_time_ns: _Optional[int] = ...) -> None: ...

class MavlinkFrames(_message.Message):
    __slots__ = ("sim_time_ns", "sysid", "frames")
    SIM_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    SYSID_FIELD_NUMBER: _ClassVar[int]
    FRAMES_FIELD_NUMBER: _ClassVar[int]
    sim_time_ns: int
    sysid: int
    frames: _containers.RepeatedScalarFieldContainer[bytes]
    def __init__(self, sim_time_ns: _Optional[int] = ..., sysid: _Optional[int] = ..., frames: _Optional[_Iterable[bytes]] = ...) -> None: ...
