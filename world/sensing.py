"""What each UAV senses: the other UAVs and the objects within its sensing range.

A UAV senses another UAV when the centres are within its own sensing range (ranges
differ by type, so sensing need not be mutual), and an object when the nearest point
of the object's surface is (a tall building is sensed by its nearest face, not its
centre). Collided and lost UAVs neither sense nor are sensed. The set of sensed pairs is
kept as a sorted array of pair codes; entering and leaving are set differences, so
only the pairs that changed reach Python.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from utsim.neighbours import Neighbours
from world.scene import Scene


@dataclass(frozen=True)
class Change:
    row: int
    other: str
    """The sensed UAV's or object's name."""
    distance_m: float
    """On entering: the distance at which it was sensed (0 for leaving)."""
    entered: bool


class Sensing:
    """The sensed set of every UAV, updated once per tick."""

    def __init__(self, names: tuple[str, ...], sensing_range_m: np.ndarray, scene: Scene) -> None:
        self.names = names
        self.range_m = sensing_range_m.astype(np.float64)
        self.scene = scene
        self._n = len(names)
        self._width = self._n + len(scene.objects)
        """Pair code = observer * width + target; targets >= N are objects."""
        self.sensed = np.zeros(0, dtype=np.int64)

    def _target_name(self, target: int) -> str:
        return self.names[target] if target < self._n else self.scene.objects[target - self._n].name

    @property
    def reach_m(self) -> float:
        return float(self.range_m.max()) if self.range_m.size else 0.0

    def update(self, position: np.ndarray, active: np.ndarray, neighbours: Neighbours | None = None) -> list[Change]:
        """Sense from `position` ((N, 3) metres) among `active` ((N,) bool) UAVs; returns what changed.

        `neighbours`: the tick's pairs of active UAVs (a query of at least `reach_m`), if already found.
        """
        rows = np.flatnonzero(active)
        codes: list[np.ndarray] = []
        dists: list[np.ndarray] = []
        if rows.size > 1 and self.range_m.size:
            reach = float(self.range_m[rows].max())
            a, b, d = (neighbours or Neighbours.query(position, rows, reach)).within(reach)
            if a.size:
                for obs, tgt in ((a, b), (b, a)):
                    seen = d <= self.range_m[obs]
                    codes.append(obs[seen] * self._width + tgt[seen])
                    dists.append(d[seen])
        if rows.size and self.scene.objects:
            surface = self.scene.surface_distance(position[rows])  # (K, M)
            obs, obj = np.nonzero(surface <= self.range_m[rows][:, None])
            codes.append(rows[obs] * self._width + self._n + obj)
            dists.append(surface[obs, obj])
        now = np.concatenate(codes) if codes else np.zeros(0, dtype=np.int64)
        distance = np.concatenate(dists) if dists else np.zeros(0)
        order = np.argsort(now)  # codes are unique: any sort gives the one order
        now, distance = now[order], distance[order]
        new, kept = _compare(now, self.sensed)
        left = self.sensed[~kept]
        changes = [Change(c // self._width, self._target_name(c % self._width), d, True)
                   for c, d in zip(now[new].tolist(), distance[new].tolist())]
        changes += [Change(c // self._width, self._target_name(c % self._width), 0.0, False) for c in left.tolist()]
        self.sensed = now
        return sorted(changes, key=lambda c: (c.row, not c.entered, c.other))

    def of(self, row: int) -> list[str]:
        """Names of what UAV `row` senses now."""
        lo, hi = np.searchsorted(self.sensed, [row * self._width, (row + 1) * self._width])
        return [self._target_name(int(c % self._width)) for c in self.sensed[lo:hi]]


def _compare(now: np.ndarray, before: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For two ascending arrays of unique codes: (which of `now` are new, which of `before` are still there)."""
    kept = np.zeros(before.size, bool)
    if not before.size:
        return np.ones(now.size, bool), kept
    at = np.minimum(np.searchsorted(before, now), before.size - 1)
    old = before[at] == now
    kept[at[old]] = True
    return ~old, kept
