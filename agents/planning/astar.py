"""`astar`: A* over an occupancy grid of the scenario's static obstacles, then line-of-sight shortcuts.

The grid covers the start, the goal and the obstacles near them (padded), over x, y; a
cell is occupied when an obstacle, inflated by the clearance (UAV radius + ``margin_m``),
reaches into the flight band between the start's and the goal's heights. A* runs
8-connected with the octile-distance heuristic; the cell path is then shortened to the
few corners between which the straight line stays clear, so the answer is a short
waypoint list. Heights are interpolated along the path from the start's to the goal's.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

import numpy as np

from agents.errors import AgentError
from agents.planning.grid import Grid, Inflated, blocked, inflate, segment_blocked
from utsim.scenario.model import PassiveObject

SQRT2 = math.sqrt(2.0)
NEIGHBOURS = ((1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0),
              (1, 1, SQRT2), (1, -1, SQRT2), (-1, 1, SQRT2), (-1, -1, SQRT2))


class PlanningError(AgentError):
    """No path: the goal is inside an obstacle or walled in."""


class AStar:
    """The A* planner (callable as the Planner protocol says)."""

    def __init__(self, cell_m: float = 1.0, margin_m: float = 2.0, padding_m: float = 20.0,
                 max_cells: int = 160_000) -> None:
        if cell_m <= 0 or margin_m < 0 or padding_m < 0 or max_cells < 4:
            raise ValueError("astar: cell_m must be positive, margin_m and padding_m not negative")
        self.cell_m, self.margin_m, self.padding_m, self.max_cells = float(cell_m), float(margin_m), \
            float(padding_m), int(max_cells)

    def __call__(self, start: np.ndarray, goal: np.ndarray, obstacles: Sequence[PassiveObject],
                 clearance_m: float) -> np.ndarray:
        start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
        inflated = inflate(obstacles, clearance_m)
        step = max(min(self.cell_m, clearance_m) / 2, 0.1)
        if not segment_blocked(inflated, start, goal, step):
            return goal[None, :].copy()
        if blocked(inflated, goal[None, :])[0]:
            raise PlanningError(f"the goal {np.round(goal, 2).tolist()} is within {clearance_m:g} m of an obstacle")
        z_low, z_high = min(start[2], goal[2]), max(start[2], goal[2])
        near = [o for o in inflated if _overlaps_band(o, z_low, z_high)]
        low = np.minimum(start[:2], goal[:2]) - self.padding_m
        high = np.maximum(start[:2], goal[:2]) + self.padding_m
        for o in near:
            lo, hi = o.bounds()
            if np.all(lo[:2] <= high) and np.all(hi[:2] >= low):
                low, high = np.minimum(low, lo[:2] - 2 * self.cell_m), np.maximum(high, hi[:2] + 2 * self.cell_m)
        grid = Grid.build(near, low, high, z_low, z_high, self.cell_m, self.max_cells)
        cells = _search(grid, grid.cell(start), grid.cell(goal))
        if cells is None:
            raise PlanningError(f"no path from {np.round(start, 2).tolist()} to {np.round(goal, 2).tolist()} "
                                f"clear of the obstacles by {clearance_m:g} m")
        points = [start] + [np.array([*grid.centre(i, j), 0.0]) for i, j in cells[1:-1]] + [goal]
        total = np.cumsum([0.0] + [float(np.linalg.norm(b[:2] - a[:2])) for a, b in zip(points, points[1:])])
        for k in range(1, len(points) - 1):
            points[k][2] = start[2] + (goal[2] - start[2]) * (total[k] / max(total[-1], 1e-9))
        return np.array(_shortcut(near, points, step)[1:])


def _overlaps_band(o: Inflated, z_low: float, z_high: float) -> bool:
    lo, hi = o.bounds()
    return bool(lo[2] <= z_high and hi[2] >= z_low)


def _search(grid: Grid, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]] | None:
    """Cells from start to goal (both included) avoiding occupied ones (the start's own cell may be)."""
    occupied = grid.occupied
    nx, ny = grid.shape
    gi, gj = goal

    def h(i: int, j: int) -> float:
        di, dj = abs(i - gi), abs(j - gj)
        return (di + dj) + (SQRT2 - 2) * min(di, dj)

    cost = {start: 0.0}
    came: dict[tuple[int, int], tuple[int, int]] = {}
    frontier = [(h(*start), 0.0, start)]
    closed: set[tuple[int, int]] = set()
    while frontier:
        _, g, here = heapq.heappop(frontier)
        if here in closed:
            continue
        if here == goal:
            path = [here]
            while path[-1] in came:
                path.append(came[path[-1]])
            return path[::-1]
        closed.add(here)
        i, j = here
        for di, dj, step in NEIGHBOURS:
            ni, nj = i + di, j + dj
            if not (0 <= ni < nx and 0 <= nj < ny) or occupied[ni, nj] or (ni, nj) in closed:
                continue
            if di and dj and (occupied[i + di, j] or occupied[i, j + dj]):
                continue  # no corner cutting
            ng = g + step
            if ng < cost.get((ni, nj), math.inf):
                cost[(ni, nj)] = ng
                came[(ni, nj)] = here
                heapq.heappush(frontier, (ng + h(ni, nj), ng, (ni, nj)))
    return None


def _shortcut(inflated: Sequence[Inflated], points: list[np.ndarray], step_m: float) -> list[np.ndarray]:
    """Greedy line of sight: from each kept point, jump to the farthest point still in straight view."""
    out = [points[0]]
    k = 0
    while k < len(points) - 1:
        far = len(points) - 1
        while far > k + 1 and segment_blocked(inflated, points[k], points[far], step_m):
            far -= 1
        out.append(points[far])
        k = far
    return out
