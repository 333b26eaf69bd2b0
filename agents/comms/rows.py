"""Finding a host's UAVs by id: in StateFrames (all UAVs of the run) and in deliveries."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from utsim import messages

log = logging.getLogger(__name__)


def lookup(sorted_ids: np.ndarray, wanted: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of `wanted` ids in the ascending (N,) `sorted_ids`: (rows, found), both (M,).

    Rows of ids not found are 0 and their `found` entry is False.
    """
    if sorted_ids.size == 0:
        return np.zeros(wanted.size, dtype=np.int64), np.zeros(wanted.size, dtype=bool)
    rows = np.minimum(np.searchsorted(sorted_ids, wanted), sorted_ids.size - 1)
    found = sorted_ids[rows] == wanted
    return np.where(found, rows, 0), found


@dataclass
class Observation:
    """What the host's N UAVs look like at one tick, rows in id order."""

    tick: int
    sim_time_ns: int
    step_ns: int
    position: np.ndarray  # (N, 3) float64 metres, world frame
    velocity: np.ndarray  # (N, 3) float64 m/s
    status: np.ndarray    # (N,) uint32 StatusBit flags from the world
    frame: messages.StateFrame | None = None
    """The whole frame (every UAV of the run), for what a UAV can see of the others."""
    yaw: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(N,) float64 radians, heading counterclockwise from east (zeros when not given)."""
    thrust: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    """(N, 3) float64 newtons: the mean thrust of the period that ended (zeros when not given)."""
    physics_step_ns: int = 0
    """The world's physics step (0: equal to step_ns)."""

    @property
    def hold_lead_s(self) -> float:
        """Seconds: half of what a setpoint is held beyond one physics step (0 when they are equal)."""
        return 0.5 * max(self.step_ns - (self.physics_step_ns or self.step_ns), 0) * 1e-9

    def __post_init__(self) -> None:
        n = len(self.position)  # left out: zeros
        if len(self.yaw) == 0:
            self.yaw = np.zeros(n)
        if len(self.thrust) == 0:
            self.thrust = np.zeros((n, 3))


class FrameRows:
    """Picks the rows of the host's UAVs out of StateFrames.

    The mapping is recomputed only when a frame's ids differ from the previous
    frame's. An owned UAV missing from a frame is reported COLLIDED | LOST for that
    tick (no force, no transmission) and logged once.
    """

    def __init__(self, ids: np.ndarray) -> None:
        self.ids = ids
        """(N,) uint32 owned ids, ascending."""
        self._frame_ids: np.ndarray | None = None
        self._rows = np.zeros(ids.size, dtype=np.int64)
        self._found = np.zeros(ids.size, dtype=bool)
        self._warned = False

    def observe(self, frame: messages.StateFrame, fallback_step_ns: int) -> Observation:
        """The owned rows of `frame`; `fallback_step_ns` stands in for a frame without step_ns."""
        if self._frame_ids is None or not np.array_equal(self._frame_ids, frame.ids):
            self._remap(frame.ids)
        rows, found = self._rows, self._found
        if frame.ids.size:
            position = frame.position[rows].astype(np.float64)
            velocity = frame.velocity[rows].astype(np.float64)
            status = frame.status[rows].astype(np.uint32)
            yaw = frame.yaw[rows].astype(np.float64)
            thrust = frame.thrust[rows].astype(np.float64)
        else:
            position, velocity = np.zeros((rows.size, 3)), np.zeros((rows.size, 3))
            status = np.zeros(rows.size, dtype=np.uint32)
            yaw, thrust = np.zeros(rows.size), np.zeros((rows.size, 3))
        if not found.all():
            position[~found] = 0.0
            velocity[~found] = 0.0
            thrust[~found] = 0.0
            status[~found] = messages.COLLIDED | messages.LOST
        return Observation(frame.tick, frame.sim_time_ns, frame.step_ns or fallback_step_ns,
                           position, velocity, status, frame, yaw, thrust, frame.physics_step_ns)

    def _remap(self, frame_ids: np.ndarray) -> None:
        self._frame_ids = frame_ids.copy()
        order = np.argsort(frame_ids, kind="stable")
        at, found = lookup(frame_ids[order], self.ids)
        self._rows = order[at] if order.size else at
        self._found = found
        if not found.all() and not self._warned:
            self._warned = True
            log.warning("a state frame lacks UAVs %s of this host: treated as removed",
                        self.ids[~found].tolist())
