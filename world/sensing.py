"""What each UAV senses: the other UAVs and the objects within its sensing range.

A UAV senses another UAV when the centres are within its own sensing range (ranges
differ by type, so sensing need not be mutual), and an object when the nearest point
of the object's surface is (a tall building is sensed by its nearest face, not its
centre). Collided and lost UAVs neither sense nor are sensed. The set of sensed pairs is
kept as a sorted array of pair codes; entering and leaving are set differences, so
only the pairs that changed reach Python.
"""

from __future__ import annotations

from collections.abc import Iterator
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


@dataclass(frozen=True)
class Changes:
    """What one update changed, as columns ordered by row, then entering before leaving, then name."""

    rows: np.ndarray
    """(K,) the sensing UAV's row."""
    others: list[str]
    """The sensed UAV's or object's name."""
    distance_m: np.ndarray
    """(K,) on entering: the distance at which it was sensed (0 for leaving)."""
    entered: np.ndarray
    """(K,) bool."""

    def __len__(self) -> int:
        return len(self.others)

    def __iter__(self) -> Iterator[Change]:
        return map(Change, self.rows.tolist(), self.others, self.distance_m.tolist(), self.entered.tolist())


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
        self._targets = [*names, *(o.name for o in scene.objects)]
        """Target code % width -> name."""
        self._rank = np.empty(self._width, dtype=np.int64)
        """Target code % width -> place of its name in name order (equal names by code)."""
        self._rank[sorted(range(self._width), key=self._targets.__getitem__)] = np.arange(self._width)

    @property
    def reach_m(self) -> float:
        return float(self.range_m.max()) if self.range_m.size else 0.0

    def update(self, position: np.ndarray, active: np.ndarray, neighbours: Neighbours | None = None,
               sensing: np.ndarray | None = None) -> Changes:
        """Sense from `position` ((N, 3) metres) among `active` ((N,) bool) UAVs; returns what changed.

        `neighbours`: the tick's pairs of active UAVs (a query of at least `reach_m`), if already found.
        `sensing`: (N,) bool, the active UAVs whose sensors work (None: all); the others are sensed but
        sense nothing (a powered-off UAV).
        """
        rows = np.flatnonzero(active)
        observer = active if sensing is None else active & sensing
        codes: list[np.ndarray] = []
        dists: list[np.ndarray] = []
        if rows.size > 1 and self.range_m.size:
            reach = float(self.range_m[rows].max())
            a, b, d = (neighbours or Neighbours.query(position, rows, reach)).within(reach)
            if a.size:
                for obs, tgt in ((a, b), (b, a)):
                    seen = (d <= self.range_m[obs]) & observer[obs]
                    codes.append(obs[seen] * self._width + tgt[seen])
                    dists.append(d[seen])
        looking = np.flatnonzero(observer)
        if looking.size and self.scene.objects:
            surface = self.scene.surface_distance(position[looking])  # (K, M)
            obs, obj = np.nonzero(surface <= self.range_m[looking][:, None])
            codes.append(looking[obs] * self._width + self._n + obj)
            dists.append(surface[obs, obj])
        now = np.concatenate(codes) if codes else np.zeros(0, dtype=np.int64)
        distance = np.concatenate(dists) if dists else np.zeros(0)
        order = np.argsort(now)  # codes are unique: any sort gives the one order
        now, distance = now[order], distance[order]
        new, kept = _compare(now, self.sensed)
        left = self.sensed[~kept]
        self.sensed = now
        changed = np.concatenate((now[new], left))
        entered = np.arange(changed.size) < changed.size - left.size
        rows, targets = np.divmod(changed, self._width)
        order = np.lexsort((self._rank[targets], ~entered, rows))
        distance_m = np.concatenate((distance[new], np.zeros(left.size)))[order]
        return Changes(rows[order], [self._targets[t] for t in targets[order].tolist()], distance_m, entered[order])

    def of(self, row: int) -> list[str]:
        """Names of what UAV `row` senses now."""
        lo, hi = np.searchsorted(self.sensed, [row * self._width, (row + 1) * self._width])
        return [self._targets[c] for c in (self.sensed[lo:hi] % self._width).tolist()]


def _compare(now: np.ndarray, before: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For two ascending arrays of unique codes: (which of `now` are new, which of `before` are still there)."""
    kept = np.zeros(before.size, bool)
    if not before.size:
        return np.ones(now.size, bool), kept
    at = np.minimum(np.searchsorted(before, now), before.size - 1)
    old = before[at] == now
    kept[at[old]] = True
    return ~old, kept
