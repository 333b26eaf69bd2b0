"""Every zenoh key expression of a run, and which message type each key carries.

All keys live under ``utsim/<run-id>/`` so several runs can share one zenoh network:

==============================================  =====================  =========
key                                             message                publisher
==============================================  =====================  =========
utsim/<run>/world/state                         StateFrame             world
utsim/<run>/world/events                        EventBatch             world
utsim/<run>/world/end                           RunEnd                 world
utsim/<run>/world/join/<role>/<name>            JoinRequest/JoinReply  world (queryable)
utsim/<run>/agents/<host>/step                  AgentStep              agent host
utsim/<run>/agents/<host>/events                EventBatch             agent host (commands)
utsim/<run>/medium/<name>/step                  MediumStep             medium
utsim/<run>/medium/<name>/deliver/<host>        DeliveryBatch          medium
utsim/<run>/uspace/<name>/step                  UspaceStep             U-space service
utsim/<run>/uspace/<name>/events                EventBatch             U-space service
utsim/<run>/uspace/<name>/remote_id             JSON (a query)         U-space service (queryable)
utsim/<run>/uspace/<name>/constrain             JSON (a query)         U-space service (queryable)
utsim/<run>/recorder/<name>/step                RecorderStep           recorder
utsim/<run>/recorder/<name>/refused             RefusedSample          recorder (in its file only)
utsim/<run>/alive/<role>/<name>                 liveliness token       every participant
utsim/<run>/mavlink/<sysid>/out                 MavlinkFrames          agent host (frames it sent)
utsim/<run>/mavlink/<sysid>/in                  MavlinkFrames          agent host (frames received)
utsim/<run>/replay/control                      ReplayControl          anyone steering a replay
utsim/<run>/replay/state                        ReplayControl          utsim replay
==============================================  =====================  =========
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from utsim.errors import UtsimError

ROOT = "utsim"
PROTO_PACKAGE = "utsim.v1"
ENCODING_PREFIX = "application/protobuf"

BEAT = "beat"
"""The last chunk of a beat key: `utsim/<run>/<role>/<name>/beat`."""
ROLES = ("agents", "medium", "recorder", "uspace")
MAVLINK_DIRECTIONS = ("out", "in")

_NAME = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


def check_name(what: str, name: str) -> str:
    """Run ids, host names and roles become key chunks: no '/', '*', '$', '?', '#'."""
    if not _NAME.match(name) or not name.strip("."):
        raise UtsimError(f"{what} {name!r} must be 1-64 characters of letters, digits, '_', '-', '.' "
                         "(not dots alone)")
    return name


@dataclass(frozen=True)
class Keys:
    """The key expressions of one run."""

    run_id: str

    def __post_init__(self) -> None:
        check_name("run id", self.run_id)

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{self.run_id}"

    @property
    def everything(self) -> str:
        return f"{self.prefix}/**"

    @property
    def state(self) -> str:
        return f"{self.prefix}/world/state"

    @property
    def events(self) -> str:
        return f"{self.prefix}/world/events"

    @property
    def end(self) -> str:
        return f"{self.prefix}/world/end"

    @property
    def join(self) -> str:
        """What the world answers: every participant asks on a key of its own (`join_as`)."""
        return f"{self.prefix}/world/join/**"

    def join_as(self, role: str, name: str) -> str:
        """Where `role/name` asks to join (an access-control list lets each service ask under its own name only)."""
        return f"{self.prefix}/world/join/{role}/{name}"

    def joining(self, key: str) -> str | None:
        """'role/name' of the participant a join query's key names, None when it names none."""
        parts = self.relative(key)
        return f"{parts[2]}/{parts[3]}" if len(parts) == 4 and parts[:2] == ["world", "join"] else None

    def step(self, role: str, name: str) -> str:
        return f"{self.prefix}/{role}/{name}/step"

    @property
    def any_step(self) -> str:
        return f"{self.prefix}/*/*/step"

    def agent_events(self, host: str) -> str:
        return f"{self.prefix}/agents/{host}/events"

    def agent_steps(self) -> str:
        return f"{self.prefix}/agents/*/step"

    def uspace_events(self, name: str) -> str:
        return f"{self.prefix}/uspace/{name}/events"

    def uspace_remote_id(self, name: str) -> str:
        """Where the U-space service answers network Remote ID queries (uspace.remote_id)."""
        return f"{self.prefix}/uspace/{name}/remote_id"

    def uspace_constrain(self, name: str) -> str:
        """Where the U-space service takes constraints pushed at run time (uspace.constraints.request)."""
        return f"{self.prefix}/uspace/{name}/constrain"

    def uspace_steps(self) -> str:
        return f"{self.prefix}/uspace/*/step"

    def deliveries(self, medium: str, host: str) -> str:
        return f"{self.prefix}/medium/{medium}/deliver/{host}"

    def deliveries_for(self, host: str) -> str:
        return f"{self.prefix}/medium/*/deliver/{host}"

    def alive(self, role: str, name: str) -> str:
        return f"{self.prefix}/alive/{role}/{name}"

    @property
    def any_alive(self) -> str:
        return f"{self.prefix}/alive/**"

    def beat(self, role: str, name: str) -> str:
        """Where a service's link says every second that it is up (utsim.participant.Beat); on its own keys."""
        return f"{self.prefix}/{role}/{name}/{BEAT}"

    def any_beat(self, role: str = "*") -> str:
        return f"{self.prefix}/{role}/*/{BEAT}"

    def beat_of(self, key: str) -> str | None:
        """'role/name' for a beat key, None for any other."""
        parts = key.removeprefix(self.prefix + "/").split("/")
        return f"{parts[0]}/{parts[1]}" if len(parts) == 3 and parts[2] == BEAT else None

    def mavlink(self, sysid: int, direction: str) -> str:
        """Raw MAVLink frames of vehicle `sysid`: direction "out" (vehicle to ground) or "in"."""
        if direction not in MAVLINK_DIRECTIONS:
            raise UtsimError(f"mavlink direction must be one of {MAVLINK_DIRECTIONS}, got {direction!r}")
        return f"{self.prefix}/mavlink/{int(sysid)}/{direction}"

    def any_mavlink(self, direction: str = "*") -> str:
        return f"{self.prefix}/mavlink/*/{direction}"

    @property
    def replay_control(self) -> str:
        return f"{self.prefix}/replay/control"

    @property
    def replay_state(self) -> str:
        return f"{self.prefix}/replay/state"

    def relative(self, key: str) -> list[str]:
        """The chunks of `key` after the run prefix; raises if `key` is not of this run."""
        head = self.prefix + "/"
        if not key.startswith(head):
            raise UtsimError(f"key {key!r} is not under {head}")
        return key[len(head) :].split("/")

    def refused(self, recorder: str) -> str:
        """Where a recorder writes the samples it did not record on their own channel."""
        return f"{self.prefix}/recorder/{recorder}/refused"

    def is_sealed(self, key: str) -> bool:
        """Whether samples on `key` carry the run's seal (utsim.seal): all but MAVLink frames and a replay's."""
        try:
            return self.relative(key)[0] in ("world", *ROLES)
        except UtsimError:
            return False

    def participant_of(self, key: str) -> str | None:
        """'role/name' for a step or liveliness key, None for other keys."""
        parts = self.relative(key)
        if len(parts) == 3 and parts[0] in ROLES and parts[2] == "step":
            return f"{parts[0]}/{parts[1]}"
        if len(parts) == 3 and parts[0] == "alive":
            return f"{parts[1]}/{parts[2]}"
        return None

    def message_type(self, key: str) -> str | None:
        """Full protobuf name of the message carried on `key`, None for keys UTSim does not define."""
        try:
            parts = self.relative(key)
        except UtsimError:
            return None
        name = _type_of(parts)
        return f"{PROTO_PACKAGE}.{name}" if name else None


def _type_of(parts: list[str]) -> str | None:
    match parts:
        case ["world", "state"]:
            return "StateFrame"
        case ["world", "events"]:
            return "EventBatch"
        case ["world", "end"]:
            return "RunEnd"
        case ["agents", _, "step"]:
            return "AgentStep"
        case ["agents", _, "events"]:
            return "EventBatch"
        case ["medium", _, "step"]:
            return "MediumStep"
        case ["medium", _, "deliver", _]:
            return "DeliveryBatch"
        case ["uspace", _, "step"]:
            return "UspaceStep"
        case ["uspace", _, "events"]:
            return "EventBatch"
        case ["recorder", _, "step"]:
            return "RecorderStep"
        case ["recorder", _, "refused"]:
            return "RefusedSample"
        case ["mavlink", sysid, "out" | "in"] if sysid.isdigit():
            return "MavlinkFrames"
        case ["replay", "control" | "state"]:
            return "ReplayControl"
    return None


def participant(role: str, name: str) -> str:
    return f"{role}/{name}"
