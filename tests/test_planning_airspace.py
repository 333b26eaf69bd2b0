"""Planning that respects the airspace (agents.planning.airspace): A* around no-fly zones, out of what is
outside a keep-in zone, along corridors (their way), and legs in the layers of their headings.

The geometry: a flight from x = -100 to x = 100 at y = 0, 30 m up. A no-fly square of 40 m
about the origin blocks the straight line; a corridor runs 40 m north of it, parallel, 10 m
wide, 50 to 60 m up; layers take headings 0-180 (eastward) at 30-40 m and 180-360 at 40-50 m.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import PointMassWorld, fly, uav

from agents.autopilot import Autopilots
from agents.planning.airspace import AirspaceNow, ZoneObstacle
from agents.planning.astar import AStar, PlanningError
from agents.planning.route import Routes
from utsim.scenario.model import Airspace, Corridor, Layer, Zone

START, GOAL = np.array([-100.0, 0.0, 30.0]), np.array([100.0, 0.0, 30.0])
SQUARE = Zone("hospital", "no-fly", 0.0, 100.0, ((-20.0, -20.0), (20.0, -20.0), (20.0, 20.0), (-20.0, 20.0)))
NORTH = Corridor("north", ((-90.0, 40.0), (90.0, 40.0)), 10.0, 50.0, 60.0, "forward")
LAYERS = (Layer(30.0, 40.0, 0.0, 180.0), Layer(40.0, 50.0, 180.0, 360.0))


def dense(start: np.ndarray, path: np.ndarray) -> np.ndarray:
    """A point every 0.25 m or so along the path's legs (so a share of the points is a share of the length)."""
    return np.vstack([np.linspace(a, b, max(2, int(np.linalg.norm(b - a) / 0.25)))
                      for a, b in zip(np.vstack([start, path[:-1]]), path)])


def test_astar_routes_around_an_active_no_fly_zone_and_straight_through_an_inactive_one() -> None:
    path = AStar(cell_m=2.0)(START, GOAL, [], 2.0, airspace=AirspaceNow((SQUARE,)))
    assert np.array_equal(path[-1], GOAL) and 2 <= len(path) <= 6
    assert not ZoneObstacle(SQUARE, 1.9).contains(dense(START, path)).any(), "the path clears the zone by 2 m"
    later = AirspaceNow.at((Zone("later", "no-fly", 0.0, 100.0, SQUARE.polygon, active_from_s=60.0),), (), (), 10.0)
    assert later.zones == () and np.array_equal(AStar()(START, GOAL, [], 2.0, airspace=later), [GOAL])
    above = Zone("above", "no-fly", 50.0, 100.0, SQUARE.polygon)  # over the flight band: no obstacle
    assert np.array_equal(AStar()(START, GOAL, [], 2.0, airspace=AirspaceNow((above,))), [GOAL])
    with pytest.raises(PlanningError, match="zone it may not enter"):
        AStar()(START, np.array([0.0, 0.0, 30.0]), [], 2.0, airspace=AirspaceNow((SQUARE,)))


def test_a_route_stays_inside_a_keep_in_zone() -> None:
    """A keep-in L: west to east along its bottom bar, then north up its east bar; the straight line cuts the
    corner outside it."""
    ell = Zone("ell", "keep-in", 0.0, 100.0, ((-110.0, -10.0), (110.0, -10.0), (110.0, 110.0), (90.0, 110.0),
                                            (90.0, 10.0), (-110.0, 10.0)))
    goal = np.array([100.0, 100.0, 30.0])
    path = AStar(cell_m=2.0)(START, goal, [], 2.0, airspace=AirspaceNow((ell,)))
    assert not ZoneObstacle(ell, 1.9).contains(dense(START, path)).any(), "2 m inside the zone all the way"


def test_a_route_takes_a_corridor_its_way_at_the_middle_of_its_band_and_not_against_it() -> None:
    air = AirspaceNow((SQUARE,), (NORTH,))
    path = AStar(cell_m=2.0)(START, GOAL, [], 2.0, airspace=air)
    points = dense(START, path)
    along = (np.abs(points[:, 1] - 40.0) <= 5.0) & (np.abs(points[:, 0]) < 80.0)
    assert along.mean() > 0.5, "most of the flight is in the corridor"
    assert np.allclose(points[along & (np.abs(points[:, 0]) < 60.0), 2], 55.0, atol=0.5), "at its band's middle"
    back = AStar(cell_m=2.0)(GOAL, START, [], 2.0, airspace=air)  # westward: against the one-way corridor
    assert (np.abs(dense(GOAL, back)[:, 1] - 40.0) <= 5.0).mean() < 0.2


def test_a_plug_in_planner_gets_the_airspace_when_it_takes_it_and_one_that_does_not_still_plans() -> None:
    told: list[AirspaceNow | None] = []

    def aware(start: np.ndarray, goal: np.ndarray, obstacles: object, clearance_m: float,
              airspace: AirspaceNow | None = None) -> np.ndarray:
        told.append(airspace)
        return np.array([[start[0], 60.0, start[2]], [goal[0], 60.0, goal[2]], goal])

    def plain(start: np.ndarray, goal: np.ndarray, obstacles: object, clearance_m: float) -> np.ndarray:
        return np.array([[start[0], 60.0, start[2]], goal])

    craft = uav(1, START, ["move x100 y30 z0"])
    for planner in (aware, plain):
        pilots = Autopilots.for_uavs([craft], 5_000_000_000)
        pilots.routes = Routes(planner, [], np.array([0.3]), name="mine", airspace=Airspace((SQUARE,)))
        world = PointMassWorld([craft])
        fly(pilots, world, 0.2)
        assert pilots.nav.target[0, 1] == 60.0 and pilots.routes.planned == 1, planner.__name__
    assert len(told) == 1 and told[0] is not None and told[0].zones == (SQUARE,)


@pytest.mark.parametrize("east", [True, False])
def test_with_layers_assigned_each_leg_cruises_in_its_headings_layer(east: bool) -> None:
    start, goal = ((-100.0, 0.0, 20.0), "move x100 y20 z0") if east else ((100.0, 0.0, 20.0), "move x-100 y20 z0")
    craft = uav(1, start, ["setSpeed 8", goal])
    pilots = Autopilots.for_uavs([craft], 5_000_000_000)
    pilots.routes = Routes(None, [], np.array([0.3]), name="layers",
                           airspace=Airspace(layers=LAYERS, assign_layers=True))
    world = PointMassWorld([craft])
    log = fly(pilots, world, 60.0)
    cruise = [obs.position[0, 2] for obs, _ in log if abs(obs.position[0, 0]) < 50.0]
    assert cruise and np.allclose(cruise, 35.0 if east else 45.0, atol=0.5)
    assert np.allclose(world.position[0], [100.0 if east else -100.0, 0.0, 20.0], atol=0.5)
