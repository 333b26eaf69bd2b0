"""Ground stations and satellites: radio sites that an agent host runs beside its UAVs.

Sites have ids after the UAVs' and take part in the medium like UAVs: a ground station
hears the UAVs within its range and reaches them; a satellite reaches every UAV in its
footprint. Each runs its scenario script: requests to one UAV (retried until
acknowledged, see agents/comms/requests.py) and advisory broadcasts. What a site receives is
handled emergencies first; a satellite relays every emergency it hears to each ground
station. What they hear is in the recording (the medium's deliveries to their ids);
their own doings (requests sent, answered, given up; emergencies relayed) are events.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from typing import cast

import numpy as np

from agents.comms.requests import Outbox, Radio, message, request_message
from utsim import messages
from utsim.clock import s_to_ns
from utsim.proto.utsim_pb2 import MESSAGE_ACK, MESSAGE_ADVISORY, MESSAGE_EMERGENCY
from utsim.scenario.model import MessageRules, RadioSite

log = logging.getLogger(__name__)

SITE_PRIORITY = 10
"""Priority level of a site's messages: above every UAV type's default."""

class RadioSites:
    """The sites one host runs, and their scripts, requests and relays."""

    def __init__(self, sites: Sequence[RadioSite], rules: MessageRules, names: Mapping[int, str]) -> None:
        self.sites = tuple(sorted(sites, key=lambda s: s.id))
        self.ids = np.array([s.id for s in self.sites], np.uint32)
        self.names = dict(names)
        """Every UAV's and site's name, by id."""
        self.outbox = Outbox(rules)
        self._sequence = {s.id: 0 for s in self.sites}
        self._script = {s.id: list(s.script) for s in self.sites}
        self._ground = [s.id for s in self.sites if s.kind == "groundStation"]
        self._by_id = {s.id: s for s in self.sites}
        self._relay: list[tuple[int, messages.UavMessage]] = []
        self.events: list[messages.Event] = []

    def _next_id(self, site: int) -> int:
        self._sequence[site] += 1
        return (site << 32) | self._sequence[site]

    def _radio(self, site: int) -> Radio:
        return Radio(site, np.asarray(self._by_id[site].position, float), np.zeros(3), SITE_PRIORITY)

    def _event(self, kind: int, site: int, other: int, detail: str) -> None:
        self.events.append(messages.Event(kind=cast(messages.EventKind, kind), uav=site, uav_name=self.names.get(site, str(site)),
                                          other=self.names.get(other, str(other)) if other else "", detail=detail,
                                          position=messages.vec3(np.asarray(self._by_id[site].position))))

    def receive(self, batch: messages.DeliveryBatch, kind: np.ndarray) -> None:
        """Take the deliveries of `batch` addressed to these sites: emergencies first, then in batch order.

        `kind`: (D,) the MessageKind of each delivery. What else sites hear is in the recording
        (the medium's deliveries to them).
        """
        if self.ids.size == 0:
            return
        acted_on = (kind == MESSAGE_EMERGENCY) | (kind == MESSAGE_ACK)
        mine = np.flatnonzero(acted_on & np.isin(batch.receivers, self.ids))
        entries = [(int(batch.receivers[i]), batch.messages[int(batch.message_index[i])]) for i in mine]
        entries.sort(key=lambda e: e[1].kind != MESSAGE_EMERGENCY)
        for site, msg in entries:
            relayed = msg.sender in self._by_id
            if msg.kind == MESSAGE_EMERGENCY and self._by_id[site].kind == "satellite" and not relayed:
                self._relay.append((site, msg))
            elif msg.kind == MESSAGE_ACK and msg.receiver == site:
                request = self.outbox.answered(msg)
                if request is not None:
                    verdict = "accepted" if msg.accepted else f"refused ({msg.text})"
                    self._event(messages.EventKind.EVENT_REQUEST, site, request.target,
                                f"{request.text}: {verdict} after {request.attempt} attempt(s)")

    def step(self, tick: int, now_ns: int) -> list[messages.UavMessage]:
        """The sites' transmissions of this tick: relays, then retries, then the script's items now due."""
        out: list[messages.UavMessage] = []
        for site, emergency in self._relay:
            for station in self._ground:
                out.append(message(MESSAGE_EMERGENCY, self._radio(site), self._next_id(site), tick, now_ns,
                                   receiver=station, text=f"relay of {self.names.get(emergency.sender)}: "
                                                          f"{emergency.text}", request_id=emergency.msg_id))
            self._event(messages.EventKind.EVENT_EMERGENCY, site, emergency.sender,
                        f"relayed to {len(self._ground)} ground station(s): {emergency.text}")
        self._relay = []
        again, given_up = self.outbox.due(now_ns)
        for request in again:
            out.append(request_message(self._radio(request.sender), self._next_id(request.sender), request, tick,
                                       now_ns))
            self._event(messages.EventKind.EVENT_REQUEST, request.sender, request.target,
                        f"{request.text}: sent again (attempt {request.attempt})")
        for request in given_up:
            self._event(messages.EventKind.EVENT_REQUEST, request.sender, request.target,
                        f"{request.text}: unanswered after {request.attempt} attempt(s), given up")
        for site in self._script:
            items = self._script[site]
            while items and s_to_ns(items[0].time_s) <= now_ns:
                item = items.pop(0)
                msg_id = self._next_id(site)
                if item.kind == "request":
                    request = self.outbox.open(msg_id, site, item.target, item.text, now_ns)
                    out.append(request_message(self._radio(site), msg_id, request, tick, now_ns))
                    self._event(messages.EventKind.EVENT_REQUEST, site, item.target, f"{item.text}: sent (attempt 1)")
                else:
                    out.append(message(MESSAGE_ADVISORY, self._radio(site), msg_id, tick, now_ns, text=item.text))
        return out

    def drain_events(self) -> list[messages.Event]:
        events, self.events = self.events, []
        return events

