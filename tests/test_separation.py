"""The safety metrics (world.separation): losses of separation, NMACs, conflicts and least separation.

Closed forms first, on straight flights fed to the monitor one control period (five 0.02 s
steps) at a time: two UAVs head-on at v each from d0 apart close at 2 v, so they lose a
horizontal minimum R at t = (d0 - R) / (2 v) and regain it at (d0 + R) / (2 v); with a
lateral offset y their least distance is y and the severity 1 - y / R. Then the world's
counts against a brute-force reference over every pair and every physics step of a random
200-UAV run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import uav

from readers.safety import pair_events
from utsim.messages import MOTORS, POWERED, AgentStep, EventBatch, EventKind
from utsim.scenario.model import Scenario, Separation
from world.core import Simulation
from world.fleet import Fleet
from world.scene import Scene
from world.separation import (
    CONFLICT_END,
    CONFLICT_START,
    LOS_END,
    LOS_START,
    NMAC_END,
    NMAC_START,
    SeparationMonitor,
    Transitions,
    state_based,
)

STEP_S = 0.02
STEP_NS = 20_000_000
STEPS = 5
PERIOD_NS = STEPS * STEP_NS
MINIMA = Separation()  # 32 m and 7.62 m; NMAC 10 m and 4.57 m; look-ahead 15 s, every 1 s


def fly(start: np.ndarray, velocity: np.ndarray, seconds: float, minima: Separation = MINIMA,
        conflicts: bool = False) -> tuple[Transitions, SeparationMonitor]:
    """Straight flights from (N, 3) `start` at (N, 3) `velocity`, period by period; every event and the monitor."""
    monitor = SeparationMonitor(minima, len(start), STEP_NS, skin_m=5.0)
    events: list[Transitions] = []
    for period in range(round(seconds / (STEPS * STEP_S))):
        t = (period * STEPS + np.arange(STEPS + 1)) * STEP_S
        path = start[None] + t[:, None, None] * velocity[None]
        counted = path[1:, :, 2] > 0.0
        events.append(monitor.along(path, counted, period * PERIOD_NS))
        end_ns = (period + 1) * PERIOD_NS
        if conflicts and monitor.conflicts_due(end_ns):
            events.append(monitor.detect_conflicts(path[-1], velocity, counted[-1], end_ns))
    return Transitions.joined(events), monitor


def times(events: Transitions, kind: int) -> list[float]:
    return (events.at_ns[events.kind == kind] * 1e-9).tolist()


def only(events: Transitions, kind: int) -> dict[str, object]:
    """The one event of `kind`, as {column: value}."""
    [i] = np.flatnonzero(events.kind == kind)
    return {name: getattr(events, name)[i] for name in ("a", "b", "at_ns", "distance_m", "severity", "time_to_los_s",
                                                        "open_at_end")}


@pytest.mark.parametrize("d0_m, v_mps, offset_m", [(200.0, 5.0, 10.0), (120.0, 12.0, 0.0), (80.0, 2.5, 31.0)])
def test_head_on_a_loss_of_separation_starts_and_ends_at_the_closed_form_times(d0_m: float, v_mps: float,
                                                                             offset_m: float) -> None:
    start = np.array([[0.0, 0.0, 50.0], [d0_m, offset_m, 50.0]])
    velocity = np.array([[v_mps, 0.0, 0.0], [-v_mps, 0.0, 0.0]])
    events, monitor = fly(start, velocity, d0_m / v_mps)
    # the horizontal distance is sqrt((d0 - 2 v t)^2 + y^2): below R while |d0 - 2 v t| < sqrt(R^2 - y^2)
    reach = math.sqrt(MINIMA.horizontal_m ** 2 - offset_m ** 2)
    [began], [ended] = times(events, LOS_START), times(events, LOS_END)
    assert (d0_m - reach) / (2 * v_mps) < began <= (d0_m - reach) / (2 * v_mps) + STEP_S + 1e-9
    assert (d0_m + reach) / (2 * v_mps) < ended <= (d0_m + reach) / (2 * v_mps) + STEP_S + 1e-9
    end = only(events, LOS_END)
    assert end["distance_m"] == pytest.approx(offset_m, abs=1e-6)  # the true closest point, between two step ends
    assert end["severity"] == pytest.approx(1 - offset_m / MINIMA.horizontal_m, abs=1e-6)
    assert (end["a"], end["b"]) == (0, 1)
    assert monitor.least_m == pytest.approx([offset_m, offset_m], abs=1e-6) and list(monitor.nearest) == [1, 0]
    nmac = offset_m < MINIMA.nmac_horizontal_m
    assert len(times(events, NMAC_START)) == len(times(events, NMAC_END)) == int(nmac)


def test_a_crossing_at_right_angles_loses_separation_around_the_crossing_by_the_closed_form() -> None:
    """A east from (-L, 0), B north from (0, -L), both at v: they are sqrt(2) |L - v t| apart."""
    length_m, v_mps = 150.0, 6.0
    start = np.array([[-length_m, 0.0, 30.0], [0.0, -length_m, 30.0]])
    velocity = np.array([[v_mps, 0.0, 0.0], [0.0, v_mps, 0.0]])
    events, _ = fly(start, velocity, 2 * length_m / v_mps)
    half = MINIMA.horizontal_m / math.sqrt(2) / v_mps
    [began], [ended] = times(events, LOS_START), times(events, LOS_END)
    assert length_m / v_mps - half < began <= length_m / v_mps - half + STEP_S + 1e-9
    assert length_m / v_mps + half < ended <= length_m / v_mps + half + STEP_S + 1e-9
    end = only(events, LOS_END)
    assert end["distance_m"] == pytest.approx(0.0, abs=1e-6) and end["severity"] == pytest.approx(1.0)


@pytest.mark.parametrize("dz_m, lost", [(MINIMA.vertical_m + 0.5, False), (MINIMA.vertical_m - 0.5, True)])
def test_a_pair_apart_by_more_than_the_vertical_minimum_never_loses_separation(dz_m: float, lost: bool) -> None:
    start = np.array([[0.0, 0.0, 40.0], [100.0, 0.0, 40.0 + dz_m]])
    velocity = np.array([[5.0, 0.0, 0.0], [-5.0, 0.0, 0.0]])
    events, monitor = fly(start, velocity, 20.0, conflicts=True)
    assert bool(times(events, LOS_START)) is lost
    assert bool(times(events, CONFLICT_START)) is lost
    assert monitor.least_m[0] == pytest.approx(dz_m, abs=1e-6)  # straight over: the least distance is the gap


def test_a_conflict_starts_at_the_first_check_after_the_loss_is_within_the_look_ahead() -> None:
    """Head-on from 400 m at 5 m/s each: LoS at (400 - 32) / 10 = 36.8 s, within 15 s from 21.8 s, so the
    conflict is found at the 22 s check; it ends at the first check after they have parted, (400 + 32) / 10 =
    43.2 s, the 44 s one."""
    start = np.array([[0.0, 0.0, 50.0], [400.0, 6.0, 50.0]])
    velocity = np.array([[5.0, 0.0, 0.0], [-5.0, 0.0, 0.0]])
    events, _ = fly(start, velocity, 50.0, conflicts=True)
    reach = math.sqrt(32.0 ** 2 - 6.0 ** 2)
    assert times(events, CONFLICT_START) == [22.0] and times(events, CONFLICT_END) == [math.ceil(
        (400 + reach) / 10)]
    began = only(events, CONFLICT_START)
    assert began["distance_m"] == pytest.approx(6.0)  # the predicted closest approach
    assert began["time_to_los_s"] == pytest.approx((400 - reach) / 10 - 22.0)


def test_state_based_detection_matches_its_closed_form_on_a_table_of_encounters() -> None:
    # head-on from 100 m at a closing speed of 10 m/s, 10 m vertical gap closing at 1 m/s, R 32 m, H 7.62 m
    t_in, t_out, dcpa = state_based(np.array([[-100.0, 0.0, -10.0]]), np.array([[10.0, 0.0, 1.0]]), 32.0, 7.62)
    # horizontally inside over (100 -/+ 32) / 10 = 6.8..13.2 s, vertically over (10 -/+ 7.62) / 1 = 2.38..17.62 s
    assert (t_in[0], t_out[0], dcpa[0]) == pytest.approx((6.8, 13.2, 0.0))
    t_in, t_out, _ = state_based(np.array([[-100.0, 40.0, 0.0]]), np.array([[10.0, 0.0, 0.0]]), 32.0, 7.62)
    assert t_in[0] > t_out[0]  # passes 40 m to the side: never inside
    t_in, t_out, _ = state_based(np.array([[5.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 0.0]]), 32.0, 7.62)
    assert t_in[0] < 0 < t_out[0]  # hovering 5 m apart: inside now and for ever


@pytest.mark.parametrize("cells_per_uav", [4, 0], ids=["grid", "k-d tree"])
def test_conflicts_from_the_grid_and_from_the_k_d_tree_equal_the_pair_by_pair_reference(
        cells_per_uav: int, monkeypatch: pytest.MonkeyPatch) -> None:
    # 0 cells per UAV: the wide-sky path (pairs from a k-d tree) on the same fleet the grid takes
    monkeypatch.setattr("world.separation._GRID_CELLS_PER_UAV", cells_per_uav)
    rng = np.random.default_rng(11)
    n = 300
    position = np.column_stack([rng.uniform(0, 600, n), rng.uniform(0, 600, n), rng.uniform(40, 60, n)])
    velocity = np.column_stack([rng.uniform(-8, 8, n), rng.uniform(-8, 8, n), rng.uniform(-1, 1, n)])
    velocity[:20] = 0.0  # some hover: no horizontal motion, no vertical motion
    counted = rng.random(n) > 0.1
    monitor = SeparationMonitor(MINIMA, n, STEP_NS)
    events = monitor.detect_conflicts(position, velocity, counted, 10 * PERIOD_NS)
    found = set(zip(events.a.tolist(), events.b.tolist(), strict=True))
    assert found == _conflicts_reference(position, velocity, counted, MINIMA)
    assert len(found) > 50


def test_what_is_open_at_the_end_of_the_run_ends_then() -> None:
    start = np.array([[0.0, 0.0, 50.0], [20.0, 0.0, 50.0]])
    events, monitor = fly(start, np.zeros((2, 3)), 3.0, conflicts=True)
    assert times(events, LOS_START) == [STEP_S] and not times(events, LOS_END)
    closing = monitor.finish(3_000_000_000)
    assert sorted(closing.kind.tolist()) == [LOS_END, CONFLICT_END]
    assert (closing.at_ns == 3_000_000_000).all() and closing.open_at_end.all()
    los = only(closing, LOS_END)
    assert los["distance_m"] == pytest.approx(20.0) and los["severity"] == pytest.approx(1 - 20 / 32)
    assert not len(monitor.finish(3_000_000_000))  # nothing is open any more


def _simulation(uavs: tuple, minima: Separation = MINIMA) -> Simulation:  # type: ignore[type-arg]
    scenario = Scenario(path="s.xml", name="s", uavs=uavs, objects=(), separation=minima)
    fleet = Fleet.from_scenario(scenario)
    return Simulation(scenario, fleet, Scene(scenario.objects, inflate_m=float(fleet.radius_m.max())), seed=1)


def _answer(tick: int, velocity: np.ndarray) -> dict[str, AgentStep]:
    n = len(velocity)
    return {"agents/h": AgentStep(tick=tick, host="h", ids=np.arange(1, n + 1, dtype=np.uint32),
                                  velocity=velocity.astype(np.float32), flags=np.full(n, POWERED | MOTORS, np.uint32),
                                  battery=np.ones(n, np.float32))}


def _pairs(batch: EventBatch | None) -> list[tuple]:  # type: ignore[type-arg]
    """(kind, uav, other_uav, sim ns, distance, severity, time to LoS, open at end) of a batch's pair events."""
    return [] if batch is None else list(pair_events(batch))


def test_the_world_records_each_pair_event_with_both_uavs_and_its_distances() -> None:
    sim = _simulation((uav(1, (0, 0, 50)), uav(2, (200, 10, 50)), uav(3, (100, 300, 50))))
    owned = np.arange(3)
    pairs, events = [], []
    for tick in range(300):
        sim.take_answers(_answer(tick, np.array([(5, 0, 0), (-5, 0, 0), (0, 0, 0)], float)), lambda _: owned)
        sim.physics(tick + 1)
        sim.sense()  # the period's safety metrics come with sensing, once the frame is out
        batch = sim.take_events(tick + 1)
        pairs += _pairs(batch)
        events += list(batch.events) if batch is not None else []
    sim.finish(300)
    final = sim.take_events(300)
    assert final is not None
    pairs += _pairs(final)
    assert [(EventKind.Name(k), u, o) for k, u, o, *_ in pairs] == [
        ("EVENT_CONFLICT_START", 1, 2), ("EVENT_LOS_START", 1, 2), ("EVENT_LOS_END", 1, 2),
        ("EVENT_CONFLICT_END", 1, 2)]
    [(_, _, _, _, distance_m, severity, _, open_at_end)] = [p for p in pairs if p[0] == EventKind.EVENT_LOS_END]
    assert distance_m == pytest.approx(10.0, abs=0.05) and severity == pytest.approx(1 - 10 / 32, abs=0.01)
    assert not open_at_end
    least = {e.uav: (e.other_uav, e.other, e.distance_m) for e in final.events
             if e.kind == EventKind.EVENT_MIN_SEPARATION}
    assert set(least) == {1, 2} and least[1][:2] == (2, "uav 2") and least[1][2] == pytest.approx(10.0, abs=0.05)


def _brute_force(paths: list[tuple[int, np.ndarray, np.ndarray]], minima: Separation,
                 horizontal_m: float, vertical_m: float) -> set[tuple[int, int, int, int]]:
    """(a, b, start ns, end ns) of every interval a pair spends inside the volume, every pair, every step.

    paths: (start ns, (M + 1, N, 3) positions, (M, N) counted) of each period, in order."""
    inside_since: dict[tuple[int, int], int] = {}
    out = set()
    end_ns = 0
    for start_ns, path, counted in paths:
        n = path.shape[1]
        a, b = np.triu_indices(n, 1)
        for s in range(path.shape[0] - 1):
            at = start_ns + (s + 1) * STEP_NS
            p = path[s + 1]
            dh = np.hypot(p[a, 0] - p[b, 0], p[a, 1] - p[b, 1])
            dz = np.abs(p[a, 2] - p[b, 2])
            inside = counted[s, a] & counted[s, b] & (dh < horizontal_m) & (dz < vertical_m)
            now = set(zip(a[inside].tolist(), b[inside].tolist()))
            for key in now - set(inside_since):
                inside_since[key] = at
            for key in set(inside_since) - now:
                out.add((*key, inside_since.pop(key), at))
            end_ns = at
    out |= {(*key, since, end_ns) for key, since in inside_since.items()}  # open at the end
    return out


def _conflicts_reference(position: np.ndarray, velocity: np.ndarray, counted: np.ndarray,
                         minima: Separation) -> set[tuple[int, int]]:
    """Every pair of `counted` rows that would lose separation within the look-ahead, one pair at a time:
    the horizontal quadratic |d + v t|^2 < R^2 and the vertical band |dz + w t| < H solved apart."""
    rows = np.flatnonzero(counted).tolist()
    out = set()
    for k, i in enumerate(rows):
        for j in rows[k + 1:]:
            d, v = position[i] - position[j], velocity[i] - velocity[j]
            qa, qb, qc = v[0] ** 2 + v[1] ** 2, 2 * (d[0] * v[0] + d[1] * v[1]), d[0] ** 2 + d[1] ** 2 - minima.horizontal_m ** 2
            if qa < 1e-12:
                h_in, h_out = (-math.inf, math.inf) if qc < 0 else (math.inf, -math.inf)
            else:
                disc = qb * qb - 4 * qa * qc
                if disc <= 0:
                    continue
                h_in, h_out = (-qb - math.sqrt(disc)) / (2 * qa), (-qb + math.sqrt(disc)) / (2 * qa)
            if abs(v[2]) < 1e-9:
                v_in, v_out = (-math.inf, math.inf) if abs(d[2]) < minima.vertical_m else (math.inf, -math.inf)
            else:
                v_in, v_out = sorted(((-d[2] - minima.vertical_m) / v[2], (-d[2] + minima.vertical_m) / v[2]))
            t_in, t_out = max(h_in, v_in), min(h_out, v_out)
            if t_in <= t_out and t_out > 0 and t_in < minima.lookahead_s:
                out.add((i, j))
    return out


def test_the_worlds_counts_equal_a_brute_force_reference_on_a_random_200_uav_run() -> None:
    rng = np.random.default_rng(7)
    n = 200
    starts = np.column_stack([rng.uniform(0, 400, n), rng.uniform(0, 400, n), rng.uniform(40, 60, n)])
    sim = _simulation(tuple(uav(i + 1, starts[i]) for i in range(n)))
    paths: list[tuple[int, np.ndarray, np.ndarray]] = []
    fly = sim.flight.fly

    def recorded_fly(substeps: int):  # type: ignore[no-untyped-def]
        path = fly(substeps)
        paths.append((sim.sim_time_ns(len(paths)), path.position.copy(),
                      path.moving[None, :] & (path.position[1:, :, 2] > 0.0)))
        return path

    sim.flight.fly = recorded_fly  # type: ignore[method-assign]
    velocity = np.zeros((n, 3))
    events, pairs, conflict_checks = [], [], []
    owned = np.arange(n)
    for tick in range(200):  # 20 s; new random velocities every 2 s
        if tick % 20 == 0:
            velocity = np.column_stack([rng.uniform(-6, 6, n), rng.uniform(-6, 6, n), rng.uniform(-1, 1, n)])
        sim.take_answers(_answer(tick, velocity), lambda _: owned)
        sim.physics(tick + 1)
        sim.sense()  # the period's safety metrics come with sensing, once the frame is out
        if (tick + 1) % 10 == 0:  # a conflict check happened at this frame: what the reference says then
            f = sim.fleet
            conflict_checks.append((sim.sim_time_ns(tick + 1), _conflicts_reference(
                f.position, f.velocity, f.flying & (f.position[:, 2] > 0), sim.scenario.separation)))
        batch = sim.take_events(tick + 1)
        events += list(batch.events) if batch is not None else []
        pairs += _pairs(batch)
    for e in events:  # a UAV that collided counts up to the step that hit (the period's later steps are not flown)
        if e.kind == EventKind.EVENT_COLLIDED:
            start_ns, _, counted = paths[(e.sim_time_ns - 1) // sim.step_ns]
            counted[(np.arange(STEPS) + 1) * STEP_NS + start_ns > e.sim_time_ns, e.uav - 1] = False
    sim.finish(200)
    pairs += _pairs(sim.take_events(200))
    for start_kind, end_kind, h, v in ((LOS_START, LOS_END, 32.0, 7.62), (NMAC_START, NMAC_END, 10.0, 4.57)):
        began: dict[tuple[int, int], int] = {}
        intervals = set()
        for kind, i, j, at_ns, *_ in pairs:
            if kind == start_kind:
                began[(i - 1, j - 1)] = at_ns
            elif kind == end_kind:
                intervals.add((i - 1, j - 1, began.pop((i - 1, j - 1)), at_ns))
        reference = _brute_force(paths, sim.scenario.separation, h, v)
        assert len(reference) > 10, "the run must hold some encounters"
        assert intervals == reference, EventKind.Name(start_kind)
    in_conflict: set[tuple[int, int]] = set()
    by_time: dict[int, list[tuple[int, int, int]]] = {}
    for kind, i, j, at_ns, *_, open_at_end in pairs:
        if kind in (CONFLICT_START, CONFLICT_END) and not open_at_end:
            by_time.setdefault(at_ns, []).append((kind, i - 1, j - 1))
    for at_ns, expected in conflict_checks:
        for kind, i, j in by_time.get(at_ns, []):
            (in_conflict.add if kind == CONFLICT_START else in_conflict.discard)((i, j))
        assert in_conflict == expected, at_ns
    assert max(len(c) for _, c in conflict_checks) > 10


def test_a_pair_row_of_another_kind_or_ragged_columns_is_left_out_not_a_crash() -> None:
    batch = EventBatch()
    p = batch.pairs
    p.kind.extend([EventKind.EVENT_LOS_START, EventKind.EVENT_COLLIDED, EventKind.EVENT_LOS_END])
    p.uav.extend([1, 1, 1])
    p.other_uav.extend([2, 2, 2])
    p.sim_time_ns.extend([1, 2, 3])
    p.distance_m.extend([0.0, 0.0, 5.0])
    p.severity.extend([0.0, 0.0])  # one short: the last row has no severity
    p.time_to_los_s.extend([0.0, 0.0, 0.0])
    p.open_at_end.extend([False, False, False])
    assert [(k, u, o) for k, u, o, *_ in pair_events(batch)] == [(EventKind.EVENT_LOS_START, 1, 2)]
