"""The world's vehicles (the inner loop and the point mass), collisions and sensing, without zenoh."""

import numpy as np
import pytest

from utsim.messages import AIRBORNE, MOTORS, POWERED
from utsim.neighbours import NeighbourList
from utsim.scenario import PassiveObject, Source
from utsim.scenario.model import Weather
from utsim.scenario.values import GRAVITY_MPS2
from world import collisions
from world.fleet import Fleet
from world.flight import Flight, Path
from world.moving import Movers
from world.scene import Scene
from world.sensing import Sensing
from world.weather import Wind

DT = 0.02


def one_step(start: np.ndarray, end: np.ndarray) -> Path:
    """A period of one physics step from `start` to `end` ((N, 3) metres), every row moving, no landing."""
    return Path(np.stack([start, end]).astype(float), np.zeros((1, len(start))), np.ones(len(start), bool))


def fleet(positions: list[tuple[float, float, float]], mass: float = 2.0, drag: float = 0.5) -> Fleet:
    n = len(positions)
    pos = np.array(positions, dtype=np.float64)
    return Fleet(ids=np.arange(1, n + 1, dtype=np.uint32), names=tuple(f"u{i + 1}" for i in range(n)),
                 mass_kg=np.full(n, mass), drag_n_per_mps=np.full(n, drag), radius_m=np.full(n, 0.3),
                 position=pos, velocity=np.zeros((n, 3)), force=np.zeros((n, 3)),
                 status=np.where(pos[:, 2] > 0, AIRBORNE | POWERED, POWERED).astype(np.uint32),
                 battery=np.ones(n, np.float32))


def command(f: Fleet, velocity: tuple[float, float, float], flags: int = POWERED | MOTORS) -> None:
    """The agents' answer for every UAV of `f`: this velocity setpoint, these status bits."""
    f.apply_commands(np.arange(f.size), np.tile(velocity, (f.size, 1)), np.zeros(f.size),
                     np.full(f.size, flags, np.uint32), np.ones(f.size, np.float32))


def test_a_zero_velocity_setpoint_hovers_on_thrust_equal_to_weight() -> None:
    f = fleet([(0, 0, 10)])
    command(f, (0.0, 0.0, 0.0))
    Flight(f, DT).fly(500)
    np.testing.assert_allclose(f.position[0], (0, 0, 10), atol=1e-9)
    np.testing.assert_allclose(f.thrust_mean_n[0], (0, 0, 2.0 * GRAVITY_MPS2), atol=1e-9)


def test_free_fall_matches_semi_implicit_euler_and_lands_hard() -> None:
    f = fleet([(0, 0, 20)], drag=0.0)
    command(f, (0.0, 0.0, 0.0), POWERED)  # motors off
    flight = Flight(f, DT)
    flight.fly(50)
    # v_k = -g dt k, z_k = z0 - g dt^2 k(k+1)/2
    assert f.position[0, 2] == pytest.approx(20 - GRAVITY_MPS2 * DT**2 * 50 * 51 / 2)
    path = flight.fly(150)
    assert f.position[0, 2] == 0.0 and not f.status[0] & AIRBORNE
    assert path.impact_mps.max() > collisions.CRASH_SPEED_MPS


def test_drag_gives_a_falling_uav_its_terminal_velocity() -> None:
    f = fleet([(0, 0, 5000)], mass=2.0, drag=0.5)
    command(f, (0.0, 0.0, 0.0), POWERED)
    Flight(f, DT).fly(3000)  # 60 s: 15 time constants of m / c
    assert f.velocity[0, 2] == pytest.approx(-2.0 * GRAVITY_MPS2 / 0.5, rel=1e-3)


def test_an_unpowered_uav_gets_no_thrust_whatever_its_setpoint() -> None:
    f = fleet([(0, 0, 10)])
    command(f, (0.0, 0.0, 10.0), MOTORS)  # motors on, but no power
    Flight(f, DT).fly(1)
    assert f.velocity[0, 2] < 0 and not f.force.any()


def test_resting_on_ground_stays_until_thrust_lifts() -> None:
    f = fleet([(0, 0, 0)])
    command(f, (0.0, 0.0, 0.0))
    flight = Flight(f, DT)
    flight.fly(10)
    assert f.position[0, 2] == 0 and not f.status[0] & AIRBORNE
    command(f, (0.0, 0.0, 1.0))
    flight.fly(1)
    assert f.position[0, 2] > 0 and f.status[0] & AIRBORNE


def wall() -> PassiveObject:
    return PassiveObject("wall", "Cube", (0.0, 0.0, 50.0), (0.1, 20.0, 50.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0),
                         Source("t", 1))


def test_fast_uav_cannot_tunnel_through_a_thin_wall() -> None:
    scene = Scene((wall(),), inflate_m=0.3)
    try:
        start = np.array([[-1.0, 0, 10], [-1.0, 30, 10]])
        end = np.array([[1.0, 0, 10], [1.0, 30, 10]])  # 100 m/s for one 0.02 s step, both sides of the wall
        found = collisions.detect(scene, ("a", "b"), np.full(2, 0.3), one_step(start, end))
        assert [(c.row, c.other) for c in found] == [(0, "wall")]
    finally:
        scene.close()


def test_passing_within_radius_of_a_face_is_a_hit() -> None:
    scene = Scene((wall(),), inflate_m=0.3)
    try:
        # along the face, coming round the wall's end: 0.3 m off the face touches it, 0.5 m does not
        start = np.array([[-0.3, -25, 10.0], [-0.5, -25, 30.0]])
        end = np.array([[-0.3, -15, 10.0], [-0.5, -15, 30.0]])
        found = collisions.detect(scene, ("a", "b"), np.full(2, 0.3), one_step(start, end))
        assert [c.row for c in found] == [0]
    finally:
        scene.close()


def test_skimming_inside_the_radius_of_a_face_is_a_hit() -> None:
    scene = Scene((wall(),), inflate_m=0.3)
    try:
        start = np.array([[-0.3, -5, 10.0]])
        end = np.array([[-0.3, 5, 10.0]])
        found = collisions.detect(scene, ("a",), np.full(1, 0.3), one_step(start, end))
        assert [(c.row, c.other) for c in found] == [(0, "wall")]
    finally:
        scene.close()


@pytest.mark.parametrize("gap, collide", [(0.5, True), (0.61, False), (5.0, False)])
def test_uav_pairs_collide_by_radii(gap: float, collide: bool) -> None:
    scene = Scene((), inflate_m=0.3)
    try:
        end = np.array([[0, 0, 10.0], [gap, 0, 10.0], [100, 0, 10.0]])
        found = collisions.detect(scene, ("a", "b", "c"), np.full(3, 0.3), one_step(end, end))
        assert sorted((c.row, c.other) for c in found) == ([(0, "b"), (1, "a")] if collide else [])
    finally:
        scene.close()


def test_object_inside_check_uses_rotation() -> None:
    rotated = PassiveObject("r", "Cube", (0.0, 0.0, 5.0), (10.0, 0.5, 5.0), (0.0, -90.0, 0.0),
                            (0.0, 0.0, float(np.sin(np.pi / 4)), float(np.cos(np.pi / 4))), Source("t", 1))
    scene = Scene((rotated,), inflate_m=0.0)
    try:
        # rotated 90 degrees about z: the long side now runs along y
        assert scene.inside(np.array([[0.0, 8.0, 5.0], [8.0, 0.0, 5.0]]), 0.0).tolist() == [0, -1]
    finally:
        scene.close()


def shaped(shape: str, half: tuple[float, float, float], name: str = "o") -> PassiveObject:
    return PassiveObject(name, shape, (0.0, 0.0, 10.0), half, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), Source("t", 1))


@pytest.mark.parametrize("shape, half, inside, outside", [
    ("Cube", (1.0, 2.0, 3.0), (0.9, 1.9, 12.9), (1.1, 0.0, 10.0)),
    ("Cylinder", (2.0, 2.0, 5.0), (1.4, 1.4, 14.9), (1.5, 1.5, 10.0)),   # radius 2: the box corner is outside
    ("Sphere", (3.0, 3.0, 3.0), (1.7, 1.7, 11.7), (1.8, 1.8, 11.8)),
])
def test_shapes_inside_and_ray_hits(shape: str, half: tuple[float, float, float], inside: tuple[float, ...],
                                    outside: tuple[float, ...]) -> None:
    scene = Scene((shaped(shape, half),), inflate_m=0.0)
    try:
        assert scene.inside(np.array([inside, outside]), 0.0).tolist() == [0, -1]
        start = np.array([[-20.0, 0.0, 10.0], [-20.0, 0.0, 40.0]])
        end = np.array([[20.0, 0.0, 10.0], [20.0, 0.0, 40.0]])
        assert scene.swept_hits(start, end).tolist() == [0, -1]
    finally:
        scene.close()


@pytest.mark.parametrize("shape, half, point, distance", [
    ("Cube", (2.0, 2.0, 50.0), (-5.0, 16.6, 50.0), float(np.hypot(3.0, 14.6))),  # nearest face, not the centre
    ("Cube", (2.0, 2.0, 5.0), (0.0, 0.0, 20.0), 5.0),
    ("Cylinder", (2.0, 2.0, 5.0), (5.0, 0.0, 10.0), 3.0),
    ("Sphere", (3.0, 3.0, 3.0), (0.0, 0.0, 20.0), 7.0),
    ("Sphere", (3.0, 3.0, 3.0), (0.0, 0.0, 11.0), 0.0),
])
def test_surface_distance(shape: str, half: tuple[float, float, float], point: tuple[float, float, float],
                          distance: float) -> None:
    obj = PassiveObject("o", shape, (0.0, 0.0, 10.0) if shape != "Cube" or half[2] != 50.0 else (0.0, 0.0, 50.0),
                        half, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), Source("t", 1))
    scene = Scene((obj,), inflate_m=0.0)
    try:
        assert scene.surface_distance(np.array([point]))[0, 0] == pytest.approx(distance)
    finally:
        scene.close()


def test_a_bird_follows_its_loop_and_can_be_hit() -> None:
    bird = PassiveObject("bird", "Sphere", (0.0, 0.0, 30.0), (0.25, 0.25, 0.25), (0.0, 0.0, 0.0),
                         (0.0, 0.0, 0.0, 1.0), Source("t", 1), waypoints=((10.0, 0.0, 30.0), (10.0, 10.0, 30.0)),
                         speed_mps=5.0)
    movers = Movers((bird,))
    np.testing.assert_allclose(movers.positions(1.0), [[5.0, 0.0, 30.0]])
    np.testing.assert_allclose(movers.positions(3.0), [[10.0, 5.0, 30.0]])
    loop = 10 + 10 + float(np.hypot(10, 10))
    np.testing.assert_allclose(movers.positions(loop / 5.0), [[0.0, 0.0, 30.0]], atol=1e-9)
    scene = Scene((bird,), inflate_m=0.3)
    try:
        scene.move_to(movers.indexes, movers.positions(3.0))
        found = collisions.detect(scene, ("u",), np.full(1, 0.3), one_step(np.array([[10.0, 8.0, 30.0]]),
                                                                            np.array([[10.0, 2.0, 30.0]])))
        assert [(c.row, c.other) for c in found] == [(0, "bird")]
    finally:
        scene.close()


def test_a_uav_without_thrust_drifts_with_the_wind() -> None:
    f = fleet([(0, 0, 5000)], mass=2.0, drag=0.5)
    command(f, (0.0, 0.0, 0.0), POWERED)
    Flight(f, DT, Wind(Weather(wind_mps=(3.0, -1.0, 0.0)), 0, DT)).fly(3000)
    np.testing.assert_allclose(f.velocity[0, :2], (3.0, -1.0), atol=1e-3)


def test_gusts_are_seeded_and_have_the_configured_spread() -> None:
    weather = Weather(wind_mps=(2.0, 0.0, 0.0), gust_mps=1.5)
    first, second, other = Wind(weather, 7, DT), Wind(weather, 7, DT), Wind(weather, 8, DT)
    run1 = np.array([first.step() for _ in range(100_000)])  # 2,000 s: ~400 gust time constants
    run2 = np.array([second.step() for _ in range(100_000)])
    np.testing.assert_array_equal(run1, run2)
    assert not np.array_equal(run1[:100], np.array([other.step() for _ in range(100)]))
    assert run1[:, 0].mean() == pytest.approx(2.0, abs=0.35)
    assert run1[:, 1].std() == pytest.approx(1.5, rel=0.2)
    still = Wind(Weather(), 7, DT)
    np.testing.assert_array_equal(still.step(), np.zeros(3))


def test_sensing_enters_and_leaves_at_the_exact_range() -> None:
    building = PassiveObject("building", "Cube", (0.0, 0.0, 50.0), (2.0, 2.0, 50.0), (0.0, 0.0, 0.0),
                             (0.0, 0.0, 0.0, 1.0), Source("t", 1))
    scene = Scene((building,), inflate_m=0.0)
    try:
        sensing = Sensing(("a", "b", "c"), np.array([10.0, 5.0, 10.0]), scene)
        active = np.ones(3, bool)
        # a is 12 m from the building's face, b 8 m from a: a senses b (range 10), b does not sense a (range 5)
        pos = np.array([[14.0, 0.0, 50.0], [22.0, 0.0, 50.0], [100.0, 0.0, 50.0]])
        changes = sensing.update(pos, active)
        assert [(c.row, c.other, c.entered) for c in changes] == [(0, "b", True)]
        pos[0, 0] = 12.0  # exactly 10 m from the face: sensed (the boundary counts)
        changes = sensing.update(pos, active)
        assert [(c.row, c.other, c.entered) for c in changes] == [(0, "building", True)]
        assert changes.distance_m[0] == pytest.approx(10.0)
        assert sensing.of(0) == ["b", "building"]
        pos[0, 0] = 12.01
        assert [(c.row, c.other, c.entered) for c in sensing.update(pos, active)] == [(0, "building", False)]
        active[1] = False  # b collided: removed from the sky, a loses it
        assert [(c.row, c.other, c.entered) for c in sensing.update(pos, active)] == [(0, "b", False)]
    finally:
        scene.close()


def test_a_powered_off_uav_is_sensed_but_senses_nothing() -> None:
    building = PassiveObject("building", "Cube", (0.0, 0.0, 50.0), (2.0, 2.0, 50.0), (0.0, 0.0, 0.0),
                             (0.0, 0.0, 0.0, 1.0), Source("t", 1))
    scene = Scene((building,), inflate_m=0.0)
    try:
        sensing = Sensing(("on", "off"), np.array([20.0, 20.0]), scene)
        pos = np.array([[10.0, 0.0, 50.0], [15.0, 0.0, 50.0]])  # both near the building and each other
        active, powered = np.ones(2, bool), np.array([True, False])
        changes = sensing.update(pos, active, sensing=powered)
        assert [(c.row, c.other, c.entered) for c in changes] == [(0, "building", True), (0, "off", True)]
        powered[1] = True  # switched on: it sees what is around it
        changes = sensing.update(pos, active, sensing=powered)
        assert [(c.row, c.other, c.entered) for c in changes] == [(1, "building", True), (1, "on", True)]
        powered[1] = False  # and off again: it loses sight of all of it
        changes = sensing.update(pos, active, sensing=powered)
        assert [(c.row, c.other, c.entered) for c in changes] == [(1, "building", False), (1, "on", False)]
    finally:
        scene.close()


def test_sensing_changes_come_by_row_then_entering_first_then_name() -> None:
    tower = PassiveObject("a-tower", "Cube", (0.0, 0.0, 50.0), (1.0, 1.0, 50.0), (0.0, 0.0, 0.0),
                          (0.0, 0.0, 0.0, 1.0), Source("t", 1))
    scene = Scene((tower,), inflate_m=0.0)
    try:
        # names out of row order; the tower's name sorts before every UAV's
        sensing = Sensing(("zulu", "mike", "alpha", "kilo"), np.full(4, 10.0), scene)
        active = np.ones(4, bool)
        pos = np.array([[20.0, 0.0, 50.0], [25.0, 0.0, 50.0], [200.0, 0.0, 50.0], [300.0, 0.0, 50.0]])
        sensing.update(pos, active)  # zulu and mike sense each other
        pos[0] = [5.0, 0.0, 50.0]  # zulu leaves mike, comes near the tower
        pos[2] = [5.0, 5.0, 50.0]  # and alpha
        pos[3] = [5.0, -5.0, 50.0]  # and kilo
        changes = sensing.update(pos, active)
        got = [(c.row, c.entered, c.other) for c in changes]
        assert got == [(0, True, "a-tower"), (0, True, "alpha"), (0, True, "kilo"), (0, False, "mike"),
                       (1, False, "zulu"), (2, True, "a-tower"), (2, True, "kilo"), (2, True, "zulu"),
                       (3, True, "a-tower"), (3, True, "alpha"), (3, True, "zulu")]
        assert len(changes) == len(got) and changes.rows.tolist() == [r for r, _, _ in got]
        assert changes.distance_m[changes.entered].min() > 0 and not changes.distance_m[~changes.entered].any()
    finally:
        scene.close()


def test_sensing_changes_are_the_difference_of_what_is_sensed_tick_after_tick() -> None:
    """Entered and left, over a random walk, equal the set difference of brute-force sensed pairs."""
    rng = np.random.default_rng(11)
    n = 40
    ranges = rng.uniform(5, 15, n)
    scene = Scene((), inflate_m=0.0)
    try:
        sensing = Sensing(tuple(f"u{i}" for i in range(n)), ranges, scene)
        near = NeighbourList(float(ranges.max()), 2.0)
        position = rng.uniform(0, 60, (n, 3))
        before: set[tuple[int, str]] = set()
        for _ in range(120):
            position += rng.normal(0, 0.4, (n, 3))
            active = rng.random(n) < 0.95
            got = sensing.update(position, active, near.pairs(position, np.flatnonzero(active)))
            d = np.linalg.norm(position[:, None] - position[None], axis=2)
            seen = (d <= ranges[:, None]) & active[:, None] & active[None] & ~np.eye(n, dtype=bool)
            now = {(int(i), f"u{j}") for i, j in zip(*np.nonzero(seen))}
            assert {(c.row, c.other) for c in got if c.entered} == now - before
            assert {(c.row, c.other) for c in got if not c.entered} == before - now
            before = now
    finally:
        scene.close()

def test_the_inner_loop_gives_no_more_thrust_than_the_type_can() -> None:
    f = fleet([(0, 0, 10), (5, 0, 10)])
    f.max_thrust_n = np.array([30.0, 30.0])
    f.apply_commands(np.array([0, 1]), np.array([[0.0, 0.0, 3e38], [0.0, 0.5, 0.0]]), np.zeros(2),
                     np.full(2, POWERED | MOTORS, np.uint32), np.ones(2, np.float32))
    Flight(f, DT).fly(1)
    np.testing.assert_allclose(f.force[0], (0, 0, 30.0))  # a setpoint beyond reach: all the thrust, upward
    assert 0 < f.force[1, 1] and np.linalg.norm(f.force[1]) < 30.0  # within reach: what the loop asks


def test_neighbour_list_gives_every_tick_the_pairs_of_a_brute_force_search() -> None:
    """Kept candidates, measured each tick, equal an N x N search while UAVs wander, land and take off."""
    rng = np.random.default_rng(7)
    n, radius, skin, contact, band = 60, 12.0, 3.0, 6.0, 9.0
    position = rng.uniform(0, 80, (n, 3))
    velocity = rng.normal(0, 4, (n, 3))
    near = NeighbourList(radius, skin, contact, (band,))
    for tick in range(300):
        position += velocity * 0.02
        velocity += rng.normal(0, 0.5, (n, 3))
        if tick == 150:
            position[3] = position[40] + 1.0  # a jump far beyond the skin
        rows = np.flatnonzero(rng.random(n) < 0.9)
        got = near.pairs(position, rows)
        d = np.linalg.norm(position[:, None] - position[None], axis=2)
        a, b = np.nonzero(np.triu(d <= radius, 1))
        keep = np.isin(a, rows) & np.isin(b, rows)
        assert list(zip(got.a.tolist(), got.b.tolist())) == list(zip(a[keep].tolist(), b[keep].tolist()))
        np.testing.assert_allclose(got.distance_m, d[a[keep], b[keep]])
        # the contact candidates of a period (here the last step) hold every pair that came within contact
        path = np.stack([position - velocity * 0.02, position])
        a, b = near.contact_candidates(path, rows)
        gap = collisions.closest_approach_m(path, *np.nonzero(np.triu(np.ones((n, n), bool), 1)))[0]
        c, e = np.nonzero(np.triu(np.ones((n, n), bool), 1))
        keep = np.isin(c, rows) & np.isin(e, rows) & (gap <= contact)
        assert set(zip(c[keep].tolist(), e[keep].tolist())) <= set(zip(a.tolist(), b.tolist()))
        # and those of a wider band (the separation reach), from the same query, in (a, b) order
        wide_a, wide_b = near.band_candidates(path, rows, band)
        keep = np.isin(c, rows) & np.isin(e, rows) & (gap <= band)
        assert set(zip(c[keep].tolist(), e[keep].tolist())) <= set(zip(wide_a.tolist(), wide_b.tolist()))
        assert list(wide_a * n + wide_b) == sorted(wide_a * n + wide_b)
    assert 1 < near.queries < 150  # candidates were reused, and renewed as UAVs moved
    with pytest.raises(ValueError, match="not a band"):
        near.band_candidates(path, rows, 7.0)
