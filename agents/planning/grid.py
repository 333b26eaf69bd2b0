"""Which points are too close to the scenario's static obstacles: the occupancy a planner searches.

An obstacle (box, upright cylinder or sphere, in any orientation) is inflated by a clearance
(the UAV's radius plus a margin). Point tests are vectorized over points; obstacles (few) are
looped over. A 2-D grid cell is occupied when any height of the flight band is inside an
inflated obstacle above it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from utsim.scenario.model import PassiveObject


def rotation_matrix(quat: Sequence[float]) -> np.ndarray:
    """(3, 3) rotation of a unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(q) for q in quat)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@dataclass(frozen=True)
class Inflated:
    """One obstacle grown by `clearance_m`."""

    shape: str
    centre: np.ndarray        # (3,) metres
    rotation: np.ndarray      # (3, 3) object axes in the world frame
    half_extents: np.ndarray  # (3,) metres, not inflated
    clearance_m: float

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(K,) bool: points (K, 3) inside the inflated obstacle."""
        local = (np.asarray(points, dtype=np.float64) - self.centre) @ self.rotation
        h, c = self.half_extents, self.clearance_m
        if self.shape == "Sphere":
            inside: np.ndarray = np.linalg.norm(local, axis=1) <= h[0] + c
        elif self.shape == "Cylinder":
            inside = (np.hypot(local[:, 0], local[:, 1]) <= h[0] + c) & (np.abs(local[:, 2]) <= h[2] + c)
        else:
            inside = np.all(np.abs(local) <= h + c, axis=1)
        return inside

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """World-frame axis-aligned box around the inflated obstacle: (low, high) (3,) metres."""
        reach = np.abs(self.rotation) @ self.half_extents + self.clearance_m
        return self.centre - reach, self.centre + reach


class Blocker(Protocol):
    """What blocks a route: an inflated obstacle, or a zone of the airspace (agents.planning.airspace)."""

    def contains(self, points: np.ndarray) -> np.ndarray: ...
    def bounds(self) -> tuple[np.ndarray, np.ndarray]: ...


def inflate(obstacles: Sequence[PassiveObject], clearance_m: float) -> list[Inflated]:
    """The static obstacles (moving ones are left to sense-and-avoid), inflated."""
    return [Inflated(o.shape, np.array(o.position, dtype=np.float64), rotation_matrix(o.orientation),
                     np.array(o.half_extents, dtype=np.float64), float(clearance_m))
            for o in obstacles if not o.moving]


def blocked(inflated: Sequence[Blocker], points: np.ndarray) -> np.ndarray:
    """(K,) bool: points (K, 3) inside any inflated obstacle."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.zeros(points.shape[0], dtype=bool)
    for obstacle in inflated:
        out |= obstacle.contains(points)
    return out


def segment_blocked(inflated: Sequence[Blocker], a: np.ndarray, b: np.ndarray, step_m: float) -> bool:
    """Whether the straight segment a -> b ((3,) metres) passes through an inflated obstacle."""
    if not inflated:
        return False
    length = float(np.linalg.norm(np.asarray(b) - np.asarray(a)))
    count = max(2, int(math.ceil(length / max(step_m, 1e-3))) + 1)
    t = np.linspace(0.0, 1.0, count)[:, None]
    return bool(blocked(inflated, a + t * (np.asarray(b) - a)).any())


@dataclass(frozen=True)
class Grid:
    """A 2-D occupancy grid over x, y for a flight band of heights."""

    origin: np.ndarray   # (2,) metres: centre of cell (0, 0)
    cell_m: float
    occupied: np.ndarray  # (nx, ny) bool

    @classmethod
    def build(cls, inflated: Sequence[Blocker], low: np.ndarray, high: np.ndarray, z_low: float, z_high: float,
              cell_m: float, max_cells: int) -> Grid:
        """The cells of the box [low, high] (x, y metres), coarsened until at most `max_cells`."""
        size = np.maximum(np.asarray(high, dtype=float) - low, cell_m)
        while np.prod(np.ceil(size / cell_m) + 1) > max_cells:
            cell_m *= 1.5
        nx, ny = (int(v) for v in np.ceil(size / cell_m) + 1)
        xs = low[0] + np.arange(nx) * cell_m
        ys = low[1] + np.arange(ny) * cell_m
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        flat = np.stack([gx.ravel(), gy.ravel()], axis=1)
        heights = np.linspace(z_low, z_high, max(2, int(math.ceil((z_high - z_low) / max(cell_m, 0.5))) + 1))
        occupied = np.zeros(flat.shape[0], dtype=bool)
        for z in heights:
            occupied |= blocked(inflated, np.column_stack([flat, np.full(flat.shape[0], z)]))
        return cls(np.array([low[0], low[1]], dtype=float), float(cell_m), occupied.reshape(nx, ny))

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape

    def cell(self, xy: np.ndarray) -> tuple[int, int]:
        i, j = np.clip(np.rint((np.asarray(xy[:2]) - self.origin) / self.cell_m).astype(int), 0,
                       np.array(self.shape) - 1)
        return int(i), int(j)

    def centre(self, i: int, j: int) -> np.ndarray:
        return self.origin + np.array([i, j]) * self.cell_m
