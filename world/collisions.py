"""Collisions along a control period's path: UAV-object (swept, via the scene), UAV-UAV and UAV-ground.

Every physics step of the period is tested, all at once: the segments of every step go to
the scene in one batched ray test (one per step when objects move, since each step sees
them elsewhere), and each candidate UAV pair's closest approach is found in every step
from its relative motion, which is linear within a step. A pair collides when its centres
come closer than the sum of the two radii at any moment of a step, so two fast UAVs cannot
pass through each other between two steps either. Candidate pairs come from the world's
neighbour list, never N x N.

A UAV collides once, at the first step that hits anything; what its path did after that
step does not count (the world puts it back where that step ended and stops it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from utsim.neighbours import Neighbours
from world.flight import Path
from world.scene import Scene

CRASH_SPEED_MPS = 3.0
"""Coming down on the ground faster than this is a crash, slower is a landing."""

_OBJECT, _GROUND, _UAV = 0, 1, 2
"""Within one step: object hits first, then the ground, then other UAVs (the order events are recorded in)."""


@dataclass(frozen=True)
class Collision:
    row: int
    other: str
    """The other party: a UAV name, an object name, or 'ground'."""
    step: int = 0
    """The physics step of the period (0-based) in which it happened."""


def detect(scene: Scene, names: tuple[str, ...], radius_m: np.ndarray, path: Path,
           pairs: tuple[np.ndarray, np.ndarray] | None = None,
           place: Callable[[int], None] | None = None) -> list[Collision]:
    """The first collision of each UAV the period's `path` moved, in the order they happened.

    `pairs`: (a, b) candidate rows for UAV-UAV contact over the period (every pair that
    comes within the sum of its radii must be among them); None: found here.
    `place(s)`: puts the moving objects where they are at the end of step s (None: nothing moves); they
    are left where they are at the end of the period.
    """
    rows = np.flatnonzero(path.moving)
    if rows.size == 0:
        if place is not None:
            place(path.steps - 1)
        return []
    found: list[tuple[int, int, int, int]] = []
    """(step, order, row, other): other an object index, -1 for the ground, or a UAV row."""
    step, obj, hit_rows = _object_hits(scene, radius_m, path, rows, place)
    found += [(s, _OBJECT, r, o) for s, r, o in zip(step.tolist(), hit_rows.tolist(), obj.tolist())]
    crash_step, crash_row = np.nonzero(path.impact_mps[:, rows] > CRASH_SPEED_MPS)
    found += [(s, _GROUND, r, -1) for s, r in zip(crash_step.tolist(), rows[crash_row].tolist())]
    if rows.size > 1:
        a, b = pairs if pairs is not None else _candidates(path, rows, 2.0 * float(radius_m[rows].max()))
        member = path.moving[a] & path.moving[b]
        a, b = a[member], b[member]
        if a.size:
            gap = closest_approach_m(path.position, a, b)  # (M, P)
            touch = gap < (radius_m[a] + radius_m[b])[None, :]
            first = np.where(touch.any(axis=0), touch.argmax(axis=0), -1)
            close = first >= 0
            found += [(s, _UAV, i, j) for s, i, j in zip(first[close].tolist(), a[close].tolist(),
                                                         b[close].tolist())]
    return _first_of_each(sorted(found), names, scene)


def _first_of_each(found: list[tuple[int, int, int, int]], names: tuple[str, ...],
                   scene: Scene) -> list[Collision]:
    """Each UAV's first collision; a pair counts unless one of the two collided in an earlier step."""
    when: dict[int, int] = {}
    out: list[Collision] = []
    for s, order, row, other in found:
        if order == _UAV:
            if when.get(row, s) < s or when.get(other, s) < s:
                continue
            for me, them in ((row, other), (other, row)):
                if me not in when:
                    when[me] = s
                    out.append(Collision(me, names[them], s))
        elif row not in when:
            when[row] = s
            out.append(Collision(row, scene.objects[other].name if order == _OBJECT else "ground", s))
    return out


def _object_hits(scene: Scene, radius_m: np.ndarray, path: Path, rows: np.ndarray,
                 place: Callable[[int], None] | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(step, object, row) of the first object each of `rows` hits in the period, if any."""
    none = np.zeros(0, np.int64)
    if not scene.objects:
        return none, none, none
    m, k = path.steps, rows.size
    inflate = float(radius_m.max())
    if place is None:  # one batch: every step's segment of every row
        start = path.position[:-1, rows].reshape(m * k, 3)
        end = path.position[1:, rows].reshape(m * k, 3)
        hits = scene.swept_hits(start, end).reshape(m, k)
        # a segment that starts inside an (inflated) object is not reported by the ray test
        missed = (hits < 0).all(axis=0)
        hits[m - 1, missed] = scene.inside(path.position[m, rows[missed]], inflate)
    else:  # the objects move: each step sees them where they are at its end
        hits = np.empty((m, k), np.int64)
        for s in range(m):
            place(s)
            hits[s] = scene.swept_hits(path.position[s, rows], path.position[s + 1, rows])
            missed = hits[s] < 0
            hits[s, missed] = scene.inside(path.position[s + 1, rows[missed]], inflate)
    hit = hits >= 0
    any_hit = hit.any(axis=0)
    step = hit.argmax(axis=0)[any_hit]
    cols = np.flatnonzero(any_hit)
    return step, hits[step, cols], rows[cols]


def closest_approach_m(position: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(M, P) metres: the least distance between rows a[p] and b[p] during each step of a path.

    position: (M + 1, N, 3) metres, the path's positions; within a step both move in straight lines.
    """
    rel = position[:, a] - position[:, b]  # (M + 1, P, 3)
    start, move = rel[:-1], rel[1:] - rel[:-1]
    moved_sq = np.einsum("mpi,mpi->mp", move, move)
    along = -np.einsum("mpi,mpi->mp", start, move)
    t = np.clip(np.divide(along, moved_sq, out=np.zeros_like(along), where=moved_sq > 0), 0.0, 1.0)
    nearest = start + t[..., None] * move
    return np.sqrt(np.einsum("mpi,mpi->mp", nearest, nearest))


def _candidates(path: Path, rows: np.ndarray, contact_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of `rows` that can come within `contact_m` during the period (a query at its start)."""
    travel = np.sqrt(np.einsum("mni,mni->mn", path.position - path.position[0], path.position - path.position[0]))
    reach = contact_m + 2.0 * float(travel[:, rows].max())
    near = Neighbours.query(path.position[0], rows, reach)
    return near.a, near.b
