"""The interfaces of sense-and-avoid and path-planning algorithms (see docs/avoidance.md).

A sense-and-avoid algorithm is any callable ``algorithm(situation) -> correction``: it
gets the situation of all N UAVs of one agent host at once (struct-of-arrays, rows in
id order) and returns an (N, 3) velocity correction in m/s, world frame (x east, y north,
z up), added to what guidance asks of each UAV. It may instead return a
:class:`Correction`, which also carries advisories (recorded as events). An algorithm
written for one UAV at a time is wrapped with :func:`per_uav`.

A path planner is any callable ``planner(start, goal, obstacles, clearance_m) -> waypoints``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from agents.avoidance.sensors import Sensed
from agents.comms.received import ReceivedTable
from utsim.scenario.model import PassiveObject


@dataclass(frozen=True)
class OwnState:
    """The host's N UAVs now; every array has one row per UAV, rows sorted by id."""

    ids: np.ndarray            # (N,) uint32 UAV ids
    position: np.ndarray       # (N, 3) float64 metres, world frame
    velocity: np.ndarray       # (N, 3) float64 m/s
    radius_m: np.ndarray       # (N,) float64 collision radius of the UAV's type
    priority: np.ndarray       # (N,) uint32 priority of the UAV's type (higher: the other one gives way)
    max_speed_mps: np.ndarray  # (N,) float64
    active: np.ndarray         # (N,) bool rows the correction is applied to (flying in a position/velocity mode)
    sim_time_ns: int

    @property
    def size(self) -> int:
        return int(self.ids.size)


@dataclass(frozen=True)
class Situation:
    """Everything a sense-and-avoid algorithm is given at one call."""

    own: OwnState
    sensed: Sensed
    """What the UAVs' non-cooperative sensors report (agents.avoidance.sensors)."""
    received: ReceivedTable
    """Cooperative traffic: the last message each UAV heard from every sender (agents.comms.received)."""
    goal: np.ndarray
    """(N, 3) metres: each UAV's navigation target (the point held or flown to)."""
    desired_velocity: np.ndarray
    """(N, 3) m/s: what guidance asks of each UAV before the correction."""
    known_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """(M,) ascending ids of everything the scenario knows (UAVs, moving objects)."""
    known_radius_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(M,) their collision radii, metres."""

    def radius_of(self, ids: np.ndarray, default_m: float = 0.5) -> np.ndarray:
        """(K,) collision radius of UAVs or objects by id (`default_m` for ids the scenario lacks)."""
        ids = np.asarray(ids, dtype=np.int64)
        if self.known_ids.size == 0:
            return np.full(ids.size, default_m)
        at = np.minimum(np.searchsorted(self.known_ids, ids), self.known_ids.size - 1)
        return np.where(self.known_ids[at] == ids, self.known_radius_m[at], default_m)


@dataclass(frozen=True)
class Advisory:
    """Something an algorithm decided, recorded as an EVENT_AVOIDANCE event."""

    row: int
    """The UAV (host row) it is about."""
    intruder: int
    """The id of the UAV or object it is about (0: none)."""
    what: str
    """E.g. 'TA', 'RA climb', 'clear of conflict'."""


@dataclass
class Correction:
    """An algorithm's answer with advisories."""

    velocity: np.ndarray
    """(N, 3) m/s, world frame, added to the desired velocity of the active rows."""
    advisories: list[Advisory] = field(default_factory=list)


@runtime_checkable
class Avoidance(Protocol):
    """A sense-and-avoid algorithm over all UAVs of a host."""

    def __call__(self, situation: Situation) -> np.ndarray | Correction: ...


@dataclass(frozen=True)
class UavSituation:
    """One UAV's view, for algorithms written per UAV (see per_uav)."""

    uav_id: int
    position: np.ndarray          # (3,) metres
    velocity: np.ndarray          # (3,) m/s
    radius_m: float
    goal: np.ndarray              # (3,) metres
    desired_velocity: np.ndarray  # (3,) m/s
    sensed: Sensed                # this UAV's detections only
    heard_position: np.ndarray    # (K, 3) metres: heard senders, extrapolated to now
    heard_velocity: np.ndarray    # (K, 3) m/s
    heard_ids: np.ndarray         # (K,) sender ids
    sim_time_ns: int


class PerUavAvoidance(Protocol):
    def __call__(self, uav: UavSituation) -> np.ndarray: ...


def per_uav(algorithm: PerUavAvoidance) -> Avoidance:
    """An Avoidance that calls a one-UAV algorithm for each active row ((3,) m/s correction each)."""

    def run(situation: Situation) -> np.ndarray:
        own = situation.own
        out = np.zeros((own.size, 3))
        traffic = heard_traffic(situation.received, own.sim_time_ns)  # rows ascending: each row's one slice
        rows = np.flatnonzero(own.active)
        bounds = np.searchsorted(traffic.row, np.stack([rows, rows + 1])).T.tolist()
        for row, (lo, hi) in zip(rows.tolist(), bounds):
            mine = slice(lo, hi)
            out[row] = np.asarray(algorithm(UavSituation(
                int(own.ids[row]), own.position[row], own.velocity[row], float(own.radius_m[row]),
                situation.goal[row], situation.desired_velocity[row], situation.sensed.of_row(int(row)),
                traffic.position[mine], traffic.velocity[mine], traffic.sender[mine], own.sim_time_ns)),
                dtype=float).reshape(3)
        return out

    run.__name__ = getattr(algorithm, "__name__", type(algorithm).__name__)
    return run


@dataclass(frozen=True)
class Traffic:
    """Cooperative traffic as heard: one entry per (receiver row, sender), positions extrapolated to now."""

    row: np.ndarray       # (K,) int64 receiving row
    sender: np.ndarray    # (K,) int64 sender id
    position: np.ndarray  # (K, 3) metres, dead-reckoned from the message to now
    velocity: np.ndarray  # (K, 3) m/s: direction * speed as sent
    priority: np.ndarray  # (K,) uint32
    age_s: np.ndarray     # (K,) seconds since the message was sent


def heard_traffic(received: ReceivedTable, now_ns: int, max_age_s: float = float("inf")) -> Traffic:
    """Every sender each row has heard from within `max_age_s`, dead-reckoned to `now_ns` (vectorized)."""
    last = received.last
    row = (received.keys >> np.uint64(32)).astype(np.int64)
    age_s = (np.int64(now_ns) - last.sim_time_ns.astype(np.int64)) * 1e-9
    velocity = last.direction.astype(np.float64) * last.speed_mps.astype(np.float64)[:, None]
    position = last.position.astype(np.float64) + velocity * np.maximum(age_s, 0.0)[:, None]
    keep = age_s <= max_age_s
    return Traffic(row[keep], last.sender.astype(np.int64)[keep], position[keep], velocity[keep],
                   last.priority[keep], age_s[keep])


@runtime_checkable
class Planner(Protocol):
    """A path planner: waypoints from `start` to `goal` clear of `obstacles`.

    start, goal: (3,) metres, world frame; obstacles: the scenario's static passive objects;
    clearance_m: how far every point of the path must stay from an obstacle (the UAV's radius
    plus a margin). Returns (K, 3) waypoints, the last one `goal` (the start not included);
    raises PlanningError when there is no path.
    """

    def __call__(self, start: np.ndarray, goal: np.ndarray, obstacles: Sequence[PassiveObject],
                 clearance_m: float) -> np.ndarray: ...


AvoidanceFactory = Callable[..., Avoidance]
PlannerFactory = Callable[..., Planner]
