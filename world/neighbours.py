"""Pairs of UAVs near each other, found once per tick and shared by collisions and sensing."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from utsim.spatial import FAST_TREE


class Neighbours:
    """All pairs of `rows` closer than `radius_m` at `position`, from one k-d tree query.

    Callers that need a smaller radius filter these pairs (`within`), so a tick builds one
    tree and runs one query whatever asks.
    """

    def __init__(self, position: np.ndarray, rows: np.ndarray, radius_m: float) -> None:
        self.radius_m = radius_m
        if rows.size > 1 and radius_m > 0:
            pairs = cKDTree(position[rows], **FAST_TREE).query_pairs(radius_m, output_type="ndarray")
        else:
            pairs = np.zeros((0, 2), dtype=np.int64)
        self.a = rows[pairs[:, 0]] if pairs.size else np.zeros(0, np.int64)
        self.b = rows[pairs[:, 1]] if pairs.size else np.zeros(0, np.int64)
        self.distance_m = np.linalg.norm(position[self.a] - position[self.b], axis=1) if pairs.size else np.zeros(0)

    def within(self, radius_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(a rows, b rows, distances) of the pairs closer than `radius_m` (at most the query radius)."""
        if radius_m > self.radius_m + 1e-9:
            raise ValueError(f"asked for pairs within {radius_m} m of a {self.radius_m} m query")
        close = self.distance_m <= radius_m
        return self.a[close], self.b[close], self.distance_m[close]
