"""Moving passive objects (birds): each centre follows its closed waypoint loop at constant speed.

The rule is part of the scenario's meaning, so the world (which moves and collides them)
and the agents (whose sensors see them) compute the same positions from it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from utsim.scenario.model import PassiveObject


class WaypointLoops:
    """Where the moving objects among `objects` are at any sim time."""

    def __init__(self, objects: Sequence[PassiveObject]) -> None:
        self.indexes = np.array([i for i, o in enumerate(objects) if o.moving], dtype=np.int64)
        """(K,) the movers' indexes among `objects`."""
        self._loops: list[tuple[np.ndarray, np.ndarray, float]] = []
        for i in self.indexes:
            obj = objects[int(i)]
            closed = np.array((obj.position, *obj.waypoints, obj.position), dtype=np.float64)
            cumulative = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))))
            self._loops.append((closed, cumulative, obj.speed_mps))

    def __len__(self) -> int:
        return int(self.indexes.size)

    def state(self, sim_time_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(K, 3) centres (metres) and (K, 3) velocities (m/s) at `sim_time_s`."""
        position, velocity = np.zeros((len(self), 3)), np.zeros((len(self), 3))
        for k, (closed, cumulative, speed) in enumerate(self._loops):
            total = cumulative[-1]
            if total <= 0:
                position[k] = closed[0]
                continue
            s = (speed * sim_time_s) % total
            seg = min(int(np.searchsorted(cumulative, s, side="right") - 1), len(closed) - 2)
            span = cumulative[seg + 1] - cumulative[seg]
            direction = (closed[seg + 1] - closed[seg]) / span if span > 0 else np.zeros(3)
            position[k] = closed[seg] + (s - cumulative[seg]) * direction
            velocity[k] = speed * direction
        return position, velocity
