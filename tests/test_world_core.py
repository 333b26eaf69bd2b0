"""The world's simulation stepped alone (world.core), as the service steps it, without zenoh.

Two UAVs of the paper's basic type fly head-on at each other from 20 m apart, commanded by
one agent host's AgentSteps; a third, which another host holds where it is, is commanded by the first too.
"""

from __future__ import annotations

import numpy as np
from helpers import uav

from utsim.messages import COLLIDED, LOST, MOTORS, PLAN_DONE, POWERED, AgentStep, EventKind
from utsim.scenario.model import Scenario
from world.core import Simulation
from world.fleet import Fleet
from world.scene import Scene


def simulation(third_powered: bool = True) -> Simulation:
    uavs = (uav(1, (0, 0, 10)), uav(2, (20, 0, 10)), uav(3, (0, 40, 10), powered=third_powered))
    scenario = Scenario(path="head-on.xml", name="head-on", uavs=uavs, objects=())
    fleet = Fleet.from_scenario(scenario)
    return Simulation(scenario, fleet, Scene(scenario.objects, inflate_m=float(fleet.radius_m.max())), seed=1)


def step(tick: int, ids: list[int], velocities: list[tuple[float, float, float]], host: str = "h1") -> AgentStep:
    n = len(ids)
    return AgentStep(tick=tick, host=host, ids=np.array(ids, np.uint32), velocity=np.array(velocities, np.float32),
                     flags=np.full(n, POWERED | MOTORS, np.uint32), battery=np.ones(n, np.float32))


def test_a_simulation_alone_flies_the_answers_collides_senses_and_frames_each_tick() -> None:
    sim = simulation()
    owned = {"agents/h1": np.array([0, 1]), "agents/h2": np.array([2])}
    frames, events = [], []
    for tick in range(300):
        answers = {"agents/h1": step(tick, [1, 2, 3], [(4, 0, 0), (-4, 0, 0), (0, 4, 0)]),  # UAV 3 is not h1's
                   "agents/h2": step(tick, [3], [(0, 0, 0)], "h2")}
        sim.take_answers(answers, lambda who: owned[who])
        sim.physics(tick + 1)
        frames.append(sim.frame(tick + 1, sorted(answers)))
        sim.sense()
        batch = sim.take_events(tick + 1)
        if batch is not None:
            events += [(batch.tick, e.kind, e.uav, e.other) for e in batch.events]
        if frames[-1].status[0] & COLLIDED:
            break
    frame = frames[-1]
    assert (frame.status[:2] & COLLIDED).all() and not frame.status[2] & COLLIDED
    assert frame.step_ns == sim.step_ns and frame.sim_time_ns == frame.tick * sim.step_ns
    assert list(frame.answered) == ["agents/h1", "agents/h2"]
    gap = float(np.linalg.norm(frame.position[0] - frame.position[1]))
    assert gap <= 2 * float(sim.fleet.radius_m[0]) + 0.5  # they met
    assert np.allclose(frame.position[2], (0, 40, 10), atol=0.2)  # h2 holds it; h1's command for it is refused
    assert sim.foreign_commands == frame.tick  # one refused command per tick
    kinds = {(kind, uav) for _, kind, uav, _ in events}
    assert {(EventKind.EVENT_COLLIDED, 1), (EventKind.EVENT_COLLIDED, 2)} <= kinds
    detected = [t for t, kind, uav, other in events if kind == EventKind.EVENT_DETECTED and uav == 1]
    collided = [t for t, kind, uav, _ in events if kind == EventKind.EVENT_COLLIDED and uav == 1]
    assert detected and detected[0] < collided[0]  # it saw the other coming before they met
    assert sim.take_events(frame.tick + 1) is None  # every event was taken once


def test_a_run_whose_last_uavs_are_lost_is_not_done_until_a_frame_has_shown_them_lost() -> None:
    sim = simulation()
    sim.fleet.status[:2] |= PLAN_DONE
    assert not sim.all_done()
    sim.mark_lost(np.array([2]))
    assert sim.fleet.done.all() and not sim.all_done()  # done, but no frame has shown UAV 3 lost yet
    frame = sim.frame(1, [])
    assert frame.status[2] & LOST and sim.all_done()


def test_uavs_that_start_in_the_air_hover_until_their_host_first_answers() -> None:
    """A real-time world does not wait for a host: one whose first answers are late (or cut off) must
    not see its UAVs fall meanwhile. An airborne powered UAV hovers, one without power does not."""
    sim = simulation(third_powered=False)
    for tick in range(50):  # a second of nothing from any host
        sim.take_answers({}, lambda who: np.array([], dtype=np.int64))
        sim.physics(tick + 1)
    frame = sim.frame(50, [])
    assert np.allclose(frame.position[:2], [(0, 0, 10), (20, 0, 10)], atol=0.05)
    assert frame.position[2][2] < 9.0  # unpowered: it falls
    assert (frame.status[:2] & MOTORS).all() and not frame.status[2] & (MOTORS | POWERED)


def test_the_end_reason_says_how_the_uavs_ended() -> None:
    sim = simulation()
    status = sim.fleet.status
    status[:] = PLAN_DONE
    assert sim.how_done() == "all UAVs done"
    status[1] |= COLLIDED
    assert sim.how_done() == "all UAVs done (2 finished, 1 collided)" and not sim.none_finished_lost
    status[0] |= COLLIDED
    status[2] |= COLLIDED
    assert sim.how_done() == "all UAVs collided or lost (3 collided)" and not sim.none_finished_lost  # an outcome
    status[0] |= LOST
    status[2] |= LOST
    assert sim.how_done() == "all UAVs collided or lost (1 collided, 2 lost)" and sim.none_finished_lost
