"""Moving passive objects (birds) in the world: their centres at each tick, by the scenario's rule."""

from __future__ import annotations

import numpy as np

from utsim.scenario import PassiveObject
from utsim.scenario.moving import WaypointLoops


class Movers:
    """Where the scenario's moving objects are at any sim time, vectorized over the movers."""

    def __init__(self, objects: tuple[PassiveObject, ...]) -> None:
        self._loops = WaypointLoops(objects)
        self.indexes = self._loops.indexes

    def __len__(self) -> int:
        return len(self._loops)

    def positions(self, sim_time_s: float) -> np.ndarray:
        """(K, 3) metres: the centres of the moving objects at `sim_time_s`."""
        return self._loops.state(sim_time_s)[0]
