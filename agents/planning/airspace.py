"""The airspace as a planner sees it: zones to keep out of (or in), corridors to prefer, layers by heading.

A no-fly zone active when the route is planned is an obstacle grown by the clearance, as a
building is (its polygon or circle widened by it, its floor lowered and ceiling raised by
it); a keep-in zone is the opposite: everything outside it, shrunk by the clearance, is
blocked. Restricted zones are left to the U-space service (an authorisation, not a wall).

A corridor is a preferred route: where the path runs inside its footprint (within half its
width of its line) at a height its band holds, and in its direction if it is one-way, each
metre costs CORRIDOR_COST of one elsewhere, and the path takes the middle of its band.

With layers assigned (`<airspace assignLayers="true">`), a leg cruises at the middle of the
layer its heading belongs in: it climbs (or descends) to it where it starts, flies there,
and goes to its target's height where it ends.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from utsim.scenario.airspace import active, layer_for
from utsim.scenario.model import Corridor, Layer, Zone

CORRIDOR_COST = 0.5
"""A metre flown along a corridor costs this much of a metre elsewhere."""


@dataclass(frozen=True)
class AirspaceNow:
    """What a planner is told of the airspace: the zones active when it plans, the corridors and the layers.

    A plug-in planner gets it as the keyword argument `airspace` if its `__call__` takes one
    (docs/avoidance.md).
    """

    zones: tuple[Zone, ...] = ()
    corridors: tuple[Corridor, ...] = ()
    layers: tuple[Layer, ...] = ()
    t_s: float = 0.0

    @classmethod
    def at(cls, zones: Sequence[Zone], corridors: Sequence[Corridor], layers: Sequence[Layer],
           t_s: float) -> AirspaceNow:
        now = np.array([t_s])
        return cls(tuple(z for z in zones if active(z, now)[0]), tuple(corridors), tuple(layers), t_s)


def _edge_distance(polygon: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(K,) metres from each (K, 2) point to the nearest edge of the closed polygon (M, 2)."""
    best = np.full(len(xy), np.inf)
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0)):
        ab = b - a
        t = np.clip(((xy - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        best = np.minimum(best, np.hypot(*(xy - (a + t[:, None] * ab)).T))
    return best


def _inside_polygon(polygon: np.ndarray, xy: np.ndarray) -> np.ndarray:
    x, y = xy[:, 0], xy[:, 1]
    odd = np.zeros(len(xy), bool)
    for (x0, y0), (x1, y1) in zip(polygon, np.roll(polygon, -1, axis=0)):
        if y0 != y1:
            odd ^= ((y0 > y) != (y1 > y)) & (x < x0 + (y - y0) * (x1 - x0) / (y1 - y0))
    return odd


@dataclass(frozen=True)
class ZoneObstacle:
    """A zone as the occupancy grid takes an obstacle (`contains`, `bounds`): a no-fly zone grown by the
    clearance, or what lies outside a keep-in zone shrunk by it."""

    zone: Zone
    clearance_m: float

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(K,) bool: points (K, 3) a route may not pass through."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        z, c, zone = points[:, 2], self.clearance_m, self.zone
        if zone.centre is not None:
            signed = np.hypot(points[:, 0] - zone.centre[0], points[:, 1] - zone.centre[1]) - zone.radius_m
        else:
            polygon = np.asarray(zone.polygon, float)
            distance = _edge_distance(polygon, points[:, :2])
            signed = np.where(_inside_polygon(polygon, points[:, :2]), -distance, distance)
        if zone.kind == "keep-in":  # blocked unless inside by the clearance, within the band by it
            return np.asarray((signed > -c) | (z < zone.floor_m + c) | (z > zone.ceiling_m - c))
        return np.asarray((signed < c) & (z > zone.floor_m - c) & (z < zone.ceiling_m + c))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """World-frame box around what it blocks near it (a keep-in zone: the zone itself)."""
        zone, c = self.zone, self.clearance_m
        if zone.centre is not None:
            low = np.array([zone.centre[0] - zone.radius_m, zone.centre[1] - zone.radius_m])
            high = np.array([zone.centre[0] + zone.radius_m, zone.centre[1] + zone.radius_m])
        else:
            corners = np.asarray(zone.polygon, float)
            low, high = corners.min(axis=0), corners.max(axis=0)
        return np.array([*(low - c), zone.floor_m - c]), np.array([*(high + c), zone.ceiling_m + c])


def zone_obstacles(airspace: AirspaceNow | None, clearance_m: float) -> list[ZoneObstacle]:
    """The active no-fly and keep-in zones as obstacles of a route `clearance_m` wide."""
    if airspace is None:
        return []
    return [ZoneObstacle(z, clearance_m) for z in airspace.zones if z.kind in ("no-fly", "keep-in")]


def corridor_cells(corridors: Sequence[Corridor], centres: np.ndarray, z_low: float,
                   z_high: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For grid cells of (K, 2) centres: which lie in a corridor whose band meets [z_low, z_high], the corridor's
    direction there ((K, 2) unit vector; zero where it is flown both ways) and its band's middle height."""
    inside = np.zeros(len(centres), bool)
    direction = np.zeros((len(centres), 2))
    height = np.full(len(centres), np.nan)
    for corridor in corridors:
        if corridor.ceiling_m < z_low or corridor.floor_m > z_high:
            continue
        points = np.asarray(corridor.points, float)
        for a, b in zip(points[:-1], points[1:]):
            ab = b - a
            t = np.clip(((centres - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
            near = np.hypot(*(centres - (a + t[:, None] * ab)).T) <= corridor.width_m / 2
            new = near & ~inside
            inside |= near
            if corridor.direction == "forward":
                direction[new] = ab / np.hypot(*ab)
            height[new] = 0.5 * (corridor.floor_m + corridor.ceiling_m)
    return inside, direction, height


def layered(start: np.ndarray, goal: np.ndarray, layers: Sequence[Layer]) -> list[np.ndarray] | None:
    """The legs of a flight cruising in its heading's layer: up (or down) at the start, across, to the goal's
    height at the end; None when no layer takes its heading or it goes nowhere across."""
    dx, dy = float(goal[0] - start[0]), float(goal[1] - start[1])
    if math.hypot(dx, dy) < 1.0:
        return None
    layer = layer_for(math.degrees(math.atan2(dx, dy)) % 360.0, layers)
    if layer is None:
        return None
    cruise = 0.5 * (layer.floor_m + layer.ceiling_m)
    return [np.array([start[0], start[1], cruise]), np.array([goal[0], goal[1], cruise]), np.asarray(goal, float)]
