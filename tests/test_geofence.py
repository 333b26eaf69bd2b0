"""The geofence (agents.safety.geofence), as PX4 main keeps it, and its MAVLink protocol.

Closed forms first: PX4's jerk-limited stop from a hover (a0 = max(MPC_ACC_HOR, MPC_ACC_HOR_MAX)
= 5 m/s^2 forward, deceleration up to MPC_ACC_HOR = 3 m/s^2, jerk MPC_JERK_AUTO = 4 m/s^3):
T1 = (-3 - 5) / -4 = 2 s, T3 = -5/4 + 2 = 0.75 s, T2 = 0.875 / 3 s, 5.404 m in all. Then UAVs
flown at 5 m/s (setSpeed 5) toward a no-fly square whose west edge is x = 0: with GF_ACTION
hold and no prediction the breach is seen at the first 0.2 s check inside, and the UAV stops
within its braking distance past the edge; with GF_PREDICT it stops short of it. Then the
fence protocol in QGroundControl's exact upload sequence (GeoFenceManager::sendToVehicle):
MISSION_COUNT straight away, each item as MISSION_ITEM_INT in MAV_FRAME_GLOBAL with
latitude and longitude x 1e7, param1 the vertex count (or the radius), param2 0, current =
(seq == 0), autocontinue 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import PointMassWorld, fly, uav
from pymavlink.dialects.v20 import common as mav
from test_mavlink_parts import GCS, Outbox, wire

from agents.autopilot import Autopilots
from agents.core.cmd import ACCEPTED, TEMPORARILY_REJECTED, Cmd
from agents.core.nav import HOLD_MODE, RTL_MODE, Driver
from agents.mavlink.mission_protocol import MissionProtocol
from agents.mavlink.telemetry import Telemetry
from agents.safety.geofence import NO_HOME, OUTSIDE, TOO_FAR, TOO_HIGH, braking_distance
from utsim import geo, messages
from utsim.scenario.model import Airspace, Zone

SQUARE = Zone("hospital", "no-fly", 0.0, 100.0, ((0.0, -20.0), (40.0, -20.0), (40.0, 20.0), (0.0, 20.0)))
"""A no-fly square whose west edge is x = 0 (world frame: x east, y north)."""
TOWARD = ("setSpeed 5", "move x200 y20 z0")
"""From x = -60 at 20 m: east at 5 m/s, through the square (scenario moves are Unity's x, y up, z north)."""


def pilots_in(airspace: Airspace, start: tuple[float, float, float] = (-60.0, 0.0, 20.0),
              commands: tuple[str, ...] = TOWARD, **params: float) -> tuple[Autopilots, PointMassWorld]:
    craft = uav(1, start, commands)
    pilots = Autopilots.for_uavs([craft], 5_000_000_000, airspace=airspace)
    for name, value in params.items():
        pilots.params.set(0, name, value)
    return pilots, PointMassWorld([craft])


def texts(pilots: Autopilots) -> list[str]:
    return [text for _, _, text in pilots.notices]


def test_the_braking_distance_from_a_hover_is_pxs_jerk_limited_stop_in_closed_form() -> None:
    t1, t3, t2 = 2.0, 0.75, 0.875 / 3.0
    x1 = 0.5 * 5.0 * t1 ** 2 - 4.0 * t1 ** 3 / 6.0              # from a = 5, jerk -4: v = 2, a = -3 after T1
    x2 = 2.0 * t2 - 0.5 * 3.0 * t2 ** 2                          # a = -3: v = 2 - 3 T2 = 1.125
    x3 = 1.125 * t3 - 0.5 * 3.0 * t3 ** 2 + 4.0 * t3 ** 3 / 6.0  # jerk +4 back to a = 0, v = 0
    assert braking_distance(np.array([0.0]), 5.0, 3.0, 4.0)[0] == pytest.approx(x1 + x2 + x3, abs=1e-9)
    assert x1 + x2 + x3 == pytest.approx(5.404, abs=1e-3)
    v = np.array([1.0, 5.0, 12.0])  # faster: longer, and longer than a stop at 3 m/s^2 from the start, v^2 / 6
    reach = braking_distance(v, 5.0, 3.0, 4.0)
    assert (np.diff(reach) > 0).all() and (reach > v ** 2 / 6.0 + 5.0).all()


@pytest.mark.parametrize("predict", [0, 1])
def test_a_uav_flying_at_a_no_fly_zone_with_hold_stops_within_its_braking_distance_of_the_edge(predict: int) -> None:
    pilots, world = pilots_in(Airspace((SQUARE,)), GF_PREDICT=predict)
    log = fly(pilots, world, 30.0)
    stop = braking_distance(np.array([5.0]), 5.0, 3.0, 4.0)[0] + 0.2 * 5.0
    x, deepest = world.position[0, 0], max(obs.position[0, 0] for obs, _ in log)
    # the breach is seen at the first 0.2 s check (1 m of flight) after the point tested crosses the edge
    if predict:  # the point its braking reaches crossed first, a braking distance ahead: it holds there, at the edge
        assert 0.0 <= x <= 1.0 + 0.1 and deepest <= 1.0 + 0.2
    else:  # seen inside, it holds where it was seen and brakes back to it: at most a braking distance deeper
        assert 0.0 <= x <= 1.0 + 0.1 and 1.0 < deepest <= 1.0 + stop
    assert np.hypot(*world.velocity[0, :2]) < 0.2 and abs(world.position[0, 2] - 20.0) < 1.0  # it holds there
    assert int(pilots.nav.flight_mode[0]) == HOLD_MODE and pilots.nav.driver[0] == Driver.OPERATOR
    assert texts(pilots) == [OUTSIDE] and not log[-1][1].flags[0] & messages.PLAN_DONE  # held, not done
    assert [e.detail for e in pilots.command_events() if "geofence" in e.detail] == ["geofence breach: ACCEPTED"]


def test_return_holds_for_com_fail_act_t_then_lands_at_home_and_the_scripted_uav_is_done() -> None:
    pilots, world = pilots_in(Airspace((SQUARE,), geofence="return"))
    log = fly(pilots, world, 90.0)
    assert world.position[0, 2] == pytest.approx(0.0, abs=0.05)  # landed
    assert np.hypot(*(world.position[0, :2] - (-60.0, 0.0))) < 1.0  # at home
    assert log[-1][1].flags[0] & messages.PLAN_DONE  # the failsafe grounded it: its run is over
    assert [e.detail for e in pilots.command_events() if "geofence" in e.detail] == [
        "geofence breach: ACCEPTED", "geofence breach: ACCEPTED"]  # the hold, then the return


def test_a_return_waits_in_hold_com_fail_act_t_seconds_before_it_turns_home() -> None:
    pilots, world = pilots_in(Airspace((SQUARE,), geofence="return"), COM_FAIL_ACT_T=3.0)
    seen: list[tuple[float, int]] = []
    held: list[tuple[float, bool]] = []
    for _ in range(int(30.0 * 50)):
        obs = world.observe()
        world.apply(pilots.step(obs))
        seen.append((obs.sim_time_ns / 1e9, int(pilots.nav.flight_mode[0])))
        held.append((obs.sim_time_ns / 1e9, bool(pilots.geofence.took[0])))
    assert seen[next(i for i, (_, took) in enumerate(held) if took)][1] == HOLD_MODE
    hold_at = next(t for t, took in held if took)
    rtl_at = next(t for t, mode in seen if mode == RTL_MODE)
    assert rtl_at - hold_at == pytest.approx(3.0, abs=0.05)


def test_arming_inside_the_fence_is_refused_with_pxs_report_and_allowed_with_gf_action_none() -> None:
    pilots, world = pilots_in(Airspace((SQUARE,)), start=(20.0, 0.0, 0.0), commands=())
    pilots.nav.attended[0] = True  # a ground station flies it
    fly(pilots, world, 0.5)
    arm = Cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    assert pilots.handler.handle(0, arm) == TEMPORARILY_REJECTED
    assert texts(pilots)[-1] == OUTSIDE and not pilots.nav.armed[0]
    pilots.params.set(0, "GF_ACTION", 0)
    assert pilots.handler.handle(0, arm) == ACCEPTED


def test_the_distance_and_altitude_limits_from_home_hold_the_uav_at_them() -> None:
    far, world = pilots_in(Airspace(), GF_MAX_HOR_DIST=30.0)  # flies east from home, no zones at all
    fly(far, world, 30.0)
    assert texts(far) == [TOO_FAR]
    assert 30.0 <= world.position[0, 0] + 60.0 <= 30.0 + 1.0 + braking_distance(np.array([5.0]), 5, 3, 4)[0] + 1.0
    high, world = pilots_in(Airspace(), start=(0.0, 0.0, 0.0), commands=("takeOff 40",), GF_MAX_VER_DIST=15.0)
    fly(high, world, 30.0)
    assert texts(high)[-1] == TOO_HIGH and 15.0 <= world.position[0, 2] < 25.0


def test_a_zone_above_the_uav_or_out_of_its_window_is_no_breach_and_a_restricted_zone_is_no_fence() -> None:
    above = Zone("above", "no-fly", 50.0, 100.0, SQUARE.polygon)
    later = Zone("later", "no-fly", 0.0, 100.0, SQUARE.polygon, active_from_s=300.0)
    restricted = Zone("stadium", "restricted", 0.0, 100.0, SQUARE.polygon)
    for zone in (above, later, restricted):
        pilots, world = pilots_in(Airspace((zone,)))
        fly(pilots, world, 50.0)
        assert world.position[0, 0] > 150.0 and texts(pilots) == [], zone.name


def fence_items(origin: geo.GeoOrigin, corners: list[tuple[float, float]], command: int,
                circle_radius_m: float | None = None) -> list[mav.MAVLink_message]:
    """QGroundControl's MISSION_ITEM_INT of a polygon (or one circle), frame MAV_FRAME_GLOBAL, seq from 0."""
    out = []
    for seq, (east, north) in enumerate(corners):
        lat, lon, _ = geo.enu_to_geodetic(origin, np.array([east, north, 0.0]))
        p1 = circle_radius_m if circle_radius_m is not None else float(len(corners))
        out.append(mav.MAVLink_mission_item_int_message(
            1, 1, seq, mav.MAV_FRAME_GLOBAL, command, int(seq == 0), 0, p1, 0, 0, 0, round(float(lat) * 1e7),
            round(float(lon) * 1e7), 0.0, mav.MAV_MISSION_TYPE_FENCE))
    return out


def upload(missions: MissionProtocol, out: Outbox, items: list[mav.MAVLink_message],
           said: list[str] | None = None) -> mav.MAVLink_message:
    """QGroundControl's upload: MISSION_COUNT, then each item the vehicle asks for; the vehicle's last answer (and
    into `said` the STATUSTEXTs that came with it)."""
    missions.on_count(wire(mav.MAVLink_mission_count_message(1, 1, len(items), mav.MAV_MISSION_TYPE_FENCE)), GCS)
    for _ in range(len(items) + 1):
        sent = [m for m, _ in out.take()]
        if said is not None:
            said += [m.text for m in sent if m.get_type() == "STATUSTEXT"]
        last = sent[-1]
        if last.get_type() != "MISSION_REQUEST_INT":
            return last
        assert last.mission_type == mav.MAV_MISSION_TYPE_FENCE
        missions.on_item_int(wire(items[last.seq]), GCS)
    raise AssertionError("the upload did not end")


def test_a_fence_uploaded_in_qgroundcontrols_sequence_replaces_the_scenarios_and_its_breach_is_reported() -> None:
    pilots, world = pilots_in(Airspace((SQUARE,)))
    world.apply(pilots.step(world.observe()))
    out = Outbox()
    missions = MissionProtocol(pilots, 0, 1, out, Telemetry(pilots, 0))
    # a ground station reads the scenario's fence first (QGroundControl does on connect): one polygon of 4
    missions.on_request_list(wire(mav.MAVLink_mission_request_list_message(1, 1, mav.MAV_MISSION_TYPE_FENCE)), GCS)
    (count, _), = out.take()
    assert (count.count, count.mission_type) == (4, mav.MAV_MISSION_TYPE_FENCE)
    missions.on_request_int(wire(mav.MAVLink_mission_request_int_message(1, 1, 0, mav.MAV_MISSION_TYPE_FENCE)), GCS)
    (first, _), = out.take()
    assert (first.command, first.param1) == (mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, 4.0)
    # the operator's fence: a circle of 30 m about x = 100 (the square is gone)
    circle = fence_items(pilots.handler.origin, [(100.0, 0.0)], mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 30.0)
    ack = upload(missions, out, circle)
    assert (ack.get_type(), ack.type, ack.mission_type) == ("MISSION_ACK", mav.MAV_MISSION_ACCEPTED,
                                                            mav.MAV_MISSION_TYPE_FENCE)
    fly(pilots, world, 40.0)
    assert 60.0 < world.position[0, 0] <= 70.0 + 1.0 + braking_distance(np.array([5.0]), 5, 3, 4)[0]
    assert texts(pilots) == [OUTSIDE]
    missions.on_request_list(wire(mav.MAVLink_mission_request_list_message(1, 1, mav.MAV_MISSION_TYPE_FENCE)), GCS)
    missions.on_request_int(wire(mav.MAVLink_mission_request_int_message(1, 1, 0, mav.MAV_MISSION_TYPE_FENCE)), GCS)
    (count, _), (item, _) = out.take()
    assert (count.count, item.command, item.param1, item.frame) == (
        1, mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 30.0, mav.MAV_FRAME_GLOBAL)
    assert (item.x, item.y) == (circle[0].x, circle[0].y)
    # SYS_STATUS: the geofence health bit is clear while in breach (MAVProxy says so)
    assert not Telemetry(pilots, 0).sys_status().onboard_control_sensors_health & mav.MAV_SYS_STATUS_GEOFENCE


def test_bad_fence_items_end_the_upload_with_pxs_result_and_the_old_fence_stays() -> None:
    pilots, world = pilots_in(Airspace((SQUARE,)))
    world.apply(pilots.step(world.observe()))
    out = Outbox()
    missions = MissionProtocol(pilots, 0, 1, out, Telemetry(pilots, 0))
    origin = pilots.handler.origin
    two = fence_items(origin, [(100.0, 0.0), (120.0, 0.0)], mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
    assert upload(missions, out, two).type == mav.MAV_MISSION_ERROR  # PX4's "Fence: too few vertices"
    waypoint = fence_items(origin, [(100.0, 0.0)], mav.MAV_CMD_NAV_WAYPOINT, 0.0)
    assert upload(missions, out, waypoint).type == mav.MAV_MISSION_UNSUPPORTED
    local = fence_items(origin, [(100.0, 0.0)], mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 30.0)
    local[0].frame = mav.MAV_FRAME_LOCAL_NED
    assert upload(missions, out, local).type == mav.MAV_MISSION_UNSUPPORTED_FRAME
    missions.on_count(wire(mav.MAVLink_mission_count_message(1, 1, 65, mav.MAV_MISSION_TYPE_FENCE)), GCS)
    (full, _), = out.take()
    assert full.type == mav.MAV_MISSION_NO_SPACE
    assert pilots.geofence.fence(0).areas == (SQUARE,)  # none of them replaced it
    # an area that does not contain home is dropped after the upload was accepted, as PX4 does, with its words
    keep_in = fence_items(origin, [(100.0, 0.0)], mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 30.0)
    said: list[str] = []
    ack = upload(missions, out, keep_in, said)
    assert ack.type == mav.MAV_MISSION_ACCEPTED and pilots.geofence.fence(0).areas == ()
    assert said == [NO_HOME]
    # MISSION_CLEAR_ALL of the fence: no fence at all, the UAV flies through where the square was
    missions.on_clear_all(wire(mav.MAVLink_mission_clear_all_message(1, 1, mav.MAV_MISSION_TYPE_FENCE)), GCS)
    (cleared, _), = out.take()
    assert (cleared.type, cleared.mission_type) == (mav.MAV_MISSION_ACCEPTED, mav.MAV_MISSION_TYPE_FENCE)
    fly(pilots, world, 40.0)
    assert world.position[0, 0] > 100.0 and texts(pilots) == []


def test_the_scenarios_geofence_action_is_read_written_back_and_checked_by_name(tmp_path: Path) -> None:
    from test_airspace import HOSPITAL, scenario_bytes

    from utsim.errors import ScenarioError
    from utsim.scenario import load, loads
    from utsim.scenario.writer import dumps

    data = scenario_bytes(HOSPITAL).replace(b"<airspace>", b'<airspace geofence="return">')
    scenario = loads(data, "city.xml")
    assert scenario.airspace.geofence == "return" and loads(dumps(scenario), "again.xml") == scenario
    pilots = Autopilots.for_scenario(scenario, [u.id for u in scenario.uavs])
    assert pilots.params.get(0, "GF_ACTION") == 3
    assert Autopilots.for_scenario(loads(scenario_bytes(HOSPITAL), "d.xml"), [1]).params.get(0, "GF_ACTION") == 2
    bad = tmp_path / "bad.xml"
    bad.write_bytes(scenario_bytes(HOSPITAL).replace(b"<airspace>", b'<airspace geofence="sometimes">'))
    with pytest.raises(ScenarioError, match="geofence") as info:
        load(bad)
    assert info.value.line == 5 and "\n" not in str(info.value)
