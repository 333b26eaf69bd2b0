"""Collision detection between ticks: UAV-object (swept, via the scene), UAV-UAV and UAV-ground.

UAV-UAV pairs come from a k-d tree over the new positions (never N x N); a pair
collides when the centres are closer than the sum of the two radii.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from world.neighbours import Neighbours
from world.scene import Scene

CRASH_SPEED_MPS = 3.0
"""Coming down on the ground faster than this is a crash, slower is a landing."""


@dataclass(frozen=True)
class Collision:
    row: int
    other: str
    """The other party: a UAV name, an object name, or 'ground'."""


def detect(scene: Scene, names: tuple[str, ...], radius_m: np.ndarray, start: np.ndarray, end: np.ndarray,
           moving: np.ndarray, impact_mps: np.ndarray, neighbours: Neighbours | None = None) -> list[Collision]:
    """Collisions of the rows in `moving` over one step from `start` to `end` ((N, 3) metres).

    `neighbours`: the tick's pairs at `end` (a query of at least twice the largest radius), if already found.
    """
    found: list[Collision] = []
    rows = np.flatnonzero(moving)
    if rows.size == 0:
        return found
    object_hits = scene.swept_hits(start[rows], end[rows])
    # a segment that starts inside an (inflated) object is not reported by the ray test
    missed = object_hits < 0
    object_hits[missed] = scene.inside(end[rows[missed]], float(radius_m.max()))
    for row, obj in zip(rows[object_hits >= 0], object_hits[object_hits >= 0]):
        found.append(Collision(int(row), scene.objects[int(obj)].name))
    for row in np.flatnonzero(impact_mps > CRASH_SPEED_MPS):
        found.append(Collision(int(row), "ground"))
    if rows.size > 1:
        reach = 2.0 * float(radius_m[rows].max())
        a, b, d = (neighbours or Neighbours.query(end, rows, reach)).within(reach)
        close = d < radius_m[a] + radius_m[b]
        for i, j in zip(a[close], b[close]):
            found.append(Collision(int(i), names[int(j)]))
            found.append(Collision(int(j), names[int(i)]))
    return found
