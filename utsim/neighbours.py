"""Pairs of UAVs near each other, kept across ticks: the world's collisions and sensing, the agents' status checks.

The pairs come from a neighbour list (a Verlet list, as molecular dynamics keeps one):
one k-d tree query finds every pair within the radius plus a skin, and later ticks only
measure those candidates, until some UAV has moved more than half the skin since the
query. No pair can close the skin in between, so the pairs of every tick are exactly
those a fresh query would find.

The world needs two radii a control period: contact (collisions along the period's path,
before the frame goes out) and sensing (at the frame, after it is out, while the agents
work on it). The candidates that were within contact plus skin at the query are kept
apart, so the contacts of a period measure only those few pairs and the sensing pairs
can wait. The list holds for a whole period when no UAV strays more than half the skin
from where it was at the query at any step of the period's path.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import KDTree

from utsim.spatial import FAST_TREE, row_norm

_NO_PAIRS = np.zeros(0, np.int64)


class Neighbours:
    """The pairs (a, b), a < b, of a tick's rows closer than `radius_m`, and their distances."""

    def __init__(self, a: np.ndarray, b: np.ndarray, distance_m: np.ndarray, radius_m: float) -> None:
        self.a, self.b, self.distance_m, self.radius_m = a, b, distance_m, radius_m

    @classmethod
    def query(cls, position: np.ndarray, rows: np.ndarray, radius_m: float) -> Neighbours:
        """All pairs of `rows` closer than `radius_m` at `position` ((N, 3) metres), from one k-d tree query."""
        a, b = _pairs(position, rows, radius_m)
        return cls(a, b, _distance(position, a, b), radius_m)

    def within(self, radius_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(a rows, b rows, distances) of the pairs closer than `radius_m` (at most the query radius)."""
        if radius_m > self.radius_m + 1e-9:
            raise ValueError(f"asked for pairs within {radius_m} m of a {self.radius_m} m query")
        close = self.distance_m <= radius_m
        return self.a[close], self.b[close], self.distance_m[close]


class NeighbourList:
    """The tick's `Neighbours` within `radius_m`, and the candidates of closer bands, kept across ticks.

    `skin_m`: how much farther than the radius the candidates reach. A wider skin means
    fewer queries and more candidates to measure each tick. `contact_m` and each of `bands_m`
    (each at most the radius) is a band whose candidates are kept apart at each query, for
    `band_candidates` along a period's path: the world's collisions (contact) and its safety
    metrics (the separation reach) share the one query, and the test of whether the list still
    holds for a path is made once per path.
    """

    def __init__(self, radius_m: float, skin_m: float, contact_m: float = 0.0, bands_m: tuple[float, ...] = ()) -> None:
        if skin_m <= 0:
            raise ValueError(f"neighbour list skin must be positive, got {skin_m} m")
        for band in (contact_m, *bands_m):
            if band > radius_m:
                raise ValueError(f"band {band} m is beyond the list's radius {radius_m} m")
        self.radius_m = radius_m
        self.skin_m = skin_m
        self.contact_m = contact_m
        self.queries = 0
        """k-d tree queries made so far."""
        self._at: np.ndarray | None = None
        """(N, 3) positions when the candidates were found."""
        self._a = self._b = _NO_PAIRS
        self._bands: dict[float, tuple[np.ndarray, np.ndarray]] = {r: (_NO_PAIRS, _NO_PAIRS)
                                                                   for r in (contact_m, *bands_m) if r > 0}
        """Per band radius: the candidates within it plus the skin when they were found: the only ones that can
        come within it before the next query."""
        self._checked: tuple[np.ndarray, float] | None = None
        """The last path tested against the skin, and how far its farthest UAV strayed (inf: not known)."""

    def pairs(self, position: np.ndarray, rows: np.ndarray) -> Neighbours:
        """The pairs of `rows` closer than `radius_m` at `position` ((N, 3) metres)."""
        if rows.size < 2 or self.radius_m <= 0:
            return Neighbours(_NO_PAIRS, _NO_PAIRS, np.zeros(0), self.radius_m)
        self._refresh(position)
        return _measured(position, rows, self._a, self._b, self.radius_m)

    def contact_candidates(self, path: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(a, b): every pair of `rows` that can come within `contact_m` anywhere along `path`."""
        return self.band_candidates(path, rows, self.contact_m)

    def band_candidates(self, path: np.ndarray, rows: np.ndarray, band_m: float) -> tuple[np.ndarray, np.ndarray]:
        """(a, b) in (a, b) order: every pair of `rows` that can come within `band_m` (a band of the list)
        anywhere along `path`.

        path: (M + 1, N, 3) metres, the positions at the start of a period and after each of its steps; a
        new array each period (the test of the skin is kept for the path last given, by identity).
        """
        if rows.size < 2 or band_m <= 0:
            return _NO_PAIRS, _NO_PAIRS
        if band_m not in self._bands:
            raise ValueError(f"{band_m} m is not a band of this neighbour list ({sorted(self._bands)})")
        if self._strays(path):
            self._refresh(path[0], force=True)
            self._checked = None
            if self._strays(path):  # faster than the skin allows: an exact query over the period's travel
                moved = np.sqrt(np.einsum("mni,mni->mn", path - path[0], path - path[0])).max()
                return _pairs(path[0], rows, band_m + 2.0 * float(moved))
        a, b = self._bands[band_m]
        member = np.zeros(path.shape[1], bool)
        member[rows] = True
        both = member[a] & member[b]
        return a[both], b[both]

    def _strays(self, path: np.ndarray) -> bool:
        """Whether some UAV is more than half the skin from where the list was built, at some point of `path`
        (worked out once per path and list)."""
        if self._at is None or self._at.shape != path.shape[1:]:
            return True
        if self._checked is None or self._checked[0] is not path:
            moved = path - self._at[None]
            self._checked = (path, float(np.einsum("mni,mni->mn", moved, moved).max()))
        return self._checked[1] > (0.5 * self.skin_m) ** 2

    def _refresh(self, position: np.ndarray, force: bool = False) -> None:
        if not force and not self._stale(position):
            return
        self._at = position.copy()
        self._checked = None
        self._a, self._b = _pairs(position, np.arange(len(position)), self.radius_m + self.skin_m)
        self.queries += 1
        # neither end moves more than half the skin before the next query: a pair within a band then was
        # within the band plus the skin now (with a margin for rounding)
        distance = _distance(position, self._a, self._b)
        for band in self._bands:
            near = distance <= band + self.skin_m + 1e-6
            self._bands[band] = (self._a[near], self._b[near])

    def _stale(self, position: np.ndarray) -> bool:
        if self._at is None or self._at.shape != position.shape:
            return True
        moved_sq = np.einsum("ij,ij->i", position - self._at, position - self._at)
        return bool(moved_sq.max() > (0.5 * self.skin_m) ** 2)


def _measured(position: np.ndarray, rows: np.ndarray, a: np.ndarray, b: np.ndarray, radius_m: float) -> Neighbours:
    """The candidate pairs (a, b) with both ends in `rows` and closer than `radius_m` at `position`."""
    member = np.zeros(len(position), bool)
    member[rows] = True
    both = member[a] & member[b]
    a, b = a[both], b[both]
    d = _distance(position, a, b)
    close = d <= radius_m
    return Neighbours(a[close], b[close], d[close], radius_m)


def _pairs(position: np.ndarray, rows: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Rows (a, b), a < b, of the pairs of `rows` within `radius_m`, ordered by (a, b)."""
    if rows.size < 2 or radius_m <= 0:
        return _NO_PAIRS, _NO_PAIRS
    pairs = KDTree(position[rows], **FAST_TREE).query_pairs(radius_m, output_type="ndarray")
    if not pairs.size:
        return _NO_PAIRS, _NO_PAIRS
    a, b = rows[pairs[:, 0]], rows[pairs[:, 1]]
    a, b = np.minimum(a, b), np.maximum(a, b)
    order = np.lexsort((b, a))
    return a[order], b[order]


def _distance(position: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if not a.size:
        return np.zeros(0)
    return row_norm(position[a] - position[b])
