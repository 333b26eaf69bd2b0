"""One medium tick: the transmissions of the agent steps, delivered with frame positions.

Pure functions over wire records, no zenoh: :func:`deliver` takes the state frame,
the agent steps whose transmissions it handles (already in deterministic order) and
the hosts to answer, and returns one DeliveryBatch per host and the MediumStep.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from medium.channel import Channel, Links, rows_where
from medium.latency import Held
from medium.range import BROADCAST, NOWHERE
from utsim.messages import (
    COLLIDED,
    LOST,
    POWERED,
    AgentStep,
    DeliveryBatch,
    MediumStep,
    StateFrame,
    Transmissions,
    frame_rows,
)
from utsim.scenario import Scenario


@dataclass(frozen=True)
class TickOutput:
    """What the medium publishes for one tick."""

    batches: dict[str, DeliveryBatch]
    """One batch per answered agent host (possibly empty), by host name."""
    step: MediumStep
    unroutable: int = 0
    """Links to receivers whose agent host is not among those answered (counted as dropped)."""
    faded: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    """(M,) receivers in range that fading lost, per message."""
    congested: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    """(M,) receivers that dropped the message for lack of capacity, per message."""


class HostMap:
    """Which agent host flies each UAV id (or runs each radio site), learnt from the AgentSteps seen.

    The first host to name an id keeps it: ownership is fixed for a run (a host restarted
    under its name is the same host), so a later claim by another host is refused.
    """

    def __init__(self) -> None:
        self._codes = np.full(1, -1, np.int32)   # (max id + 1,) host code per UAV id, -1 unknown
        self._names: list[str] = []
        self._index: dict[str, int] = {}

    def code(self, host: str) -> int:
        if host not in self._index:
            self._index[host] = len(self._names)
            self._names.append(host)
        return self._index[host]

    def update(self, step: AgentStep) -> int:
        """Learn the ids `step` names; returns how many of them another host already holds (refused)."""
        ids = np.concatenate([step.ids, step.sites]).astype(np.int64)
        if ids.size == 0:
            return 0
        top = int(ids.max())
        if top >= self._codes.size:
            self._codes = np.concatenate([self._codes, np.full(top + 1 - self._codes.size, -1, np.int32)])
        code = self.code(step.host)
        held = self._codes[ids]
        taken = (held >= 0) & (held != code)
        self._codes[ids[~taken]] = code
        return int(taken.sum())

    def codes_of(self, ids: np.ndarray) -> np.ndarray:
        """(K,) host code of each UAV id, -1 where no host is known."""
        ids = np.asarray(ids, np.int64)
        out = np.full(ids.size, -1, np.int32)
        inside = ids < self._codes.size
        out[inside] = self._codes[ids[inside]]
        return out


def tx_ranges_by_id(scenario: Scenario) -> np.ndarray:
    """(N + S + 1,) transmit range in metres of each UAV and radio site id (index 0 unused, 0 m)."""
    out = np.zeros(len(scenario.uavs) + len(scenario.radio_sites) + 1, np.float64)
    for uav in scenario.uavs:
        out[uav.id] = uav.type.tx_range_m
    for site in scenario.radio_sites:
        out[site.id] = site.range_m
    return out


@dataclass(frozen=True)
class Sites:
    """The scenario's radio sites as the medium sees them: fixed rows after the frame's UAVs."""

    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))  # (S,)
    position: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))   # (S, 3) metres, where ranges start
    range_m: np.ndarray = field(default_factory=lambda: np.zeros(0))         # (S,)

    @classmethod
    def of(cls, scenario: Scenario) -> Sites:
        sites = scenario.radio_sites
        return cls(np.array([s.id for s in sites], np.uint32),
                   np.array([s.radio_position for s in sites], np.float64).reshape(-1, 3),
                   np.array([s.range_m for s in sites], np.float64))


def active_mask(status: np.ndarray) -> np.ndarray:
    """(N,) bool: powered, not collided, not lost."""
    status = np.asarray(status, np.uint32)
    return ((status & POWERED) != 0) & ((status & (COLLIDED | LOST)) == 0)


def rows_of(frame_ids: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """(K,) int64 frame row of each id, NOWHERE for ids not in the frame."""
    return frame_rows(frame_ids, ids, missing=NOWHERE)


def gather(steps: Iterable[AgentStep]) -> Transmissions:
    """Transmissions of the steps, by sender then message id: the same order however the fleet is split."""
    sent = Transmissions.concatenate([step.transmissions for step in steps])
    return sent.take(np.lexsort((sent.msg_id, sent.sender))) if len(sent) > 1 else sent


def _outcome(tick: int, name: str, messages: Transmissions, delivered: np.ndarray,
             dropped: np.ndarray, links: Links, frame_ids: np.ndarray) -> MediumStep:
    return MediumStep(
        tick=tick, name=name, msg_ids=messages.msg_id, kinds=messages.kind, senders=messages.sender,
        priorities=messages.priority, delivered=delivered.astype(np.uint32), dropped=dropped.astype(np.uint32),
        sent_ticks=messages.tick,
        faded=links.faded, congested=links.congested,
        missed_message=links.missed_message.astype(np.uint32),
        missed_receiver=frame_ids[links.missed_receiver].astype(np.uint32),
        missed_outcome=links.missed_outcome)


def deliver(frame: StateFrame, name: str, messages: Transmissions, hosts: Sequence[str],
            tx_range_by_id: np.ndarray, host_map: HostMap, channel: Channel | None = None,
            held: Held | None = None, sites: Sites | None = None) -> TickOutput:
    """Deliver `messages` among the UAVs of `frame`, batched for each of `hosts`.

    Args:
        frame: the state frame of this tick; its positions and status are used.
        name: this medium's name, written into the MediumStep.
        messages: the transmissions to handle, in deterministic order.
        hosts: the agent hosts that get a DeliveryBatch (each one, even when empty).
        tx_range_by_id: (max id + 1,) transmit range in metres per sender id.
        host_map: the host of each UAV id, for routing.
        channel: range, fading, congestion and latency (range only by default).
        held: deliveries delayed by latency: this tick's are handed over, later ones kept.
        sites: the radio sites (ground stations, satellites); a site is active once its host is known.
    """
    channel = channel or Channel()
    held = held if held is not None else Held()
    m = len(messages)
    targets = sorted(set(hosts))
    target_codes = np.array([host_map.code(h) for h in targets], np.int32)
    due = held.release(frame.tick)
    if m == 0:
        return TickOutput(_batches(frame.tick, targets, target_codes, due), MediumStep.empty(frame.tick, name))

    sites = sites or Sites()
    ids = np.concatenate([frame.ids, sites.ids]).astype(np.uint32)
    position = np.concatenate([np.asarray(frame.position, np.float64).reshape(-1, 3), sites.position])
    velocity = np.concatenate([np.asarray(frame.velocity, np.float64).reshape(-1, 3), np.zeros_like(sites.position)])
    active = np.concatenate([active_mask(frame.status), host_map.codes_of(sites.ids) >= 0])
    sender_ids = messages.sender.astype(np.int64)
    receiver_ids = messages.receiver.astype(np.int64)
    rows = rows_of(ids, np.concatenate([sender_ids, receiver_ids]))  # one sort of the frame's ids, not two
    sender = rows[:m]
    receiver = np.where(receiver_ids == 0, BROADCAST, rows[m:])
    known_sender = (sender_ids >= 0) & (sender_ids < tx_range_by_id.size)
    tx = np.where(known_sender, tx_range_by_id[np.clip(sender_ids, 0, tx_range_by_id.size - 1)], 0.0)
    kinds = messages.kind.astype(np.int64)
    priority = messages.priority.astype(np.int64)
    links = channel.links(frame.tick, position, velocity, ids, active, sender, receiver, tx, kinds, priority,
                          sites.range_m if sites.ids.size else None)

    # Route every link to the host that flies (or runs) its receiver; links to other hosts are missed.
    rx_ids = ids[links.receiver].astype(np.int64)
    link_host = host_map.codes_of(rx_ids)
    routable = _among(link_host, target_codes)
    msg, rx_ids, link_host, extra = rows_where(routable, links.message, rx_ids, link_host, links.extra_ticks)
    delivered = np.bincount(msg, minlength=m).astype(np.uint32)
    dropped = links.out_of_range + links.faded + links.congested + (links.delivered - delivered)
    for wait in np.unique(extra[extra > 0]) if extra.any() else ():
        later = extra == wait
        held.hold(frame.tick + int(wait), messages, msg[later], np.stack([rx_ids[later], link_host[later]]))
    now = extra == 0
    msg, rx_ids, link_host = rows_where(now, msg, rx_ids, link_host)
    due.append((messages, msg, np.stack([rx_ids, link_host])))
    return TickOutput(_batches(frame.tick, targets, target_codes, due),
                      _outcome(frame.tick, name, messages, delivered, dropped, links, ids),
                      unroutable=int((~routable).sum()), faded=links.faded, congested=links.congested)


def _among(codes: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """(K,) bool: which of `codes` (host codes, -1 unknown) are in `wanted`; np.isin, by a table lookup.

    A table indexed by code takes half the time of np.isin: 0.05 against 0.1 ms for 18,000 links.
    """
    table = np.zeros(max(int(codes.max(initial=-1)), int(wanted.max(initial=-1))) + 2, bool)
    table[wanted + 1] = True
    return table[codes + 1]


def _slots(pool_size: int, msg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct message indexes of `msg` in order (np.unique), and each entry's position among them.

    Marking them in a (pool_size,) table costs O(M + L): 0.05 ms for the 18,000 links of a broadcast tick at
    1,500 UAVs, against 0.73 ms for np.unique and np.searchsorted.
    """
    present = np.zeros(pool_size, bool)
    present[msg] = True
    slot = np.cumsum(present) - 1
    return np.flatnonzero(present), slot[msg]


def _batches(tick: int, targets: list[str], target_codes: np.ndarray,
             entries: list[tuple[Transmissions, np.ndarray, np.ndarray]]) -> dict[str, DeliveryBatch]:
    """One DeliveryBatch per target host from (messages, message index, [receiver ids; host codes]) entries."""
    empty = np.zeros(0, np.uint32)
    batches = {h: DeliveryBatch(tick, h, empty, empty, Transmissions.empty()) for h in targets}
    for host, code in zip(targets, target_codes, strict=True):
        receivers: list[np.ndarray] = []
        indexes: list[np.ndarray] = []
        carried: list[Transmissions] = []
        count = 0
        for pool, msg, rx in entries:
            mine = rx[1] == code
            if not mine.any():
                continue
            picked, to = rows_where(mine, msg, rx[0])
            used, slot = _slots(len(pool), picked)
            indexes.append(slot + count)
            receivers.append(to)
            carried.append(pool if used.size == len(pool) else pool.take(used))  # all of them: as they are
            count += used.size
        if carried:
            batches[host] = DeliveryBatch(tick, host, np.concatenate(receivers).astype(np.uint32),
                                          np.concatenate(indexes).astype(np.uint32),
                                          Transmissions.concatenate(carried))
    return batches
