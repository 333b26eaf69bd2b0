"""Requests and acknowledgements: asking one UAV to change what it does.

A request (MESSAGE_REQUEST, unicast) asks a UAV to change altitude, speed or direction,
or to go to a station; its text is the UTSim action (``setAltitude 80``). Its first
transmission's msg_id is the request id, which every retry repeats (``attempt`` 2, 3,
...). The target answers each attempt it hears with one MESSAGE_ACK carrying the
request id, whether it will comply and, when not, why (it refuses what its type cannot
do, e.g. above its maximum elevation); it acts on the first attempt only, so a retry
whose ack was lost is not done twice. The sender sends an unanswered request again every
``request_timeout_s``, at most ``request_retries`` times, then gives it up.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np

from agents.comms.broadcast import HOVER_SPEED_MPS
from agents.core.commands import CommandHandler
from agents.core.plan import Plan
from utsim import messages
from utsim.clock import s_to_ns
from utsim.errors import ScenarioError
from utsim.proto.utsim_pb2 import MESSAGE_ACK, MESSAGE_REQUEST
from utsim.scenario import GotoStation, SetAltitude, SetSpeed
from utsim.scenario.model import MessageRules
from utsim.scenario.radio import request_action


@dataclass
class Pending:
    """A request sent and not answered yet."""

    request_id: int
    sender: int
    target: int
    text: str
    attempt: int
    deadline_ns: int


@dataclass(frozen=True)
class Radio:
    """What a transmitter puts in every message it sends: who and where it is."""

    sender: int
    position: np.ndarray  # (3,) metres, world frame
    velocity: np.ndarray  # (3,) m/s
    priority: int
    battery: float = 1.0


def message(kind: int, radio: Radio, msg_id: int, tick: int, now_ns: int, receiver: int = 0, text: str = "",
            request_id: int = 0, attempt: int = 0, accepted: bool = False) -> messages.UavMessage:
    """One message from `radio`, its state as in a periodic broadcast."""
    speed = float(np.linalg.norm(radio.velocity))
    direction = radio.velocity / speed if speed >= HOVER_SPEED_MPS else np.zeros(3)
    return messages.UavMessage(
        msg_id=msg_id, kind=cast(messages.MessageKind, kind), sender=radio.sender, receiver=receiver, tick=tick, sim_time_ns=now_ns,
        position=messages.vec3(radio.position), direction=messages.vec3(direction), speed_mps=speed,
        priority=radio.priority, battery=radio.battery, text=text, request_id=request_id, attempt=attempt,
        accepted=accepted)


class Outbox:
    """The requests a set of transmitters has sent and awaits acknowledgements for."""

    def __init__(self, rules: MessageRules) -> None:
        self.timeout_ns = s_to_ns(rules.request_timeout_s)
        self.retries = rules.request_retries
        self.pending: dict[int, Pending] = {}

    def open(self, request_id: int, sender: int, target: int, text: str, now_ns: int) -> Pending:
        request = Pending(request_id, sender, target, text, 1, now_ns + self.timeout_ns)
        self.pending[request_id] = request
        return request

    def due(self, now_ns: int) -> tuple[list[Pending], list[Pending]]:
        """Requests to send again now (attempt already counted up), and requests given up."""
        again, given_up = [], []
        for request_id in sorted(self.pending):
            request = self.pending[request_id]
            if now_ns < request.deadline_ns:
                continue
            if request.attempt <= self.retries:
                request.attempt += 1
                request.deadline_ns = now_ns + self.timeout_ns
                again.append(request)
            else:
                given_up.append(self.pending.pop(request_id))
        return again, given_up

    def answered(self, ack: messages.UavMessage) -> Pending | None:
        """The request `ack` answers (removed from the pending ones), or None if not ours or already answered."""
        request = self.pending.get(ack.request_id)
        if request is None or ack.sender != request.target or ack.receiver != request.sender:
            return None
        return self.pending.pop(ack.request_id)


def request_message(radio: Radio, msg_id: int, request: Pending, tick: int, now_ns: int) -> messages.UavMessage:
    return message(MESSAGE_REQUEST, radio, msg_id, tick, now_ns, receiver=request.target, text=request.text,
                   request_id=request.request_id, attempt=request.attempt)


def ack_message(radio: Radio, msg_id: int, request: messages.UavMessage, accepted: bool, reason: str, tick: int,
                now_ns: int) -> messages.UavMessage:
    return message(MESSAGE_ACK, radio, msg_id, tick, now_ns, receiver=request.sender, text=reason,
                   request_id=request.request_id, accepted=accepted)


class Answers:
    """What a set of UAVs answered to each request, so retries get the same answer and no second action."""

    def __init__(self) -> None:
        self.given: dict[tuple[int, int, int], tuple[bool, str]] = {}

    def known(self, target: int, request: messages.UavMessage) -> tuple[bool, str] | None:
        return self.given.get((target, request.sender, request.request_id))

    def record(self, target: int, request: messages.UavMessage, accepted: bool, reason: str) -> None:
        self.given[(target, request.sender, request.request_id)] = (accepted, reason)


def comply(handler: CommandHandler, plan: Plan, row: int, request: messages.UavMessage, sender: str) -> tuple[bool, str]:
    """Whether UAV `row` complies with `request` from `sender` (doing it through its plan if so), and why not."""
    nav, fleet = handler.nav, handler.nav.fleet
    try:
        action = request_action(request.text, "request", None)
    except ScenarioError as exc:
        return False, f"not understood: {exc.what}"
    if nav.failsafe[row]:
        return False, "in an emergency"
    if not isinstance(action, SetSpeed) and not (nav.armed[row] and nav.airborne[row]):
        return False, "not flying"
    if isinstance(action, SetAltitude) and not 0.0 <= action.altitude_m <= fleet.max_elevation_m[row]:
        return False, f"{action.altitude_m:g} m is outside 0..{fleet.max_elevation_m[row]:g} m, its elevation range"
    if isinstance(action, SetSpeed) and action.speed_mps > fleet.max_speed_mps[row]:
        return False, f"{action.speed_mps:g} m/s is above its maximum speed {fleet.max_speed_mps[row]:g} m/s"
    if isinstance(action, GotoStation) and not any(s.name == action.station for s in handler.power.stations):
        return False, f"no station {action.station!r}"
    if not plan.request(row, action, f"request from {sender}: {request.text}"):
        return False, "the autopilot refused it"
    return True, ""
