"""Generated scenarios: the paper's third scenario (random starts and targets, one altitude)."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from utsim.errors import UtsimError
from utsim.scenario.actions import Move, SetSpeed
from utsim.scenario.catalogue import BUILTIN
from utsim.scenario.model import Area, Scenario, Source, Uav

GENERATED = Source("<generated>", None)


def _spread_points(rng: np.random.Generator, n: int, half_m: float, min_gap_m: float) -> np.ndarray:
    """(n, 2) points uniform in the square, redrawn until no two are closer than `min_gap_m`."""
    points = rng.uniform(-half_m, half_m, size=(n, 2))
    for _ in range(100):
        pairs = cKDTree(points).query_pairs(min_gap_m, output_type="ndarray")
        if pairs.size == 0:
            return points
        redo = np.unique(pairs[:, 1])
        points[redo] = rng.uniform(-half_m, half_m, size=(redo.size, 2))
    raise UtsimError(f"cannot place {n} UAVs {min_gap_m} m apart in a {2 * half_m:g} m square")


def random_scenario(uavs: int, area_m: float = 1000.0, altitude_m: float = 50.0, seed: int = 0,
                    speed_mps: float = 5.0, period_s: float = 1.0) -> Scenario:
    """N UAVs with random start and target in an `area_m` square centred on the origin, all at one altitude.

    No avoidance: UAVs whose paths cross at the same time collide, as in the paper's third scenario.
    """
    if uavs < 1:
        raise UtsimError("--uavs must be at least 1")
    if area_m <= 0 or altitude_m <= 0:
        raise UtsimError("--area and --altitude must be positive")
    area_m, altitude_m, speed_mps, period_s = float(area_m), float(altitude_m), float(speed_mps), float(period_s)
    rng = np.random.default_rng(seed)
    half = area_m / 2
    gap = 2 * BUILTIN.radius_m + 0.5
    starts = _spread_points(rng, uavs, half, gap)
    targets = rng.uniform(-half, half, size=(uavs, 2))
    fleet = []
    for i in range(uavs):
        x, y = (round(float(v), 2) for v in starts[i])
        tx, ty = (round(float(v), 2) for v in targets[i])
        move = f"move x{tx:g} y{altitude_m:g} z{ty:g}"
        actions = (SetSpeed(f"setSpeed {speed_mps:g}", GENERATED, speed_mps),
                   Move(move, GENERATED, (tx, ty, altitude_m)))
        fleet.append(Uav(id=i + 1, name=f"uav {i + 1}", type=BUILTIN, position=(x, y, altitude_m),
                         rotation_deg=(0.0, 0.0, 0.0), actions=actions, source=GENERATED))
    margin = 10.0
    top = max(altitude_m * 2, altitude_m + 50)
    area = Area((-half - margin, -half - margin, 0.0), (half + margin, half + margin, top))
    name = f"random-{uavs}-{seed}"
    return Scenario(path=f"{name}.xml", name=name, uavs=tuple(fleet), objects=(), periodic_period_s=period_s,
                    seed=seed, area=area, uav_types=(BUILTIN,))


def density_area_m(uavs: int, per_km2: float = 1500.0) -> float:
    """Side of the square that holds `uavs` at the paper's third-scenario density."""
    return math.sqrt(uavs / per_km2) * 1000.0
