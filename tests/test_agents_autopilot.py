"""The autopilots against the world's own vehicles (world.flight: the inner loop and the point mass).

    a = F/m + (0, 0, -g) - (drag/m) v,  semi-implicit Euler, dt = 0.02 s, ground at z = 0

One tick here is one physics step (a control period equal to the step), unless a test says otherwise.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import DT_S, STEP_NS, TICKS_PER_S, PointMassWorld, autopilots, first_tick, fly, uav

from agents.core.plan import Mode
from utsim import messages
from utsim.scenario import UavType
from utsim.scenario.values import GRAVITY_MPS2
from world.control import ControlGains, clip_thrust


@pytest.mark.parametrize("speed_mps, mass_kg", [(5.0, 1.5), (5.0, 4.0), (12.0, 1.5)])
def test_a_130_m_move_arrives_without_overshoot_and_stays(speed_mps: float, mass_kg: float) -> None:
    start = np.array([0.0, 0.0, 40.0])
    target = np.array([90.0, 90.0, 55.0])  # 128 m away, diagonally, climbing
    # The file's y is up: "move xX yY zZ" is world (X, Z, Y).
    craft = uav(1, start, [f"setSpeed {speed_mps}", f"move x{target[0]} y{target[2]} z{target[1]}"],
                kind=UavType(mass_kg=mass_kg))
    world = PointMassWorld([craft])
    log = fly(autopilots([craft]), world, 130 / speed_mps + 15)

    positions = np.array([obs.position[0] for obs, _ in log])
    heading = (target - start) / np.linalg.norm(target - start)
    beyond_m = (positions - target) @ heading
    assert beyond_m.max() < 1.0
    done = first_tick(log, messages.PLAN_DONE)
    assert done is not None
    after = positions[done:]
    assert np.linalg.norm(after - target, axis=1).max() < 0.3
    speeds = np.array([np.linalg.norm(obs.velocity[0]) for obs, _ in log])
    assert speeds.max() < speed_mps * 1.05
    assert np.linalg.norm(world.position[0] - target) < 0.05


def test_a_derivative_term_does_not_spoil_convergence() -> None:
    craft = uav(1, (0, 0, 30), ["move x40 y30 z0"])
    world = PointMassWorld([craft])
    world.flight.gains = ControlGains(kd=0.3)
    log = fly(autopilots([craft]), world, 15)
    assert max(obs.position[0, 0] for obs, _ in log) < 41.0
    assert np.linalg.norm(world.position[0] - (40, 0, 30)) < 0.3


def test_a_heavier_uav_than_modelled_still_holds_its_target() -> None:
    """The integral term absorbs what the feed-forward gets wrong (here 10 % of the weight)."""
    craft = uav(1, (0, 0, 30), ["move x20 y30 z0"])
    world = PointMassWorld([craft], mass_factor=1.1)
    fly(autopilots([craft]), world, 20)
    assert np.linalg.norm(world.position[0] - (20, 0, 30)) < 0.3


def test_takeoff_then_land_reaches_the_ground_and_idles_powered() -> None:
    craft = uav(1, (5, 5, 0), ["takeoff 12", "land"])
    world = PointMassWorld([craft])
    log = fly(autopilots([craft]), world, 30)

    heights = np.array([obs.position[0, 2] for obs, _ in log])
    assert abs(heights.max() - 12.0) < 0.3
    assert not world.airborne()[0]
    assert np.allclose(world.position[0, :2], (5, 5), atol=0.05)
    last = log[-1][1]
    assert np.all(last.velocity == 0.0)
    assert last.flags[0] == messages.POWERED | messages.PLAN_DONE  # the motors stopped (no MOTORS)
    descent = np.array([obs.velocity[0, 2] for obs, _ in log])
    assert descent.min() > -1.6  # about 1.5 m/s down, slowing near the ground
    touchdown = next(i for i, (obs, _) in enumerate(log) if i > 10 and obs.position[0, 2] == 0.0)
    assert -0.5 < log[touchdown - 1][0].velocity[0, 2] < 0.0


def test_power_off_stops_the_motors_and_the_uav_falls() -> None:
    craft = uav(1, (0, 0, 20), ["wait 1", "powerOff"])
    world = PointMassWorld([craft])
    log = fly(autopilots([craft]), world, 3)

    off = first_tick(log, messages.PLAN_DONE)
    assert off == TICKS_PER_S
    for _, cmd in log[off:]:
        assert np.all(cmd.velocity == 0.0)
        assert cmd.flags[0] == messages.PLAN_DONE
    assert all(cmd.flags[0] & messages.POWERED for _, cmd in log[:off])
    fallen_m = log[off][0].position[0, 2] - log[off + TICKS_PER_S][0].position[0, 2]
    assert 0.9 * 0.5 * GRAVITY_MPS2 < fallen_m < 0.5 * GRAVITY_MPS2 + 0.2  # free fall (and a little drag)


def test_a_collided_uav_stops_its_motors_and_counts_as_done() -> None:
    craft = uav(1, (0, 0, 20), ["move x50 y20 z0"])
    world = PointMassWorld([craft])
    pilots = autopilots([craft], period_s=0.1)
    fly(pilots, world, 1)
    world.collided[0] = True
    command = pilots.step(world.observe())
    assert np.all(command.velocity == 0.0) and not command.flags[0] & messages.MOTORS
    assert command.flags[0] & messages.PLAN_DONE
    assert not fly(pilots, world, 1)[-1][1].transmissions


def test_thrust_is_clipped_keeping_vertical_support_first() -> None:
    force = np.array([[30.0, 40.0, 10.0], [0.0, 0.0, 80.0], [3.0, 4.0, 5.0], [1.0, 0.0, -5.0]])
    cut = [clip_thrust(*f, 20.0) for f in force.tolist()]
    clipped, hit = np.array([c[:3] for c in cut]), np.array([c[3] for c in cut])
    assert np.allclose(clipped[0], (6.0 * np.sqrt(3), 8.0 * np.sqrt(3), 10.0))
    assert np.allclose(clipped[1], (0.0, 0.0, 20.0))
    assert np.allclose(clipped[2], force[2])
    assert np.allclose(clipped[3], (1.0, 0.0, 0.0))
    assert hit.tolist() == [True, True, False, True]
    assert np.all(np.linalg.norm(clipped, axis=1) <= 20.0 + 1e-9)


def test_the_battery_drains_by_hover_power_times_thrust_over_weight() -> None:
    kind = UavType(battery_wh=10.0, hover_power_w=180.0)
    craft = uav(1, (0, 0, 10), [], kind=kind)
    world = PointMassWorld([craft])
    log = fly(autopilots([craft]), world, 10)
    # Hovering pushes m g: 180 W out of 10 Wh, for the periods the world has reported (all but the last).
    flown_s = (len(log) - 1) * DT_S
    assert log[-1][1].battery[0] == pytest.approx(1.0 - 180.0 * flown_s / 3600 / 10.0, rel=1e-5)


# -- plan sequencing ---------------------------------------------------------------------------

def test_a_uav_without_commands_is_done_from_the_start_and_hovers() -> None:
    craft = uav(1, (3, 4, 25))
    world = PointMassWorld([craft])
    log = fly(autopilots([craft]), world, 5)
    assert all(cmd.flags[0] == messages.POWERED | messages.PLAN_DONE | messages.MOTORS for _, cmd in log)
    assert np.linalg.norm(world.position[0] - (3, 4, 25)) < 0.01


def test_wait_lasts_its_seconds_of_sim_time() -> None:
    craft = uav(1, (0, 0, 10), ["wait 1.5"])
    log = fly(autopilots([craft]), PointMassWorld([craft]), 3)
    assert first_tick(log, messages.PLAN_DONE) == int(1.5 * TICKS_PER_S)


def test_commands_run_in_order_setspeed_move_wait_land() -> None:
    craft = uav(1, (0, 0, 10), ["setSpeed 3", "move x30 y10 z0", "wait 2", "land"])
    pilots = autopilots([craft])
    world = PointMassWorld([craft])
    modes: list[tuple[int, Mode]] = []
    log = []
    for _ in range(40 * TICKS_PER_S):
        obs = world.observe()
        cmd = pilots.step(obs)
        log.append((obs, cmd))
        mode = Mode(pilots.nav.mode[0])
        if not modes or modes[-1][1] != mode:
            modes.append((obs.tick, mode))
        world.apply(cmd)

    assert [m for _, m in modes] == [Mode.MOVE, Mode.HOLD, Mode.LAND, Mode.IDLE]
    (_, _), (arrived, _), (landing, _), (landed, _) = modes
    assert landing - arrived == 2 * TICKS_PER_S
    speeds = [np.linalg.norm(obs.velocity[0]) for obs, _ in log[:arrived]]
    assert 2.9 < max(speeds) < 3.15
    assert np.linalg.norm(log[arrived][0].position[0] - (30, 0, 10)) < 0.3
    assert first_tick(log, messages.PLAN_DONE) == landed
    assert not world.airborne()[0]


def test_power_on_after_power_off_in_the_air_holds_where_it_is() -> None:
    craft = uav(1, (0, 0, 50), ["powerOff", "wait 0.5", "powerOn", "wait 5"])
    world = PointMassWorld([craft])
    log = fly(autopilots([craft]), world, 6)
    resumed = int(0.5 * TICKS_PER_S)
    assert log[resumed][1].flags[0] & messages.POWERED
    assert abs(world.position[0, 2] - log[resumed][0].position[0, 2]) < 0.3


# -- periodic broadcast ------------------------------------------------------------------------

def test_periodic_broadcasts_go_out_every_period_with_sender_sequence_ids() -> None:
    uavs = [uav(2, (10, 0, 20)), uav(1, (0, 0, 20), ["move x100 y20 z0"]), uav(3, (0, 5, 20), powered=False)]
    pilots = autopilots(uavs, period_s=5.0)
    log = fly(pilots, PointMassWorld(sorted(uavs, key=lambda u: u.id)), 16)

    sent = [(obs.tick, m) for obs, cmd in log for m in cmd.transmissions]
    assert sorted({tick for tick, _ in sent}) == [250, 500, 750]
    assert [(m.sender, m.msg_id) for tick, m in sent if tick == 250] == [(1, 1 << 32 | 1), (2, 2 << 32 | 1)]
    assert [m.msg_id for _, m in sent if m.sender == 1] == [1 << 32 | 1, 1 << 32 | 2, 1 << 32 | 3]
    for tick, m in sent:
        assert m.kind == messages.MessageKind.Value("MESSAGE_PERIODIC")
        assert m.receiver == 0 and m.tick == tick and m.sim_time_ns == tick * STEP_NS
        assert m.priority == 1 and 0.9 < m.battery < 1.0
    moving = next(m for _, m in sent if m.sender == 1)
    assert moving.speed_mps == pytest.approx(5.0, abs=0.05)
    assert (moving.direction.x, moving.direction.y, moving.direction.z) == pytest.approx((1, 0, 0), abs=1e-3)
    hovering = next(m for _, m in sent if m.sender == 2)
    assert (hovering.direction.x, hovering.direction.y, hovering.direction.z) == (0, 0, 0)
    assert (hovering.position.x, hovering.position.y, hovering.position.z) == pytest.approx((10, 0, 20), abs=1e-3)


@pytest.mark.parametrize("period_s, expected_ticks", [
    (0.1, [5, 10, 15]),    # an exact number of steps
    (0.05, [3, 6, 9]),     # 2.5 steps: rounded up to 3
    (0.001, [1, 2, 3]),    # shorter than a step: every tick
])
def test_the_period_is_rounded_to_whole_steps(period_s: float, expected_ticks: list[int]) -> None:
    craft = uav(1, (0, 0, 10))
    log = fly(autopilots([craft], period_s=period_s), PointMassWorld([craft]), 0.4)
    assert [obs.tick for obs, cmd in log if cmd.transmissions][:3] == expected_ticks


def test_a_host_joining_late_broadcasts_at_the_next_multiple_of_the_period() -> None:
    craft = uav(1, (0, 0, 10))
    pilots = autopilots([craft], period_s=5.0)
    world = PointMassWorld([craft])
    late_ns = 7_000_000_000
    ticks = []
    for _ in range(5 * TICKS_PER_S):
        obs = world.observe(late_ns)
        command = pilots.step(obs)
        if command.transmissions:
            ticks.append(obs.sim_time_ns)
        world.apply(command)
    assert ticks == [10_000_000_000]
