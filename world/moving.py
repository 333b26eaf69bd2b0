"""Moving passive objects (birds): each centre follows its closed waypoint loop at constant speed."""

from __future__ import annotations

import numpy as np

from utsim.scenario import PassiveObject


class Movers:
    """Where the scenario's moving objects are at any sim time, vectorized over the movers."""

    def __init__(self, objects: tuple[PassiveObject, ...]) -> None:
        self.indexes = np.array([i for i, o in enumerate(objects) if o.moving], dtype=np.int64)
        self._loops: list[tuple[np.ndarray, np.ndarray, float]] = []
        for i in self.indexes:
            obj = objects[int(i)]
            points = np.array((obj.position, *obj.waypoints), dtype=np.float64)
            closed = np.vstack([points, points[:1]])
            lengths = np.linalg.norm(np.diff(closed, axis=0), axis=1)
            self._loops.append((closed, np.concatenate(([0.0], np.cumsum(lengths))), obj.speed_mps))

    def __len__(self) -> int:
        return int(self.indexes.size)

    def positions(self, sim_time_s: float) -> np.ndarray:
        """(K, 3) metres: the centres of the moving objects at `sim_time_s`."""
        out = np.zeros((len(self._loops), 3))
        for k, (closed, cumulative, speed) in enumerate(self._loops):
            total = cumulative[-1]
            if total <= 0:
                out[k] = closed[0]
                continue
            s = (speed * sim_time_s) % total
            seg = int(np.searchsorted(cumulative, s, side="right") - 1)
            seg = min(seg, len(closed) - 2)
            span = cumulative[seg + 1] - cumulative[seg]
            frac = (s - cumulative[seg]) / span if span > 0 else 0.0
            out[k] = closed[seg] + frac * (closed[seg + 1] - closed[seg])
        return out
