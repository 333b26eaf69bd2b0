"""Periodic broadcasts: every powered, non-collided UAV tells the others where it is.

Transmissions happen at sim times P, 2P, 3P, ... with P the scenario's periodic
period rounded to a whole number of physics steps. Message ids are
``sender << 32 | sequence``, the sequence counting each sender's messages from 1.
Messages come out in UAV id order, so runs are reproducible.
"""

from __future__ import annotations

import numpy as np

from agents.core.airframes import Airframes
from agents.errors import AgentError
from utsim import messages
from utsim.proto.utsim_pb2 import MESSAGE_PERIODIC
from utsim.spatial import row_norm

HOVER_SPEED_MPS = 0.1
"""Below this speed a UAV reports no direction (a zero vector)."""


def period_in_ticks(period_ns: int, step_ns: int) -> int:
    """The broadcast period as a whole number of physics steps, halves rounded up (at least one)."""
    return max(1, (int(period_ns) + int(step_ns) // 2) // int(step_ns))


class PeriodicBroadcaster:
    """Decides when the periodic broadcast is due and builds its messages."""

    def __init__(self, fleet: Airframes, period_ns: int) -> None:
        if period_ns <= 0:
            raise AgentError(f"periodic period must be positive, got {period_ns} ns")
        self.fleet = fleet
        self.period_ns = int(period_ns)
        self.sequence = np.zeros(fleet.size, dtype=np.uint64)
        """(N,) how many messages each UAV has sent."""
        self._last_slot: int | None = None

    def due(self, sim_time_ns: int, step_ns: int) -> bool:
        """True once per period: at the first tick at or after each multiple k P (k >= 1)."""
        period = period_in_ticks(self.period_ns, step_ns) * step_ns
        if self._last_slot is None:
            self._last_slot = max(0, (sim_time_ns - 1) // period)
        slot = sim_time_ns // period
        if slot <= self._last_slot:
            return False
        self._last_slot = slot
        return True

    def messages(self, senders: np.ndarray, tick: int, sim_time_ns: int, position: np.ndarray,
                 velocity: np.ndarray, battery: np.ndarray, kind: int = MESSAGE_PERIODIC) -> messages.Transmissions:
        """One message of `kind` (periodic by default) per row in the (N,) bool mask `senders`, in id order.

        position: (N, 3) metres; velocity: (N, 3) m/s; battery: (N,) charge 0..1.
        """
        rows = np.flatnonzero(senders)
        if rows.size == 0:
            return messages.Transmissions.empty()
        self.sequence[rows] += np.uint64(1)
        ids = self.fleet.ids[rows].astype(np.uint64)
        speed = row_norm(velocity[rows])
        direction = np.divide(velocity[rows], speed[:, None], out=np.zeros((rows.size, 3)),
                              where=speed[:, None] >= HOVER_SPEED_MPS)
        k = rows.size
        return messages.Transmissions.columns(
            k, msg_id=(ids << np.uint64(32)) | self.sequence[rows], kind=np.full(k, kind), sender=ids,
            tick=np.full(k, tick), sim_time_ns=np.full(k, sim_time_ns), position=position[rows], direction=direction,
            speed_mps=speed, priority=self.fleet.priority[rows], battery=battery[rows])
