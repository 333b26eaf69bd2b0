"""Generated scenarios: the paper's third scenario (random starts and targets, one altitude).

`random_scenario` is the scenario for any UAV type; `paper3_scenario` is it as the paper ran
it, with `paper3_type`: a UAV whose collision size was calibrated so that the paper's two
stated points come out (half of 200 UAVs collided, slightly under 600 of 750), by the
procedure in benchmarks/paper3.py (docs/paper3.md has its figures and residuals).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.spatial import KDTree

from utsim.errors import UtsimError
from utsim.scenario.actions import Move, SetSpeed
from utsim.scenario.catalogue import BUILTIN
from utsim.scenario.model import Area, Scenario, Uav, UavType
from utsim.scenario.values import Source

GENERATED = Source("<generated>", None)

START_CLEARANCE_M = 0.5
"""Least gap between two UAVs' collision spheres at their starts."""

PAPER3_UAV_SIZE_M = 2.88
"""Across (twice the collision radius) of the paper's third-scenario UAV, as calibrated (docs/paper3.md)."""
PAPER3_AREA_M = 1000.0
PAPER3_FLEETS = (20, 40, 60, 80, 100, 150, 200, 300, 400, 500, 750, 1000, 1500)
"""The fleet sizes the paper ran."""
PAPER3_POINTS = {200: 50.0, 750: 78.0}
"""Collided percentage the paper's text states: "half" of 200; "slightly less than 600" of 750."""


def sized(uav_type: UavType, size_m: float, name: str | None = None) -> UavType:
    """`uav_type` `size_m` across (its collision sphere's diameter), named `name` (default: NAME-SIZEm)."""
    if not size_m > 0:
        raise UtsimError(f"--uav-size must be positive, got {size_m:g}")
    return uav_type.overridden({"radius_m": size_m / 2, "name": name or f"{uav_type.name}-{size_m:g}m"})


def paper3_type(size_m: float = PAPER3_UAV_SIZE_M) -> UavType:
    """The third scenario's UAV: basicDrone `size_m` across, processing messages within its sensing range.

    The paper's communication model has each UAV process the messages broadcast within its
    R_sensing; basicDrone's processing radius is unlimited (everything within the sender's
    transmit range).
    """
    return sized(BUILTIN, size_m, "paper3Drone").overridden({"processing_radius_m": BUILTIN.sensing_range_m})


def _spread_points(rng: np.random.Generator, n: int, half_m: float, min_gap_m: float) -> np.ndarray:
    """(n, 2) points uniform in the square, redrawn until no two are closer than `min_gap_m`."""
    points = rng.uniform(-half_m, half_m, size=(n, 2))
    for _ in range(100):
        pairs = KDTree(points).query_pairs(min_gap_m, output_type="ndarray")
        if pairs.size == 0:
            return points
        redo = np.unique(pairs[:, 1])
        points[redo] = rng.uniform(-half_m, half_m, size=(redo.size, 2))
    raise UtsimError(f"cannot place {n} UAVs {min_gap_m} m apart in a {2 * half_m:g} m square")


def random_scenario(uavs: int, area_m: float = 1000.0, altitude_m: float = 50.0, seed: int = 0,
                    speed_mps: float = 5.0, period_s: float = 1.0, uav_type: UavType = BUILTIN) -> Scenario:
    """N UAVs of `uav_type` with random start and target in an `area_m` square centred on the origin,
    all at one altitude, starts at least START_CLEARANCE_M apart (between their collision spheres).

    No avoidance: UAVs whose paths cross at the same time collide, as in the paper's third scenario.
    """
    if uavs < 1:
        raise UtsimError("--uavs must be at least 1")
    if area_m <= 0 or altitude_m <= 0:
        raise UtsimError("--area and --altitude must be positive")
    if altitude_m > uav_type.max_elevation_m:
        raise UtsimError(f"--altitude {altitude_m:g}: {uav_type.name} flies at most {uav_type.max_elevation_m:g} m high")
    if speed_mps > uav_type.max_speed_mps:
        raise UtsimError(f"--cruise {speed_mps:g}: {uav_type.name} flies at most {uav_type.max_speed_mps:g} m/s")
    area_m, altitude_m, speed_mps, period_s = float(area_m), float(altitude_m), float(speed_mps), float(period_s)
    rng = np.random.default_rng(seed)
    half = area_m / 2
    gap = 2 * uav_type.radius_m + START_CLEARANCE_M
    starts = _spread_points(rng, uavs, half, gap)
    targets = rng.uniform(-half, half, size=(uavs, 2))
    fleet = []
    for i in range(uavs):
        x, y = (round(float(v), 2) for v in starts[i])
        tx, ty = (round(float(v), 2) for v in targets[i])
        move = f"move x{tx:g} y{altitude_m:g} z{ty:g}"
        actions = (SetSpeed(f"setSpeed {speed_mps:g}", GENERATED, speed_mps),
                   Move(move, GENERATED, (tx, ty, altitude_m)))
        fleet.append(Uav(id=i + 1, name=f"uav {i + 1}", type=uav_type, position=(x, y, altitude_m),
                         rotation_deg=(0.0, 0.0, 0.0), actions=actions, source=GENERATED))
    margin = 10.0
    top = max(altitude_m * 2, altitude_m + 50)
    area = Area((-half - margin, -half - margin, 0.0), (half + margin, half + margin, top))
    name = f"random-{uavs}-{seed}"
    return Scenario(path=f"{name}.xml", name=name, uavs=tuple(fleet), objects=(), periodic_period_s=period_s,
                    seed=seed, area=area, uav_types=(uav_type,))


def paper3_scenario(uavs: int, seed: int = 0, size_m: float = PAPER3_UAV_SIZE_M,
                    area_m: float = PAPER3_AREA_M) -> Scenario:
    """The paper's third scenario: `uavs` paper3 UAVs in a 1 km square at 50 m, 5 m/s, periodic messages at 1 Hz."""
    name = f"paper3-{uavs}-{seed}"
    return replace(random_scenario(uavs, area_m, 50.0, seed, uav_type=paper3_type(size_m)),
                   path=f"{name}.xml", name=name)


def density_area_m(uavs: int, per_km2: float = 1500.0) -> float:
    """Side of the square that holds `uavs` at the paper's third-scenario density."""
    return math.sqrt(uavs / per_km2) * 1000.0
