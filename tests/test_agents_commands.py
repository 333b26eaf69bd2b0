"""Scenario actions run through the MAVLink command handler; the battery failsafe; refused commands."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import SOURCE, TICKS_PER_S, PointMassWorld, fly, uav
from pymavlink.dialects.v20 import common as mav

from agents.autopilot import Autopilots
from agents.core.cmd import Cmd
from agents.core.nav import LAND_MODE, OFFBOARD_MODE, RTL_MODE, Mode
from utsim import messages
from utsim.proto.utsim_pb2 import MESSAGE_EMERGENCY
from utsim.scenario import Action, UavType
from utsim.scenario.model import Station

PAD = Station("pad", (30.0, 20.0, 0.0), 10.0, SOURCE)


def pilots_for(uavs: list, stations: tuple[Station, ...] = ()) -> Autopilots:
    return Autopilots.for_uavs(uavs, 5_000_000_000, stations=stations)


def test_the_plan_issues_mav_commands_through_the_handler(monkeypatch: pytest.MonkeyPatch) -> None:
    craft = uav(1, (0, 0, 0), ["setSpeed 4", "takeoff 10", "move x5 y10 z5", "wait 1", "land"])
    pilots = pilots_for([craft])
    issued: list[int] = []
    handle = pilots.handler.handle
    monkeypatch.setattr(pilots.handler, "handle", lambda row, cmd, driver, note="": issued.append(cmd.command)
                        or handle(row, cmd, driver))
    world = PointMassWorld([craft])
    fly(pilots, world, 30)
    assert issued == [mav.MAV_CMD_DO_CHANGE_SPEED, mav.MAV_CMD_COMPONENT_ARM_DISARM, mav.MAV_CMD_NAV_TAKEOFF,
                      mav.MAV_CMD_DO_REPOSITION, mav.MAV_CMD_NAV_LOITER_TIME, mav.MAV_CMD_NAV_LAND]
    assert np.allclose(world.position[0], (5, 5, 0), atol=0.1)
    assert not pilots.nav.armed[0]


def test_a_scripted_plan_flies_to_its_world_points_as_given_with_no_round_trip_through_wgs84(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The plan's moves and station flights are commands in world metres: the targets flown to are the
    scenario's numbers exactly, and nothing is converted to latitude and longitude and back (50 us a point)."""
    from utsim import geo

    def refused(*args: object) -> None:
        raise AssertionError("a scripted plan converted a point through WGS-84")

    monkeypatch.setattr(geo, "enu_to_geodetic", refused)
    monkeypatch.setattr(geo, "geodetic_to_enu", refused)
    craft = uav(1, (0, 0, 10), ["move x0.1 y12.3 z-7.7", "gotoStation pad"])
    pilots = pilots_for([craft], (PAD,))
    targets: list[tuple[float, ...]] = []
    handle = pilots.handler.handle

    def handled(row: int, cmd: Cmd, driver: int, note: str = "") -> int:
        result = handle(row, cmd, driver)
        if cmd.command == mav.MAV_CMD_DO_REPOSITION:
            targets.append(tuple(pilots.nav.target[row].tolist()))
        return result

    monkeypatch.setattr(pilots.handler, "handle", handled)
    world = PointMassWorld([craft])
    fly(pilots, world, 40)
    assert len(targets) == 2 and targets[0] == (0.1, -7.7, 12.3)  # bit for bit
    assert targets[1][:2] == PAD.position[:2] and targets[1][2] > PAD.position[2]  # over the pad, then down
    assert np.allclose(world.position[0], PAD.position, atol=0.1)


def test_goto_station_flies_there_lands_and_recharges() -> None:
    craft = uav(1, (0, 0, 10), ["gotoStation pad", "recharge"], kind=UavType(battery_wh=1.0))
    pilots = pilots_for([craft], (PAD,))
    world = PointMassWorld([craft])
    log = fly(pilots, world, 30)
    assert np.allclose(world.position[0], PAD.position, atol=0.1)
    assert min(cmd.battery[0] for _, cmd in log) < 0.9
    assert log[-1][1].battery[0] == 1.0
    assert log[-1][1].flags[0] & messages.PLAN_DONE
    assert pilots.plan.skipped == 0


def test_recharge_away_from_a_station_is_skipped_and_the_plan_goes_on() -> None:
    craft = uav(1, (0, 0, 10), ["recharge", "move x3 y10 z0"])
    pilots = pilots_for([craft], (PAD,))
    world = PointMassWorld([craft])
    fly(pilots, world, 8)
    assert pilots.plan.skipped == 1
    assert np.allclose(world.position[0], (3, 0, 10), atol=0.3)


def test_set_altitude_keeps_the_horizontal_target_and_set_heading_flies_on() -> None:
    craft = uav(1, (0, 0, 10), ["setAltitude 25", "setSpeed 3", "setHeading 90", "wait 4"])
    pilots = pilots_for([craft])
    world = PointMassWorld([craft])
    log = fly(pilots, world, 20)
    climbed = next(i for i, (obs, _) in enumerate(log) if abs(obs.position[0, 2] - 25) < 0.3)
    assert np.allclose(log[climbed][0].position[0, :2], (0, 0), atol=0.1)
    assert pilots.nav.flight_mode[0] == OFFBOARD_MODE and pilots.nav.mode[0] == Mode.VELOCITY
    v = log[-1][0].velocity[0]
    assert v == pytest.approx((3, 0, 0), abs=0.1)


def test_an_action_the_agents_cannot_run_is_logged_and_skipped() -> None:
    class Dance(Action):
        pass

    craft = uav(1, (0, 0, 10), ["move x2 y10 z0"])
    craft = type(craft)(**{**craft.__dict__, "actions": (Dance("dance", SOURCE),) + craft.actions})
    pilots = pilots_for([craft])
    world = PointMassWorld([craft])
    fly(pilots, world, 6)
    assert pilots.plan.skipped == 1
    assert np.allclose(world.position[0], (2, 0, 10), atol=0.3)


@pytest.mark.parametrize("action, mode", [(3, RTL_MODE), (2, LAND_MODE)])
def test_critical_battery_returns_or_lands_and_transmits_an_emergency(action: int, mode: int) -> None:
    craft = uav(1, (0, 0, 0), ["takeoff 10", "move x20 y10 z0", "wait 100"], kind=UavType(battery_wh=2.0))
    pilots = pilots_for([craft])
    pilots.params.set(0, "COM_LOW_BAT_ACT", action)
    pilots.params.set(0, "BAT_CRIT_THR", 0.7)
    pilots.params.set(0, "RTL_RETURN_ALT", 10.0)
    world = PointMassWorld([craft])
    log = fly(pilots, world, 45)
    emergencies = [m for _, cmd in log for m in cmd.transmissions if m.kind == MESSAGE_EMERGENCY]
    assert len(emergencies) == 1 and emergencies[0].sender == 1 and emergencies[0].battery <= 0.7
    assert pilots.nav.flight_mode[0] == mode
    assert any(cmd.flags[0] & messages.EMERGENCY for _, cmd in log)
    assert not world.airborne()[0]
    expected_xy = (0, 0) if mode == RTL_MODE else None
    if expected_xy:
        assert np.allclose(world.position[0, :2], expected_xy, atol=0.1)


def test_commands_that_cannot_be_obeyed_are_refused() -> None:
    pilots = pilots_for([uav(1, (0, 0, 0), powered=False), uav(2, (0, 0, 0))])
    world = PointMassWorld([uav(1, (0, 0, 0)), uav(2, (0, 0, 0))])
    pilots.step(world.observe())
    h = pilots.handler
    assert h.handle(0, Cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)) == mav.MAV_RESULT_DENIED
    too_high = h.frames.amsl(pilots.fleet.max_elevation_m[1] + 1)
    assert h.handle(0, Cmd(mav.MAV_CMD_NAV_TAKEOFF)) == mav.MAV_RESULT_DENIED  # not powered
    assert h.handle(1, Cmd(mav.MAV_CMD_NAV_TAKEOFF, z=too_high)) == mav.MAV_RESULT_DENIED  # disarmed
    assert h.handle(1, Cmd(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH)) == mav.MAV_RESULT_DENIED
    assert h.handle(1, Cmd(mav.MAV_CMD_MISSION_START)) == mav.MAV_RESULT_DENIED  # no mission to fly
    assert h.handle(1, Cmd(12345)) == mav.MAV_RESULT_UNSUPPORTED
    assert h.handle(1, Cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)) == mav.MAV_RESULT_ACCEPTED
    assert h.handle(1, Cmd(mav.MAV_CMD_NAV_TAKEOFF, z=too_high)) == mav.MAV_RESULT_DENIED  # armed
    assert h.handle(1, Cmd(mav.MAV_CMD_DO_SET_MODE, 1.0, 9.0, 0.0)) == mav.MAV_RESULT_UNSUPPORTED
    assert TICKS_PER_S == 50
