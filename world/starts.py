"""What a scenario's starts will do at t = 0, for `utsim check` to warn about before a run."""

from __future__ import annotations

import numpy as np
from scipy.spatial import KDTree

from utsim.scenario import Scenario
from world.scene import Scene


def start_warnings(scenario: Scenario) -> list[str]:
    """One line per UAV that will collide at its start: inside an object, or touching another UAV."""
    if not scenario.uavs:
        return []
    position = np.array([u.position for u in scenario.uavs], np.float64)
    radius = np.array([u.type.radius_m for u in scenario.uavs])
    out: list[str] = []
    if scenario.objects:
        scene = Scene(scenario.objects, inflate_m=float(radius.max()))
        try:
            inside = scene.inside(position, float(radius.max()))
        finally:
            scene.close()
        out += [f"{scenario.uavs[row].name} starts inside {scenario.objects[int(inside[row])].name}: "
                "it collides at t=0" for row in np.flatnonzero(inside >= 0)]
    pairs = KDTree(position).query_pairs(2 * float(radius.max()), output_type="ndarray")
    for a, b in pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))].tolist() if pairs.size else []:
        gap = float(np.linalg.norm(position[a] - position[b]))
        if gap < radius[a] + radius[b]:
            out.append(f"{scenario.uavs[a].name} and {scenario.uavs[b].name} start {gap:.2f} m apart, closer than "
                       f"their collision spheres ({radius[a] + radius[b]:g} m): they collide at t=0")
    return out
