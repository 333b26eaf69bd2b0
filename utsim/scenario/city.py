"""A generated city of deliveries under U-space: the scenario of scenarios/uspace/ (`utsim generate city`).

A square city `area_m` across of `blocks` x `blocks` city blocks, one building on each (a box
20 to 55 m high, random), streets between them. Airspace: a no-fly circle around the hospital
(a block north-west of the centre) and a larger one over the airport (south-east, where no
building stands), four altitude layers by heading from 60 to 100 m (assigned: every leg cruises
in its heading's layer, above every roof), two corridors along the central avenues, and a
U-space service with authorisation required (docs/uspace.md).

Delivery k waits on a random point of a street (a shop) until a random time within
`departures_s`, takes off, flies to another random street point at least MIN_TRIP_M away
(around a no-fly zone in its way, by a waypoint beside it), descends to 10 m and lands there:
origins and destinations spread over the city, as in Metropolis 2's random
origin-destination pairs. Every random draw comes from `seed`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from utsim.errors import UtsimError
from utsim.scenario.actions import Action, Land, Move, SetSpeed, TakeOff, Wait
from utsim.scenario.catalogue import BUILTIN
from utsim.scenario.model import Airspace, Area, Corridor, Layer, PassiveObject, Scenario, Uav, Uspace, Zone
from utsim.scenario.values import Source

GENERATED = Source("<generated city>", None)
MIN_TRIP_M = 300.0
GAP_M = 10.0
"""The least distance between two of the origins and destinations."""
TAKEOFF_M = 30.0
DROP_M = 10.0
DETOUR_MARGIN_M = 40.0
"""How far outside a no-fly circle a detour's waypoint lies (beyond the zone's radius)."""
RULES = Uspace(buffer_m=15.0, vertical_buffer_m=4.0, time_buffer_s=5.0, max_delay_s=900.0, piece_s=5.0,
               source=GENERATED)
"""The city's U-space rules: buffers that keep the layers (10 m apart) apart, 5 s pieces and time buffers."""
LAYERS = ((60.0, 70.0, 0.0, 90.0), (70.0, 80.0, 90.0, 180.0), (80.0, 90.0, 180.0, 270.0), (90.0, 100.0, 270.0, 360.0))
"""(floor, ceiling, from heading, to heading): the four quadrants of heading, 10 m apart."""


def city_scenario(deliveries: int, seed: int = 0, area_m: float = 2000.0, blocks: int = 8,
                  departures_s: float = 600.0, speed_mps: float = 10.0) -> Scenario:
    if deliveries < 1:
        raise UtsimError("--deliveries must be at least 1")
    if blocks < 4:
        raise UtsimError(f"--blocks {blocks}: a city of fewer than 4 x 4 blocks has no room for its airspace")
    if speed_mps > BUILTIN.max_speed_mps:
        raise UtsimError(f"--cruise {speed_mps:g}: {BUILTIN.name} flies at most {BUILTIN.max_speed_mps:g} m/s")
    if area_m < 400 or departures_s < 0:
        raise UtsimError("--area must be at least 400 m and --departures not negative")
    rng = np.random.default_rng(seed)
    half, pitch = area_m / 2, area_m / blocks
    hospital = _block_centre(-0.25 * area_m, 0.25 * area_m, pitch, half)
    airport = (0.3 * area_m, -0.3 * area_m)
    airport_r, hospital_r = 0.12 * area_m, 0.6 * pitch
    zones = (Zone("hospital", "no-fly", 0.0, 150.0, centre=hospital, radius_m=hospital_r, source=GENERATED),
             Zone("airport", "no-fly", 0.0, 150.0, centre=airport, radius_m=airport_r, source=GENERATED))
    objects = _buildings(rng, blocks, pitch, half, hospital, airport, airport_r)
    fleet = []
    taken = _Taken()
    for k in range(deliveries):
        start = _street_point(rng, blocks, pitch, half, zones, taken.free)
        taken.add(start)
        goal = _street_point(rng, blocks, pitch, half, zones,
                             lambda p: taken.free(p) and bool(np.hypot(*(p - start)) >= MIN_TRIP_M)
                             and _clear(start, _around(start, p, zones), zones))
        taken.add(goal)
        route = _around(start, goal, zones)
        leave = round(float(rng.uniform(0.0, departures_s)), 1)
        actions: list[Action] = [SetSpeed(f"setSpeed {speed_mps:g}", GENERATED, speed_mps)]
        if leave > 0:
            actions.append(Wait(f"wait {leave:g}", GENERATED, leave))
        actions.append(TakeOff(f"takeoff {TAKEOFF_M:g}", GENERATED, TAKEOFF_M))
        for x, y in route[:-1]:
            actions.append(_move(x, y, LAYERS[0][0]))
        actions += [_move(*route[-1], DROP_M), Land("land", GENERATED)]
        fleet.append(Uav(id=k + 1, name=f"delivery {k + 1}", type=BUILTIN,
                         position=(float(start[0]), float(start[1]), 0.0), rotation_deg=(0.0, 0.0, 0.0),
                         actions=tuple(actions), source=GENERATED))
    layers = tuple(Layer(f, c, a, b, GENERATED) for f, c, a, b in LAYERS)
    corridors = (Corridor("north-south", ((0.0, -half + pitch), (0.0, half - pitch)), 40.0, 100.0, 120.0, "both",
                          GENERATED),
                 Corridor("east-west", ((-half + pitch, 0.0), (half - pitch, 0.0)), 40.0, 100.0, 120.0, "both",
                          GENERATED))
    airspace = Airspace(zones, layers, corridors, assign_layers=True, remote_id=False, uspace=RULES)
    name = f"city-{deliveries}-{seed}"
    return Scenario(path=f"{name}.xml", name=name, uavs=tuple(fleet), objects=objects, periodic_period_s=1.0,
                    seed=seed, airspace=airspace, area=Area((-half - 50, -half - 50, 0.0), (half + 50, half + 50, 150.0)),
                    uav_types=(BUILTIN,))


def _move(x: float, y: float, z: float) -> Move:
    # the file's horizontal plane is x, z (y up); world y is the file's z
    return Move(f"move x{x:g} y{z:g} z{y:g}", GENERATED, (x, y, z))


def _block_centre(x: float, y: float, pitch: float, half: float) -> tuple[float, float]:
    """The centre of the block holding (x, y)."""
    i, j = math.floor((x + half) / pitch), math.floor((y + half) / pitch)
    return (-half + (i + 0.5) * pitch, -half + (j + 0.5) * pitch)


def _buildings(rng: np.random.Generator, blocks: int, pitch: float, half: float, hospital: tuple[float, float],
               airport: tuple[float, float], airport_r: float) -> tuple[PassiveObject, ...]:
    side = 0.65 * pitch
    out = []
    for i in range(blocks):
        for j in range(blocks):
            cx, cy = -half + (i + 0.5) * pitch, -half + (j + 0.5) * pitch
            if math.dist((cx, cy), airport) < airport_r + pitch / 2:
                continue  # the airfield
            height = 40.0 if (cx, cy) == hospital else round(float(rng.uniform(20.0, 55.0)), 1)
            name = "hospital" if (cx, cy) == hospital else f"block {i}-{j}"
            out.append(PassiveObject(name, "Cube", (round(cx, 2), round(cy, 2), height / 2), (side / 2, side / 2,
                                                                                            height / 2),
                                     (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), GENERATED))
    return tuple(out)


class _Taken:
    """Every origin and destination so far, by GAP_M cell: a new one keeps GAP_M from each (nobody takes off
    beside another or lands on a UAV waiting)."""

    def __init__(self) -> None:
        self.cells: dict[tuple[int, int], list[np.ndarray]] = {}

    def free(self, p: np.ndarray) -> bool:
        i, j = int(p[0] // GAP_M), int(p[1] // GAP_M)
        return all(np.hypot(*(q - p)) >= GAP_M for di in (-1, 0, 1) for dj in (-1, 0, 1)
                   for q in self.cells.get((i + di, j + dj), ()))

    def add(self, p: np.ndarray) -> None:
        self.cells.setdefault((int(p[0] // GAP_M), int(p[1] // GAP_M)), []).append(p)


def _street_point(rng: np.random.Generator, blocks: int, pitch: float, half: float, zones: tuple[Zone, ...],
                  fits: Callable[[np.ndarray], bool]) -> np.ndarray:
    """A random point of a street (between two blocks, across its width), outside the no-fly zones, that `fits`."""
    for _ in range(1000):
        along = float(rng.uniform(-half + pitch / 2, half - pitch / 2))
        street = -half + int(rng.integers(1, blocks)) * pitch + float(rng.uniform(-0.15, 0.15)) * pitch
        x, y = (along, street) if rng.random() < 0.5 else (street, along)
        point = np.array([round(x, 2), round(y, 2)])
        near_zone = any(math.dist((x, y), z.centre or (0, 0)) < z.radius_m + DETOUR_MARGIN_M for z in zones)
        if not near_zone and fits(point):
            return point
    raise UtsimError("no room for the deliveries in the city's streets: give a larger --area or fewer --uavs")


def _clear(start: np.ndarray, route: list[tuple[float, float]], zones: tuple[Zone, ...]) -> bool:
    """Whether every leg of `route` from `start` keeps half DETOUR_MARGIN_M outside every no-fly circle (a fence
    that predicts its braking never stops a UAV flying it)."""
    points = np.array([start, *route], float)
    for zone in zones:
        centre = np.asarray(zone.centre, float)
        for a, b in zip(points[:-1], points[1:]):
            d = b - a
            t = float(np.clip((centre - a) @ d / max(float(d @ d), 1e-9), 0.0, 1.0))
            if np.linalg.norm(a + t * d - centre) < zone.radius_m + DETOUR_MARGIN_M / 2:
                return False
    return True


def _around(start: np.ndarray, goal: np.ndarray, zones: tuple[Zone, ...]) -> list[tuple[float, float]]:
    """Waypoints from `start` to `goal` (its last), with one beside each no-fly circle the straight line crosses."""
    points = [start, goal]
    for zone in zones:
        centre, reach = np.asarray(zone.centre, float), zone.radius_m + DETOUR_MARGIN_M
        legs = []
        for a, b in zip(points[:-1], points[1:]):
            d = b - a
            t = float(np.clip((centre - a) @ d / max(float(d @ d), 1e-9), 0.0, 1.0))
            nearest = a + t * d
            gap = float(np.linalg.norm(nearest - centre))
            if gap >= reach or t in (0.0, 1.0):
                legs.append(a)
                continue
            away = (nearest - centre) / gap if gap > 1e-6 else np.array([-d[1], d[0]]) / np.linalg.norm(d)
            legs += [a, centre + away * reach * math.sqrt(2.0)]  # the corner of the square around the circle
        points = [*legs, points[-1]]
    return [(round(float(p[0]), 2), round(float(p[1]), 2)) for p in points[1:]]
