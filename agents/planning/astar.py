"""`astar`: A* over an occupancy grid of the scenario's static obstacles, then line-of-sight shortcuts.

The grid covers the start, the goal and the obstacles near them (padded), over x, y; a
cell is occupied when an obstacle, inflated by the clearance (UAV radius + ``margin_m``),
reaches into the flight band between the start's and the goal's heights. Given the airspace
(agents.planning.airspace), the active no-fly zones are obstacles too (and what lies outside
a keep-in zone), and a step inside a corridor, its way, costs CORRIDOR_COST of one elsewhere.
A* runs 8-connected with the octile-distance heuristic (scaled by CORRIDOR_COST when there
are corridors, so it stays admissible); the cell path is then shortened to the few corners
between which the straight line stays clear (never across a corridor's entry or exit), so
the answer is a short waypoint list. Heights are interpolated along the path from the
start's to the goal's, but for the corners inside a corridor: the middle of its band.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from agents.errors import AgentError
from agents.planning.airspace import CORRIDOR_COST, AirspaceNow, corridor_cells, zone_obstacles
from agents.planning.grid import Blocker, Grid, blocked, inflate, segment_blocked
from utsim.scenario.model import Corridor, PassiveObject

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
                 clearance_m: float, airspace: AirspaceNow | None = None) -> np.ndarray:
        start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
        inflated: list[Blocker] = [*inflate(obstacles, clearance_m), *zone_obstacles(airspace, clearance_m)]
        corridors = airspace.corridors if airspace is not None else ()
        step = max(min(self.cell_m, clearance_m) / 2, 0.1)
        if not corridors and not segment_blocked(inflated, start, goal, step):
            return goal[None, :].copy()
        if blocked(inflated, goal[None, :])[0]:
            raise PlanningError(f"the goal {np.round(goal, 2).tolist()} is within {clearance_m:g} m of an obstacle "
                                "or a zone it may not enter")
        z_low, z_high = min(start[2], goal[2]), max(start[2], goal[2])
        near = [o for o in inflated if _overlaps_band(o, z_low, z_high)]
        low = np.minimum(start[:2], goal[:2]) - self.padding_m
        high = np.maximum(start[:2], goal[:2]) + self.padding_m
        for o in near:
            lo, hi = o.bounds()
            if np.all(lo[:2] <= high) and np.all(hi[:2] >= low):
                low, high = np.minimum(low, lo[:2] - 2 * self.cell_m), np.maximum(high, hi[:2] + 2 * self.cell_m)
        reach = 0.5 * float(np.linalg.norm(goal[:2] - start[:2]))  # a corridor this near the route may be taken
        for corridor in corridors:
            line = np.asarray(corridor.points, float)
            lo, hi = line.min(axis=0) - corridor.width_m, line.max(axis=0) + corridor.width_m
            near_lo, near_hi = np.minimum(start[:2], goal[:2]) - reach, np.maximum(start[:2], goal[:2]) + reach
            if np.all(lo <= near_hi) and np.all(hi >= near_lo):
                low, high = np.minimum(low, np.maximum(lo, near_lo)), np.maximum(high, np.minimum(hi, near_hi))
        grid = Grid.build(near, low, high, z_low, z_high, self.cell_m, self.max_cells)
        lanes = _Lanes.of(grid, corridors, z_low, z_high)
        if not lanes.any and not segment_blocked(inflated, start, goal, step):
            return goal[None, :].copy()
        cells = _search(grid, grid.cell(start), grid.cell(goal), lanes)
        if cells is None:
            raise PlanningError(f"no path from {np.round(start, 2).tolist()} to {np.round(goal, 2).tolist()} "
                                f"clear of the obstacles by {clearance_m:g} m")
        points = [start] + [np.array([*grid.centre(i, j), 0.0]) for i, j in cells[1:-1]] + [goal]
        in_lane = [False] + [bool(lanes.inside[i, j]) for i, j in cells[1:-1]] + [False]
        total = np.cumsum([0.0] + [float(np.linalg.norm(b[:2] - a[:2])) for a, b in zip(points, points[1:])])
        for k in range(1, len(points) - 1):
            i, j = cells[k]
            points[k][2] = lanes.height[i, j] if in_lane[k] else \
                start[2] + (goal[2] - start[2]) * (total[k] / max(total[-1], 1e-9))
        kept = [points[0]]
        for run in _runs(points, in_lane):  # shortcuts within a stretch in (or out of) corridors, not across one
            kept += _shortcut(near, run, step)[1:]
        return np.array(kept[1:])


@dataclass(frozen=True)
class _Lanes:
    """The grid's corridor cells: in one, its one-way direction (zero: both ways), the middle of its band."""

    inside: np.ndarray      # (nx, ny) bool
    direction: np.ndarray   # (nx, ny, 2)
    height: np.ndarray      # (nx, ny) metres

    @property
    def any(self) -> bool:
        return bool(self.inside.any())

    @classmethod
    def of(cls, grid: Grid, corridors: Sequence[Corridor], z_low: float, z_high: float) -> _Lanes:
        nx, ny = grid.shape
        gi, gj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
        centres = grid.origin + np.stack([gi.ravel(), gj.ravel()], axis=1) * grid.cell_m
        # a corridor is taken whatever the heights of the leg's ends: the route climbs or descends to it
        inside, direction, height = corridor_cells(corridors, centres, -math.inf, math.inf) if corridors else (
            np.zeros(nx * ny, bool), np.zeros((nx * ny, 2)), np.full(nx * ny, np.nan))
        inside &= ~grid.occupied.ravel()
        return cls(inside.reshape(nx, ny), direction.reshape(nx, ny, 2), height.reshape(nx, ny))

    def cost(self, i: int, j: int, ni: int, nj: int, step: float) -> float:
        """A step's cost: CORRIDOR_COST of it from one corridor cell to another, its way."""
        if not (self.inside[i, j] and self.inside[ni, nj]):
            return step
        d = self.direction[ni, nj]
        if (d[0] or d[1]) and d[0] * (ni - i) + d[1] * (nj - j) <= 0:
            return step  # against a one-way corridor: no cheaper than elsewhere
        return step * CORRIDOR_COST


def _runs(points: list[np.ndarray], in_lane: list[bool]) -> list[list[np.ndarray]]:
    """The path cut at its first point in a corridor and its last (each piece starts where the last ended), so
    no shortcut crosses a corridor's edge."""
    runs, current = [], [points[0]]
    for k in range(1, len(points)):
        current.append(points[k])
        entering = k < len(points) - 1 and not in_lane[k - 1] and in_lane[k]
        leaving = k < len(points) - 1 and in_lane[k] and not in_lane[k + 1]
        if (entering or leaving) and len(current) > 1:
            runs.append(current)
            current = [points[k]]
    runs.append(current)
    return runs


def _overlaps_band(o: Blocker, z_low: float, z_high: float) -> bool:
    lo, hi = o.bounds()
    return bool(lo[2] <= z_high and hi[2] >= z_low)


def _search(grid: Grid, start: tuple[int, int], goal: tuple[int, int],
            lanes: _Lanes) -> list[tuple[int, int]] | None:
    """Cells from start to goal (both included) avoiding occupied ones (the start's own cell may be)."""
    occupied = grid.occupied
    nx, ny = grid.shape
    gi, gj = goal
    scale = CORRIDOR_COST if lanes.any else 1.0  # no step costs less than this: the heuristic stays admissible

    def h(i: int, j: int) -> float:
        di, dj = abs(i - gi), abs(j - gj)
        return scale * ((di + dj) + (SQRT2 - 2) * min(di, dj))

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
            ng = g + (lanes.cost(i, j, ni, nj, step) if lanes.any else step)
            if ng < cost.get((ni, nj), math.inf):
                cost[(ni, nj)] = ng
                came[(ni, nj)] = here
                heapq.heappush(frontier, (ng + h(ni, nj), ng, (ni, nj)))
    return None


def _shortcut(inflated: Sequence[Blocker], points: list[np.ndarray], step_m: float) -> list[np.ndarray]:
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
