"""MAVLink vehicles against a pymavlink ground station over loopback UDP (no zenoh).

The bench (tests/helpers/mavsim.py) steps the autopilots and a point-mass world in a thread;
the test thread is the ground station.
"""

from __future__ import annotations

import math
import socket
from collections.abc import Callable

import numpy as np
import pytest
from helpers import uav
from helpers.mavsim import Bench, command, until, wait_for
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from agents.autopilot import Autopilots
from agents.core.cmd import CMD_RECHARGE
from agents.core.nav import HOLD_MODE, LAND_MODE, MISSION_MODE, OFFBOARD_MODE, ORBIT_MODE, RTL_MODE, TAKEOFF_MODE
from agents.core.params import INT32, REAL32, SPECS, encode_value
from agents.errors import AgentError
from agents.mavlink import ftp
from agents.mavlink.config import MavlinkConfig
from agents.mavlink.endpoints import MavlinkEndpoints
from utsim import geo, messages
from utsim.geo import GeoOrigin
from utsim.scenario.model import Station
from utsim.scenario.values import Source

ORIGIN = GeoOrigin()


def geodetic(x: float, y: float, z: float) -> tuple[float, float, float]:
    lat, lon, alt = geo.enu_to_geodetic(ORIGIN, np.array([x, y, z]))
    return float(lat), float(lon), float(alt)


def test_heartbeat_identifies_a_px4_quadrotor_standing_by() -> None:
    with Bench([uav(1, (0, 0, 0)), uav(2, (5, 0, 0))]) as bench:
        gcs = bench.gcs()
        seen = {}
        while len(seen) < 2:
            hb = wait_for(gcs, "HEARTBEAT")
            seen[hb.get_srcSystem()] = hb
        for hb in seen.values():
            assert hb.get_srcComponent() == 1
            assert (hb.type, hb.autopilot) == (mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4)
            assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
            assert hb.custom_mode == HOLD_MODE and hb.system_status == mav.MAV_STATE_STANDBY
        pos = wait_for(gcs, "GLOBAL_POSITION_INT", where=lambda m: m.get_srcSystem() == 2)
        lat, lon, alt = geodetic(5, 0, 0)
        assert (pos.lat, pos.lon) == (round(lat * 1e7), round(lon * 1e7))
        assert abs(pos.alt - alt * 1000) < 5 and pos.relative_alt == 0
        gps = wait_for(gcs, "GPS_RAW_INT")
        assert gps.fix_type == 3 and gps.satellites_visible >= 8
        status = wait_for(gcs, "SYS_STATUS")
        assert status.onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK
        fence = mav.MAV_SYS_STATUS_GEOFENCE  # not breached (MAVProxy reads a clear bit as a breach)
        assert not status.onboard_control_sensors_present & fence and status.onboard_control_sensors_health & fence
        assert status.battery_remaining == 100 and status.voltage_battery == 16200
        landed = wait_for(gcs, "EXTENDED_SYS_STATE")
        assert landed.landed_state == mav.MAV_LANDED_STATE_ON_GROUND
        # No command list, but a ground station may fly it: waiting powered and disarmed, not "plan done", and
        # attended (the run does not end for it)
        with bench.lock:
            assert (bench.last_flags == messages.POWERED | messages.ATTENDED).all()


def test_request_message_autopilot_version_and_message_interval() -> None:
    with Bench([uav(1, (0, 0, 0))]) as bench:
        gcs = bench.gcs()
        wait_for(gcs, "HEARTBEAT")
        assert command(gcs, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
        version = wait_for(gcs, "AUTOPILOT_VERSION")
        for bit in (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2, mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
                    mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT, mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                    mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE):
            assert version.capabilities & bit
        for bit in (mav.MAV_PROTOCOL_CAPABILITY_FTP, mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY):  # not served
            assert not version.capabilities & bit
        assert command(gcs, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_HOME_POSITION) == 0
        wait_for(gcs, "HOME_POSITION")
        # ATTITUDE off, then GLOBAL_POSITION_INT at 50 Hz.
        assert command(gcs, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, -1) == 0
        assert command(gcs, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 20_000) == 0
        wait_for(gcs, "HEARTBEAT")
        times = []
        attitude = 0
        while len(times) < 40:
            m = wait_for(gcs, ["GLOBAL_POSITION_INT", "ATTITUDE"])
            if m.get_type() == "ATTITUDE":
                attitude += 1
            else:
                times.append(m.time_boot_ms)
        assert attitude == 0
        assert np.median(np.diff(times)) == 20


def test_unknown_and_impossible_commands_are_answered_once() -> None:
    with Bench([uav(1, (0, 0, 0), powered=False)]) as bench:
        gcs = bench.gcs()
        wait_for(gcs, "HEARTBEAT")
        assert command(gcs, 42424) == mav.MAV_RESULT_UNSUPPORTED
        assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_DENIED  # powered off
        assert command(gcs, mav.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 500) == mav.MAV_RESULT_DENIED  # disarmed
        # Garbage on the socket is dropped and counted; the vehicle still answers.
        port = bench.endpoints.vehicles[0].link.port
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as junk:
            junk.sendto(b"\xfd\x09\x00\x00garbage-garbage", ("127.0.0.1", port))
            junk.sendto(bytes(range(256)), ("127.0.0.1", port))
        assert command(gcs, 42425) == mav.MAV_RESULT_UNSUPPORTED
        until(lambda: bench.endpoints.counters()["garbage"] >= 1)
        # exactly one ack each, none extra: the next ack on the link is the next command's (acks keep their order)
        gcs.mav.command_long_send(1, 1, 42426, 0, 0, 0, 0, 0, 0, 0, 0)
        assert wait_for(gcs, "COMMAND_ACK").command == 42426


def test_params_list_read_and_set_change_behaviour() -> None:
    with Bench([uav(1, (0, 0, 0))]) as bench:
        gcs = bench.gcs()
        wait_for(gcs, "HEARTBEAT")
        gcs.mav.param_request_list_send(1, 1)
        values = {}
        first = wait_for(gcs, "PARAM_VALUE")
        values[first.param_id] = first
        while len(values) < first.param_count:
            m = wait_for(gcs, "PARAM_VALUE")
            values[m.param_id] = m
        assert {"MIS_TAKEOFF_ALT", "MPC_XY_CRUISE", "RTL_RETURN_ALT", "CAL_ACC0_ID", "CAL_GYRO0_ID", "CAL_MAG0_ID",
                "SYS_HITL", "MAV_SYS_ID", "BAT_CRIT_THR", "COM_OF_LOSS_T", "COM_OBL_RC_ACT"} <= set(values)
        sys_id = values["MAV_SYS_ID"]
        assert sys_id.param_type == mav.MAV_PARAM_TYPE_INT32
        assert mavutil.mavlink.MAVLink_param_value_message  # bytewise INT32, as PX4
        import struct
        assert struct.unpack("<i", struct.pack("<f", sys_id.param_value))[0] == 1
        gcs.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
        assert wait_for(gcs, "PARAM_VALUE", where=lambda m: m.param_id == "MIS_TAKEOFF_ALT").param_value == 2.5
        gcs.mav.param_request_read_send(1, 1, b"", values["RTL_RETURN_ALT"].param_index)
        assert wait_for(gcs, "PARAM_VALUE", where=lambda m: m.param_id == "RTL_RETURN_ALT").param_value == 60.0
        gcs.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 7.0, mav.MAV_PARAM_TYPE_REAL32)
        echo = wait_for(gcs, "PARAM_VALUE", where=lambda m: m.param_id == "MIS_TAKEOFF_ALT")
        assert echo.param_value == 7.0
        # The new takeoff altitude is what a takeoff without altitude climbs to.
        assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert command(gcs, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"), float("nan"),
                       float("nan")) == 0
        until(lambda: abs(bench.position()[2] - 7.0) < 0.3 and bench.pilots.nav.flight_mode[0] == HOLD_MODE)


def test_arm_takeoff_reposition_land_moves_the_uav() -> None:
    with Bench([uav(1, (0, 0, 0))]) as bench:
        gcs = bench.gcs()
        wait_for(gcs, "HEARTBEAT")
        assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        hb = wait_for(gcs, "HEARTBEAT", where=lambda m: m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb.system_status == mav.MAV_STATE_ACTIVE
        _, _, alt = geodetic(0, 0, 10)
        assert command(gcs, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"), float("nan"), alt) == 0
        wait_for(gcs, "HEARTBEAT", where=lambda m: m.custom_mode == TAKEOFF_MODE)
        until(lambda: abs(bench.position()[2] - 10) < 0.3)
        lat, lon, alt = geodetic(20, 10, 15)
        gcs.mav.command_int_send(1, 1, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, float("nan"),
                                 round(lat * 1e7), round(lon * 1e7), alt)
        assert wait_for(gcs, "COMMAND_ACK").result == 0
        until(lambda: np.linalg.norm(bench.position() - (20, 10, 15)) < 0.3)
        too_high = geodetic(20, 10, 500)[2]
        assert command(gcs, mav.MAV_CMD_DO_REPOSITION, -1, 0, 0, float("nan"), lat, lon, too_high) \
            == mav.MAV_RESULT_DENIED
        assert command(gcs, mav.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0, -1) == 0
        assert bench.pilots.nav.cruise_mps[0] == 2.0
        assert command(gcs, mav.MAV_CMD_NAV_LAND) == 0
        wait_for(gcs, "HEARTBEAT", where=lambda m: m.custom_mode == LAND_MODE)
        wait_for(gcs, "EXTENDED_SYS_STATE", 30, lambda m: m.landed_state == mav.MAV_LANDED_STATE_ON_GROUND)
        wait_for(gcs, "HEARTBEAT", where=lambda m: not m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        assert np.allclose(bench.position(), (20, 10, 0), atol=0.1)
        pos = wait_for(gcs, "GLOBAL_POSITION_INT")
        lat, lon, _ = geodetic(20, 10, 0)
        assert abs(pos.lat - lat * 1e7) < 20 and abs(pos.lon - lon * 1e7) < 20


def test_rtl_climbs_returns_home_and_lands() -> None:
    with Bench([uav(1, (3, 4, 0))]) as bench:
        gcs = bench.gcs()
        wait_for(gcs, "HEARTBEAT")
        gcs.mav.param_set_send(1, 1, b"RTL_RETURN_ALT", 12.0, mav.MAV_PARAM_TYPE_REAL32)
        wait_for(gcs, "PARAM_VALUE", where=lambda m: m.param_id == "RTL_RETURN_ALT")
        assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert command(gcs, mav.MAV_CMD_NAV_TAKEOFF, *[float("nan")] * 6, geodetic(0, 0, 5)[2]) == 0
        until(lambda: abs(bench.position()[2] - 5) < 0.3)
        lat, lon, alt = geodetic(25, 4, 5)
        assert command(gcs, mav.MAV_CMD_DO_REPOSITION, -1, 0, 0, float("nan"), lat, lon, alt) == 0
        until(lambda: np.linalg.norm(bench.position() - (25, 4, 5)) < 0.3)
        assert command(gcs, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH) == 0
        wait_for(gcs, "HEARTBEAT", where=lambda m: m.custom_mode == RTL_MODE)
        highest = [0.0]

        def home() -> bool:
            p = bench.position()
            highest[0] = max(highest[0], p[2])
            return np.linalg.norm(p - (3, 4, 0)) < 0.1
        until(home, 40)
        assert 11.5 < highest[0] < 12.5



def test_a_reposition_with_a_heading_turns_the_vehicle_and_one_without_faces_the_way_it_flies() -> None:
    """DO_REPOSITION's param 4 is the heading (radians clockwise from north, as PX4 reads it); NaN: face the way."""
    with Bench([uav(1, (0, 0, 0))]) as bench:
        gcs = bench.gcs()
        wait_for(gcs, "HEARTBEAT")
        assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert command(gcs, mav.MAV_CMD_NAV_TAKEOFF, *[float("nan")] * 6, geodetic(0, 0, 5)[2]) == 0
        until(lambda: abs(bench.position()[2] - 5) < 0.3)
        lat, lon, alt = geodetic(0, 40, 5)  # north, facing east
        assert command(gcs, mav.MAV_CMD_DO_REPOSITION, -1, 0, 0, np.pi / 2, lat, lon, alt) == 0
        wait_for(gcs, "ATTITUDE", where=lambda m: abs(m.yaw - np.pi / 2) < 0.02)
        position = wait_for(gcs, "GLOBAL_POSITION_INT", where=lambda m: m.vx > 100)  # flying north at > 1 m/s
        assert abs(position.hdg - 9000) < 150  # its heading, not its track
        until(lambda: np.linalg.norm(bench.position() - (0, 40, 5)) < 0.3)
        lat, lon, alt = geodetic(-40, 40, 5)  # west, no heading given
        assert command(gcs, mav.MAV_CMD_DO_REPOSITION, -1, 0, 0, float("nan"), lat, lon, alt) == 0
        wait_for(gcs, "ATTITUDE", where=lambda m: abs(m.yaw + np.pi / 2) < 0.02)  # faces west

def upload(gcs: mavutil.mavfile, items: list[tuple[int, int, tuple[float, ...], tuple[float, float, float]]],
           drop_first_request: bool = False) -> None:
    gcs.mav.mission_count_send(1, 1, len(items), mav.MAV_MISSION_TYPE_MISSION)
    dropped = False
    while True:
        m = wait_for(gcs, ["MISSION_REQUEST_INT", "MISSION_ACK"])
        if m.get_type() == "MISSION_ACK":
            assert m.type == mav.MAV_MISSION_ACCEPTED
            return
        if drop_first_request and not dropped:
            dropped = True  # lose the answer: the vehicle asks again
            continue
        frame, cmd, params, (x, y, z) = items[m.seq]
        gcs.mav.mission_item_int_send(1, 1, m.seq, frame, cmd, 0, 1, *params, int(x), int(y), z,
                                      mav.MAV_MISSION_TYPE_MISSION)


def test_mission_upload_download_and_flight_reach_every_item_once() -> None:
    rel = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT

    def at(x: float, y: float) -> tuple[float, float, float]:
        lat, lon, _ = geodetic(x, y, 0)
        return round(lat * 1e7), round(lon * 1e7), 0.0

    items = [
        (rel, mav.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, float("nan")), (0, 0, 6)),
        (rel, mav.MAV_CMD_DO_CHANGE_SPEED, (1, 8, -1, 0), (0, 0, 0)),
        (rel, mav.MAV_CMD_NAV_WAYPOINT, (0, 0, 0, float("nan")), (*at(15, 0)[:2], 8)),
        (rel, mav.MAV_CMD_NAV_LOITER_TIME, (1.0, 0, 0, float("nan")), (*at(15, 15)[:2], 8)),
        (rel, mav.MAV_CMD_NAV_LAND, (0, 0, 0, float("nan")), (*at(0, 15)[:2], 0)),
    ]
    with Bench([uav(1, (0, 0, 0))]) as bench:
        gcs = bench.gcs()
        wait_for(gcs, "HEARTBEAT")
        upload(gcs, items, drop_first_request=True)
        gcs.mav.mission_request_list_send(1, 1, mav.MAV_MISSION_TYPE_MISSION)
        assert wait_for(gcs, "MISSION_COUNT").count == len(items)
        gcs.mav.mission_request_int_send(1, 1, 2, mav.MAV_MISSION_TYPE_MISSION)
        got = wait_for(gcs, "MISSION_ITEM_INT")
        assert (got.seq, got.command, got.x, got.z) == (2, mav.MAV_CMD_NAV_WAYPOINT, items[2][3][0], 8)
        assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert command(gcs, mav.MAV_CMD_MISSION_START, 0, 0) == 0
        wait_for(gcs, "HEARTBEAT", where=lambda m: m.custom_mode == MISSION_MODE)
        reached = []
        while len(reached) < len(items):
            reached.append(wait_for(gcs, "MISSION_ITEM_REACHED", 60).seq)
        assert reached == list(range(len(items)))
        assert np.allclose(bench.position(), (0, 15, 0), atol=0.15)
        assert bench.pilots.nav.cruise_mps[0] == 8.0
        gcs.mav.mission_clear_all_send(1, 1, mav.MAV_MISSION_TYPE_MISSION)
        after = []  # what came before the clear's ack: an item reached twice would be among it
        while (m := wait_for(gcs, ["MISSION_ITEM_REACHED", "MISSION_ACK"])).get_type() != "MISSION_ACK":
            after.append(m.seq)
        assert after == [] and m.type == mav.MAV_MISSION_ACCEPTED
        gcs.mav.mission_request_list_send(1, 1, mav.MAV_MISSION_TYPE_MISSION)
        assert wait_for(gcs, "MISSION_COUNT").count == 0


@pytest.mark.parametrize("gcs_key, answered", [(b"k" * 32, True), (None, False), (b"x" * 32, False)])
def test_signing_rejects_unsigned_and_wrongly_signed_commands(gcs_key: bytes | None, answered: bool) -> None:
    with Bench([uav(1, (0, 0, 0))], key=b"k" * 32) as bench:
        gcs = bench.gcs(key=gcs_key)
        if gcs_key in (None, b"k" * 32):
            wait_for(gcs, "HEARTBEAT")  # the vehicle signs its frames: a keyless reader still decodes them
        else:
            until(lambda: gcs.recv_msg() is not None or gcs.last_address is not None)  # learn where it is
        gcs.mav.command_long_send(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.5)
        assert (ack is not None) == answered
        assert bool(bench.pilots.nav.armed[0]) == answered
        if not answered:
            assert bench.endpoints.counters()["rejected_signature"] >= 1


def test_server_mode_answers_whoever_dials_in() -> None:
    with Bench([uav(1, (0, 0, 0)), uav(2, (0, 5, 0))], select="1", server=True) as bench:
        assert [v.sysid for v in bench.endpoints.vehicles] == [2]
        gcs = bench.gcs(index=1)
        assert wait_for(gcs, "HEARTBEAT").get_srcSystem() == 2
        assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, sysid=2) == 0


def test_recharge_is_refused_away_from_a_station_and_restores_the_battery_on_one() -> None:
    station = Station("pad", (10.0, 0.0, 0.0), 20.0, Source("t.xml", 1))
    with Bench([uav(1, (0, 0, 0))], stations=[station]) as bench:
        gcs = bench.gcs()
        wait_for(gcs, "HEARTBEAT")
        assert command(gcs, CMD_RECHARGE) == mav.MAV_RESULT_DENIED
        with bench.lock:
            bench.world.position[0, :2] = (10.2, 0.1)
            bench.pilots.battery.charge[0] = 0.5
        until(lambda: bench.pilots.nav.position[0, 0] > 10)
        assert command(gcs, CMD_RECHARGE) == 0
        until(lambda: bench.pilots.battery.charge[0] == 1.0, 10)


VELOCITY_ONLY = 0b110111000111
POSITION_ONLY = 0b110111111000
TICK_S = 0.02


def north(speed_mps: float = 2.0, sysid: int = 1) -> mav.MAVLink_message:
    """SET_POSITION_TARGET_LOCAL_NED: fly north at `speed_mps`."""
    return mav.MAVLink_set_position_target_local_ned_message(0, sysid, 1, mav.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY,
                                                             0, 0, 0, speed_mps, 0, 0, 0, 0, 0, 0, 0)


def streaming(send: Callable[[], None], predicate: Callable[[], bool]) -> Callable[[], bool]:
    """`predicate` for `until`, sending a setpoint at every look (20 ms wall: at most 0.2 s of sim time)."""
    def check() -> bool:
        send()
        return predicate()
    return check


def test_offboard_velocity_and_global_position_targets_and_hold() -> None:
    with Bench([uav(1, (0, 0, 10))]) as bench:
        gcs = bench.gcs()
        wait_for(gcs, "HEARTBEAT", where=lambda m: m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)  # starts airborne

        def northward() -> None:
            gcs.mav.send(north(2.0))
        northward()
        gcs.mav.set_mode_send(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, OFFBOARD_MODE)
        until(streaming(northward, lambda: bench.pilots.nav.flight_mode[0] == OFFBOARD_MODE))
        until(streaming(northward, lambda: bench.position()[1] > 5))
        assert abs(bench.position()[0]) < 0.2
        lat, lon, alt = geodetic(-5, 0, 12)

        def there() -> None:
            gcs.mav.set_position_target_global_int_send(0, 1, 1, mav.MAV_FRAME_GLOBAL_INT, POSITION_ONLY,
                                                        round(lat * 1e7), round(lon * 1e7), alt, 0, 0, 0, 0, 0, 0,
                                                        0, 0)
        until(streaming(there, lambda: np.linalg.norm(bench.position() - (-5, 0, 12)) < 0.3))
        assert bench.pilots.nav.flight_mode[0] == OFFBOARD_MODE
        gcs.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 3,
                                  0, 0, 0, 0)  # AUTO.LOITER: hold
        assert wait_for(gcs, "COMMAND_ACK").result == 0
        wait_for(gcs, "HEARTBEAT", where=lambda m: m.custom_mode == HOLD_MODE)


# -- offboard setpoint loss, stepped tick by tick in sim time ----------------------------------------

def to_offboard(sysid: int = 1) -> mav.MAVLink_message:
    return mav.MAVLink_command_long_message(sysid, 1, mav.MAV_CMD_DO_SET_MODE, 0,
                                            mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0, 0, 0, 0, 0)


def param_set(name: str, value: float, kind: int) -> mav.MAVLink_message:
    return mav.MAVLink_param_set_message(1, 1, name.encode(), encode_value(value, kind), kind)


def of(kind: str, msgs: list[mav.MAVLink_message]) -> list[mav.MAVLink_message]:
    return [m for m in msgs if m.get_type() == kind]


def fly_offboard(bench: Bench, seconds: float = 2.0) -> int:
    """Switch the airborne vehicle to OFFBOARD with setpoints at 10 Hz, for `seconds`; the sim time of the last one."""
    bench.step()  # the first frame: a UAV in the air starts armed, holding
    bench.send(north())
    bench.send(to_offboard())
    for tick in range(round(seconds / TICK_S)):
        if tick % 5 == 0:
            bench.send(north())
            last_ns = bench.step()
        else:
            bench.step()
    assert bench.pilots.nav.flight_mode[0] == OFFBOARD_MODE
    assert bench.pilots.nav.velocity[0, 1] == pytest.approx(2.0, abs=0.1)
    return last_ns


def fly_silent(bench: Bench, seconds: float) -> int | None:
    """Step `seconds` of sim time sending nothing; the sim time the vehicle left OFFBOARD (None: it did not)."""
    left_ns = None
    for _ in range(round(seconds / TICK_S)):
        now_ns = bench.step()
        if left_ns is None and bench.pilots.nav.flight_mode[0] != OFFBOARD_MODE:
            left_ns = now_ns
    return left_ns


def test_offboard_setpoints_stopping_for_com_of_loss_t_hold_the_uav_where_it_was() -> None:
    with Bench([uav(1, (0, 0, 10))], threaded=False) as bench:
        last_ns = fly_offboard(bench)
        bench.sent()
        left_ns = fly_silent(bench, 1.5)
        assert left_ns is not None and (left_ns - last_ns) * 1e-9 == pytest.approx(1.0, abs=1.5 * TICK_S)
        there = bench.pilots.nav.target[0].copy()  # where it was when the setpoints stopped counting
        texts = of("STATUSTEXT", bench.sent())
        assert [(t.severity, t.text) for t in texts] == [(mav.MAV_SEVERITY_WARNING, "offboard lost after 1 s: hold")]
        fly_silent(bench, 4.0)
        assert of("HEARTBEAT", bench.sent())[-1].custom_mode == HOLD_MODE
        assert bench.pilots.nav.armed[0]
        assert np.linalg.norm(bench.position() - there) < 0.3
        assert np.linalg.norm(bench.world.velocity[0]) < 0.1


@pytest.mark.parametrize("every_s, timeout_s, kept", [
    (0.5, 1.0, True),   # the default timeout, setpoints at 2 Hz
    (0.9, 1.0, True),
    (0.5, 0.4, False),  # COM_OF_LOSS_T shorter than the gaps
    (1.0, 1.0, False),  # PX4: a setpoint exactly COM_OF_LOSS_T old is no longer recent
])
def test_offboard_is_kept_while_setpoints_come_within_com_of_loss_t(every_s: float, timeout_s: float,
                                                                     kept: bool) -> None:
    with Bench([uav(1, (0, 0, 10))], threaded=False) as bench:
        bench.step()
        bench.send(param_set("COM_OF_LOSS_T", timeout_s, REAL32))
        bench.step()
        echo = of("PARAM_VALUE", bench.sent())
        assert [(m.param_id, round(m.param_value, 6)) for m in echo] == [("COM_OF_LOSS_T", timeout_s)]
        fly_offboard(bench, 1.0)
        start_y = bench.position()[1]
        modes = []
        for tick in range(round(5.0 / TICK_S)):
            if tick % round(every_s / TICK_S) == 0:
                bench.send(north())
            bench.step()
            modes.append(int(bench.pilots.nav.flight_mode[0]))
        assert (set(modes) == {OFFBOARD_MODE}) == kept
        if kept:
            assert bench.position()[1] - start_y == pytest.approx(10.0, abs=0.3)
            assert of("STATUSTEXT", bench.sent()) == []
        else:
            assert modes[-1] == HOLD_MODE


@pytest.mark.parametrize("action, mode, armed, severity", [
    (0, HOLD_MODE, True, mav.MAV_SEVERITY_WARNING),   # Position: no RC, so hold
    (1, HOLD_MODE, True, mav.MAV_SEVERITY_WARNING),   # Altitude
    (2, HOLD_MODE, True, mav.MAV_SEVERITY_WARNING),   # Manual / Stabilized
    (3, RTL_MODE, True, mav.MAV_SEVERITY_WARNING),
    (4, LAND_MODE, True, mav.MAV_SEVERITY_WARNING),
    (5, HOLD_MODE, True, mav.MAV_SEVERITY_WARNING),
    (6, HOLD_MODE, False, mav.MAV_SEVERITY_CRITICAL),  # Terminate: motors stopped
    (7, HOLD_MODE, False, mav.MAV_SEVERITY_CRITICAL),  # Disarm
], ids=["position", "altitude", "manual", "return", "land", "hold", "terminate", "disarm"])
def test_com_obl_rc_act_selects_the_mode_offboard_is_left_for(action: int, mode: int, armed: bool,
                                                               severity: int) -> None:
    with Bench([uav(1, (0, 0, 10))], threaded=False) as bench:
        bench.step()
        bench.send(param_set("COM_OBL_RC_ACT", action, INT32))
        bench.send(mav.MAVLink_param_request_read_message(1, 1, b"COM_OBL_RC_ACT", -1))
        bench.step()
        echo, answer = of("PARAM_VALUE", bench.sent())
        assert echo.param_type == answer.param_type == mav.MAV_PARAM_TYPE_INT32
        assert echo.param_value == answer.param_value == encode_value(action, INT32)
        fly_offboard(bench)
        assert fly_silent(bench, 1.5) is not None
        # the failsafe's own text first; then what it changed (a return, a disarm) is announced as information
        severities = [t.severity for t in of("STATUSTEXT", bench.sent())]
        assert severities[0] == severity and set(severities[1:]) <= {mav.MAV_SEVERITY_INFO}
        fly_silent(bench, 1.0)
        assert of("HEARTBEAT", bench.sent())[-1].custom_mode == mode
        assert bool(bench.pilots.nav.armed[0]) == armed


def test_com_obl_rc_act_land_lands_under_where_the_setpoints_stopped() -> None:
    with Bench([uav(1, (0, 0, 10))], threaded=False) as bench:
        bench.pilots.params.set(0, "COM_OBL_RC_ACT", 4)
        fly_offboard(bench)
        fly_silent(bench, 1.5)
        below = bench.pilots.nav.target[0, :2].copy()
        assert bench.pilots.nav.flight_mode[0] == LAND_MODE
        for _ in range(round(20 / TICK_S)):
            bench.step()
            if not bench.pilots.nav.armed[0]:
                break
        assert not bench.pilots.nav.armed[0]  # PX4 disarms on landing
        assert bench.position()[2] == 0.0
        assert np.linalg.norm(bench.position()[:2] - below) < 0.3


def test_offboard_is_refused_in_flight_without_a_recent_setpoint_and_taken_with_one() -> None:
    with Bench([uav(1, (0, 0, 10)), uav(2, (5, 0, 0))], threaded=False) as bench:
        nav = bench.pilots.nav

        def switch(sysid: int = 1, setpoint: bool = False) -> int:
            if setpoint:
                bench.send(north(sysid=sysid), sysid)
            bench.send(to_offboard(sysid), sysid)
            bench.step()
            acks = of("COMMAND_ACK", bench.sent())
            assert len(acks) == 1 and acks[0].command == mav.MAV_CMD_DO_SET_MODE
            return int(acks[0].result)

        bench.step()
        assert switch() == mav.MAV_RESULT_TEMPORARILY_REJECTED  # never a setpoint
        assert nav.flight_mode[0] == HOLD_MODE
        bench.send(north())
        for _ in range(round(1.0 / TICK_S)):
            bench.step()
        assert switch() == mav.MAV_RESULT_TEMPORARILY_REJECTED  # the last one 1 s old: no stream
        assert nav.flight_mode[0] == HOLD_MODE
        assert switch(setpoint=True) == mav.MAV_RESULT_ACCEPTED
        assert nav.flight_mode[0] == OFFBOARD_MODE
        # Disarmed, as PX4, any mode may be chosen; but OFFBOARD arms only with the setpoint stream going.
        assert not nav.armed[1]
        assert switch(2) == mav.MAV_RESULT_ACCEPTED
        assert nav.flight_mode[1] == OFFBOARD_MODE

        def arm() -> int:
            bench.send(mav.MAVLink_command_long_message(2, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0,
                                                        0), 2)
            bench.step()
            return int(of("COMMAND_ACK", bench.sent())[0].result)

        assert arm() == mav.MAV_RESULT_DENIED and not nav.armed[1]
        bench.send(north(sysid=2), 2)
        assert arm() == mav.MAV_RESULT_ACCEPTED and nav.armed[1] and nav.flight_mode[1] == OFFBOARD_MODE


def test_the_plans_set_heading_is_no_stream_and_flies_on_without_setpoints() -> None:
    with Bench([uav(1, (0, 0, 10), ["setHeading 90", "wait 4"])], threaded=False) as bench:
        for _ in range(round(4.0 / TICK_S)):
            bench.step()
        assert bench.pilots.nav.flight_mode[0] == OFFBOARD_MODE
        assert bench.world.velocity[0, 0] == pytest.approx(5.0, abs=0.1)
        assert of("STATUSTEXT", bench.sent()) == []


def test_a_battery_emergency_reaches_the_ground_station_as_a_critical_statustext() -> None:
    with Bench([uav(1, (0, 0, 10))], threaded=False) as bench:
        bench.step()
        bench.sent()
        bench.pilots.battery.charge[0] = 0.03  # below BAT_CRIT_THR and BAT_EMERGEN_THR: return, then land
        bench.step()
        texts = of("STATUSTEXT", bench.sent())
        assert [t.text for t in texts] == ["battery critical (3%): return to launch", "battery emergency (3%): land"]
        assert {t.severity for t in texts} == {mav.MAV_SEVERITY_CRITICAL}
        bench.step()
        assert of("STATUSTEXT", bench.sent()) == []  # once
        assert bench.pilots.nav.flight_mode[0] == LAND_MODE


def test_each_ground_station_counts_every_frame_in_sequence_also_when_another_is_answered_alone() -> None:
    """pymavlink (and QGC's link quality) count a jump in a sender's sequence number as lost frames."""
    with Bench([uav(1, (0, 0, 0))], server=True) as bench:
        first, second = bench.gcs(), bench.gcs()
        assert wait_for(first, "HEARTBEAT").get_srcSystem() == 1
        assert wait_for(second, "HEARTBEAT").get_srcSystem() == 1
        second.mav.param_request_list_send(1, 1)  # answered to the second station only
        values = 0
        while values < len(SPECS):
            wait_for(second, "PARAM_VALUE")
            values += 1
        for station in (first, second):
            received = 0
            while received < 200:
                if station.recv_match(blocking=True, timeout=5) is not None:
                    received += 1
            assert station.mav_count > 200 and station.mav_loss == 0


NAN = float("nan")
CHANGE_MODE = mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE


def test_qgroundcontrols_takeoff_pause_and_change_altitude_as_px4_answers_them() -> None:
    """QGC's PX4 plugin: guidedModeTakeoff (NAV_TAKEOFF disarmed, arm once accepted), pauseVehicle and
    guidedModeChangeAltitude (DO_REPOSITION with NaN for what stays as it is)."""
    with Bench([uav(1, (0, 0, 0))]) as bench:
        gcs = bench.gcs()
        wait_for(gcs, "HEARTBEAT")
        ground_amsl = geodetic(0, 0, 0)[2]
        assert command(gcs, mav.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, ground_amsl + 10) == 0
        hb = wait_for(gcs, "HEARTBEAT", where=lambda m: m.custom_mode == TAKEOFF_MODE)
        assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED and bench.position()[2] < 0.05  # waits for arming
        assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        until(lambda: abs(bench.position()[2] - 10) < 0.3)
        wait_for(gcs, "HEARTBEAT", where=lambda m: m.custom_mode == HOLD_MODE)
        lat, lon, alt = geodetic(80, 0, 10)
        assert command(gcs, mav.MAV_CMD_DO_REPOSITION, -1, CHANGE_MODE, 0, NAN, lat, lon, alt) == 0
        until(lambda: bench.position()[0] > 15)
        assert command(gcs, mav.MAV_CMD_DO_REPOSITION, -1, CHANGE_MODE, 0, NAN, NAN, NAN, NAN) == 0  # Pause
        paused_at = bench.position()[0]
        until(lambda: np.linalg.norm(bench.velocity()) < 0.05, 10)
        stopped = bench.position()
        assert paused_at < stopped[0] < paused_at + 10 and abs(stopped[2] - 10) < 0.3  # braked, did not fly on
        assert command(gcs, mav.MAV_CMD_DO_REPOSITION, -1, CHANGE_MODE, 0, NAN, NAN, NAN, ground_amsl + 20) == 0
        until(lambda: abs(bench.position()[2] - 20) < 0.3)
        until(lambda: np.linalg.norm(bench.velocity()) < 0.05, 10)
        assert np.linalg.norm(bench.position()[:2] - stopped[:2]) < 0.5  # climbed where it was paused


def test_qgroundcontrols_start_mission_sets_mission_mode_disarmed_then_arms() -> None:
    """QGC's PX4 plugin startMission: SET_MODE to AUTO.MISSION (validated by the heartbeat), then arm."""
    rel = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    lat, lon, _ = geodetic(10, 0, 0)
    items = [(rel, mav.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN), (0, 0, 5)),
             (rel, mav.MAV_CMD_NAV_WAYPOINT, (0, 0, 0, NAN), (round(lat * 1e7), round(lon * 1e7), 5))]
    with Bench([uav(1, (0, 0, 0))]) as bench:
        gcs = bench.gcs()
        hb = wait_for(gcs, "HEARTBEAT")
        upload(gcs, items)
        base = (hb.base_mode & ~mav.MAV_MODE_FLAG_DECODE_POSITION_CUSTOM_MODE) | mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        gcs.mav.set_mode_send(1, base, MISSION_MODE)
        hb = wait_for(gcs, "HEARTBEAT", where=lambda m: m.custom_mode == MISSION_MODE)
        assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
        assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert [wait_for(gcs, "MISSION_ITEM_REACHED", 30).seq for _ in items] == [0, 1]
        assert np.linalg.norm(bench.position() - (10, 0, 5)) < 0.3
        # Without a mission, Mission mode is refused, as PX4 refuses a mode whose requirements fail.
        gcs.mav.mission_clear_all_send(1, 1, mav.MAV_MISSION_TYPE_MISSION)
        assert wait_for(gcs, "MISSION_ACK").type == mav.MAV_MISSION_ACCEPTED
        assert command(gcs, mav.MAV_CMD_NAV_LAND) == 0
        wait_for(gcs, "HEARTBEAT", 30, lambda m: not m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        assert command(gcs, mav.MAV_CMD_DO_SET_MODE, 1, 4, 4) == mav.MAV_RESULT_DENIED


@pytest.mark.parametrize("first", [0.0, NAN], ids=["from item 0", "from the current item"])
def test_mission_start_disarmed_arms_and_flies_as_px4s_commander_does(first: float) -> None:
    rel = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    with Bench([uav(1, (0, 0, 0))]) as bench:
        gcs = bench.gcs()
        wait_for(gcs, "HEARTBEAT")
        upload(gcs, [(rel, mav.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN), (0, 0, 4))])
        assert command(gcs, mav.MAV_CMD_MISSION_START, first, first) == 0
        hb = wait_for(gcs, "HEARTBEAT", where=lambda m: m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb.custom_mode in (MISSION_MODE, HOLD_MODE)
        assert wait_for(gcs, "MISSION_ITEM_REACHED", 30).seq == 0
        assert abs(bench.position()[2] - 4) < 0.3


def test_arming_takeoff_landing_and_the_end_of_a_mission_are_announced_as_px4_words_them() -> None:
    rel = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    lat, lon, _ = geodetic(5, 0, 0)
    items = [(rel, mav.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN), (0, 0, 4)),
             (rel, mav.MAV_CMD_NAV_WAYPOINT, (0, 0, 0, NAN), (round(lat * 1e7), round(lon * 1e7), 4)),
             (rel, mav.MAV_CMD_NAV_LAND, (0, 0, 0, NAN), (round(lat * 1e7), round(lon * 1e7), 0))]
    with Bench([uav(1, (0, 0, 0))]) as bench:
        gcs = bench.gcs()
        wait_for(gcs, "HEARTBEAT")
        upload(gcs, items)
        assert command(gcs, mav.MAV_CMD_MISSION_START, 0, 0) == 0
        texts: list[str] = []
        while "Disarmed by landing" not in texts:
            texts.append(wait_for(gcs, "STATUSTEXT", 30).text)
        assert texts == ["Armed by external command", "Takeoff detected", "Landing detected",
                         "Mission finished, landed", "Disarmed by landing"]
        assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert wait_for(gcs, "STATUSTEXT").text == "Armed by external command"
        assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0) == 0
        assert wait_for(gcs, "STATUSTEXT").text == "Disarmed by external command"


def test_mavlink_ftp_is_answered_at_once_and_timesync_with_the_vehicles_clock() -> None:
    def ftp_op(seq: int, opcode: int, data: bytes = b"") -> list[int]:
        return list((ftp.HEADER.pack(seq, 0, opcode, len(data), 0, 0, 0, 0) + data).ljust(251, b"\0"))

    with Bench([uav(1, (0, 0, 0))]) as bench:
        gcs = bench.gcs()
        wait_for(gcs, "HEARTBEAT")
        for seq, opcode, data, answer, error in ((7, ftp.OPEN_FILE_RO, b"@PARAM/param.pck?withdefaults=1", ftp.NAK,
                                                  ftp.ERR_FILE_NOT_FOUND),
                                                 (8, ftp.LIST_DIRECTORY, b"/", ftp.NAK, ftp.ERR_FILE_NOT_FOUND),
                                                 (9, ftp.BURST_READ_FILE, b"", ftp.NAK, ftp.ERR_INVALID_SESSION),
                                                 (10, 99, b"", ftp.NAK, ftp.ERR_UNKNOWN_COMMAND),
                                                 (65535, ftp.TERMINATE_SESSION, b"", ftp.ACK, None)):
            gcs.mav.file_transfer_protocol_send(0, 1, 1, ftp_op(seq, opcode, data))
            got = bytes(wait_for(gcs, "FILE_TRANSFER_PROTOCOL", 2).payload)
            got_seq, _, got_op, size, req_opcode = ftp.HEADER.unpack_from(got)[:5]
            assert (got_seq, got_op, req_opcode) == ((seq + 1) & 0xFFFF, answer, opcode)
            assert list(got[ftp.HEADER.size:ftp.HEADER.size + size]) == ([] if error is None else [error])
        until(lambda: bench.pilots.nav.now_ns > 0)
        gcs.mav.timesync_send(0, 123456789)
        sync = wait_for(gcs, "TIMESYNC", 2)
        assert sync.ts1 == 123456789 and 0 < sync.tc1 <= bench.pilots.nav.now_ns


def test_a_vehicle_port_another_program_holds_is_one_clear_error_not_a_shared_port() -> None:
    """Without SO_REUSEADDR a second run cannot bind a port the first holds (and take its datagrams)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as holder:
        holder.bind(("127.0.0.1", 0))
        port = holder.getsockname()[1]
        pilots = Autopilots.for_uavs([uav(1, (0, 0, 0))], 5_000_000_000)
        config = MavlinkConfig(select="all", server_port=port, bind_host="127.0.0.1")
        with pytest.raises(AgentError, match=rf"mavlink vehicle 0 \(a\): cannot bind udp 127.0.0.1:{port}: "
                                             "Address already in use"):
            MavlinkEndpoints(pilots, config, ["a"])


def gcs_heartbeat() -> mav.MAVLink_message:
    return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


@pytest.mark.parametrize("action, mode, armed, what", [
    (0, HOLD_MODE, True, "no action"),
    (1, HOLD_MODE, True, "hold"),
    (2, RTL_MODE, True, "return to launch"),
    (3, LAND_MODE, True, "land"),
    (6, HOLD_MODE, False, "motors stopped"),
], ids=["disabled", "hold", "return", "land", "disarm"])
def test_the_data_link_loss_failsafe_acts_at_com_dl_loss_t_as_nav_dll_act_says(action: int, mode: int, armed: bool,
                                                                               what: str) -> None:
    with Bench([uav(1, (0, 0, 10))], threaded=False) as bench:
        wall = [0.0]  # the loss is timed by the wall clock, on which ground stations send: here one step is 20 ms
        bench.endpoints.vehicles[0].datalink.clock = lambda: wall[0]
        real_step = bench.step

        def step() -> int:
            wall[0] += TICK_S
            return real_step()

        bench.step = step  # type: ignore[method-assign]
        bench.step()  # in the air, armed, holding
        bench.send(param_set("NAV_DLL_ACT", action, INT32))
        bench.send(param_set("COM_DL_LOSS_T", 5, INT32))
        bench.step()
        assert [m.param_id for m in of("PARAM_VALUE", bench.sent())] == ["NAV_DLL_ACT", "COM_DL_LOSS_T"]
        for tick in range(round(3.0 / TICK_S)):  # QGroundControl's heartbeat at 1 Hz
            if tick % round(1.0 / TICK_S) == 0:
                bench.send(gcs_heartbeat())
                last_ns = bench.step()
            else:
                bench.step()
        assert of("STATUSTEXT", bench.sent()) == []
        lost_ns = None
        for _ in range(round(7.0 / TICK_S)):  # then silence
            now_ns = bench.step()
            texts = of("STATUSTEXT", bench.sent())
            if texts and lost_ns is None:
                lost_ns = now_ns
                assert (texts[0].severity, texts[0].text) == (mav.MAV_SEVERITY_CRITICAL,
                                                              f"Data link lost after 5 s: {what}")
        assert lost_ns is not None and (lost_ns - last_ns) * 1e-9 == pytest.approx(5.0, abs=2.5 * TICK_S)
        assert int(bench.pilots.nav.flight_mode[0]) == mode and bool(bench.pilots.nav.armed[0]) == armed
        bench.send(gcs_heartbeat())
        bench.step()
        assert [t.text for t in of("STATUSTEXT", bench.sent())] == ["Data link regained"]
        bench.step()
        assert int(bench.pilots.nav.flight_mode[0]) == mode  # as PX4: the failsafe's mode stays


def test_no_data_link_loss_in_a_run_faster_than_the_ground_stations_heartbeats() -> None:
    with Bench([uav(1, (0, 0, 10))], threaded=False) as bench:
        bench.pilots.params.set(0, "NAV_DLL_ACT", 2)
        bench.pilots.params.set(0, "COM_DL_LOSS_T", 30)
        bench.step()
        bench.send(gcs_heartbeat())
        for _ in range(round(40.0 / TICK_S)):  # 40 s of sim time in a few wall seconds
            bench.step()
        assert of("STATUSTEXT", bench.sent()) == [] and int(bench.pilots.nav.flight_mode[0]) == HOLD_MODE


def test_no_data_link_failsafe_before_a_ground_station_was_ever_heard() -> None:
    with Bench([uav(1, (0, 0, 10))], threaded=False) as bench:
        bench.pilots.params.set(0, "NAV_DLL_ACT", 2)
        for _ in range(round(15.0 / TICK_S)):
            bench.step()
        assert of("STATUSTEXT", bench.sent()) == [] and int(bench.pilots.nav.flight_mode[0]) == HOLD_MODE


def test_a_parameter_the_vehicle_does_not_have_is_answered_with_param_error_as_px4_does() -> None:
    with Bench([uav(1, (0, 0, 0))], threaded=False) as bench:
        bench.step()
        bench.send(param_set("NOT_A_PARAM", 1, INT32))
        bench.send(mav.MAVLink_param_request_read_message(1, 1, b"NOT_A_PARAM", -1))
        bench.send(mav.MAVLink_param_request_read_message(1, 1, b"", 999))
        for name, value, kind in (("NAV_RCL_ACT", 0, INT32), ("COM_RCL_EXCEPT", 4, INT32), ("COM_RC_IN_MODE", 1, INT32),
                                  ("MPC_XY_VEL_MAX", 8.0, REAL32)):  # what PX4 SITL setup scripts set
            bench.send(param_set(name, value, kind))
        bench.step()
        sent = bench.sent()
        errors = [(e.param_id, e.param_index, e.error, e.target_system) for e in of("PARAM_ERROR", sent)]
        assert errors == [("NOT_A_PARAM", -1, mav.MAV_PARAM_ERROR_DOES_NOT_EXIST, 255),
                          ("NOT_A_PARAM", -1, mav.MAV_PARAM_ERROR_DOES_NOT_EXIST, 255),
                          ("", 999, mav.MAV_PARAM_ERROR_DOES_NOT_EXIST, 255)]
        echoes = {m.param_id: m for m in of("PARAM_VALUE", sent)}
        assert echoes["COM_RCL_EXCEPT"].param_value == encode_value(4, INT32)
        assert echoes["MPC_XY_VEL_MAX"].param_value == pytest.approx(8.0)


def test_a_mission_upload_belongs_to_the_station_that_started_it_and_a_lost_ack_is_sent_again() -> None:
    """PX4's mission protocol: one transfer partner; another station's MISSION_COUNT meanwhile is an error,
    its items are not the partner's; the last item sent again (the ACK was lost) is acknowledged again."""
    other = mav.MAVLink(None, srcSystem=254, srcComponent=190)
    wp = mav.MAV_CMD_NAV_WAYPOINT
    rel = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    lat, lon, _ = geodetic(10, 0, 0)

    def item(seq: int) -> mav.MAVLink_message:
        return mav.MAVLink_mission_item_int_message(1, 1, seq, rel, wp, 0, 1, 0, 0, 0, NAN, round(lat * 1e7),
                                                    round(lon * 1e7), 10, mav.MAV_MISSION_TYPE_MISSION)

    with Bench([uav(1, (0, 0, 0))], threaded=False) as bench:
        bench.step()
        bench.send(mav.MAVLink_mission_count_message(1, 1, 2, mav.MAV_MISSION_TYPE_MISSION))
        bench.step()
        assert [m.seq for m in of("MISSION_REQUEST_INT", bench.sent())] == [0]
        bench.endpoints.inject(1, [bytes(mav.MAVLink_mission_count_message(1, 1, 5, 0).pack(other))])
        bench.endpoints.inject(1, [bytes(item(0).pack(other))])  # the other station's item: not the partner's
        bench.step()
        sent = bench.sent()
        assert [(a.type, a.target_system) for a in of("MISSION_ACK", sent)] == [(mav.MAV_MISSION_ERROR, 254)]
        assert of("MISSION_REQUEST_INT", sent) == [] and bench.endpoints.vehicles[0].missions.upload.items == []
        for seq in (0, 1):
            bench.send(item(seq))
            bench.step()
        acks = of("MISSION_ACK", bench.sent())
        assert [(a.type, a.target_system) for a in acks] == [(mav.MAV_MISSION_ACCEPTED, 255)]
        assert len(bench.pilots.missions.items[0]) == 2
        bench.send(item(1))  # the ACK was lost: the station sends the last item again
        bench.step()
        assert [a.type for a in of("MISSION_ACK", bench.sent())] == [mav.MAV_MISSION_ACCEPTED]
        assert len(bench.pilots.missions.items[0]) == 2  # acknowledged, not uploaded twice


@pytest.mark.parametrize("command, mode", [(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, RTL_MODE),
                                           (mav.MAV_CMD_NAV_LAND, LAND_MODE)], ids=["return", "land"])
def test_arming_again_after_a_return_or_a_landing_is_denied_until_the_mode_changes(command: int, mode: int) -> None:
    """As PX4: Return and Land prevent arming; a vehicle that landed in them is armed again after a mode change."""
    with Bench([uav(1, (0, 0, 10))], threaded=False) as bench:
        nav = bench.pilots.nav
        bench.step()
        bench.pilots.params.set(0, "RTL_RETURN_ALT", 10.0)
        bench.send(mav.MAVLink_command_long_message(1, 1, command, 0, 0, 0, 0, 0, 0, 0, 0))
        for _ in range(round(30 / TICK_S)):
            bench.step()
            if not nav.armed[0]:
                break
        assert not nav.armed[0] and int(nav.flight_mode[0]) == mode  # landed and disarmed, the mode stays
        bench.sent()

        def arm() -> int:
            bench.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0,
                                                        0))
            bench.step()
            return int(next(a.result for a in of("COMMAND_ACK", bench.sent())
                            if a.command == mav.MAV_CMD_COMPONENT_ARM_DISARM))

        assert arm() == mav.MAV_RESULT_DENIED and not nav.armed[0]
        bench.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0,
                                                    mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 3, 0, 0, 0, 0))  # Hold
        bench.step()
        assert arm() == mav.MAV_RESULT_ACCEPTED and nav.armed[0]


def test_the_streams_qgroundcontrol_shows_vfr_hud_local_position_altitude_estimator_and_their_intervals() -> None:
    with Bench([uav(1, (0, 0, 10))], threaded=False) as bench:
        bench.step()
        bench.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, NAN, NAN, NAN,
                                                    geodetic(0, 0, 60)[2]))  # climbing
        for message, interval_us in ((mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, 100_000),
                                     (mav.MAVLINK_MSG_ID_VFR_HUD, 500_000)):
            bench.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, message,
                                                        interval_us, 0, 0, 0, 0, 0))
        bench.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_GET_MESSAGE_INTERVAL, 0,
                                                    mav.MAVLINK_MSG_ID_VFR_HUD, 0, 0, 0, 0, 0, 0))
        bench.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_GET_MESSAGE_INTERVAL, 0,
                                                    mav.MAVLINK_MSG_ID_DEBUG, 0, 0, 0, 0, 0, 0))
        for _ in range(round(3.0 / TICK_S)):
            bench.step()
        sent = bench.sent()
        acks = of("COMMAND_ACK", sent)
        assert [a.result for a in acks if a.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL] == [0, 0]
        assert [a.result for a in acks if a.command == mav.MAV_CMD_GET_MESSAGE_INTERVAL] == [0, 0]
        assert [(m.message_id, m.interval_us) for m in of("MESSAGE_INTERVAL", sent)] == [
            (mav.MAVLINK_MSG_ID_VFR_HUD, 500_000), (mav.MAVLINK_MSG_ID_DEBUG, -1)]  # -1: not streamed
        assert 5 <= len(of("VFR_HUD", sent)) <= 7  # every 0.5 s for 3 s
        status = of("ESTIMATOR_STATUS", sent)[-1]
        seen: dict[str, tuple[mav.MAVLink_message, np.ndarray, np.ndarray]] = {}
        for _ in range(round(1.2 / TICK_S)):  # the next second: each with what the autopilot saw when it was sent
            bench.step()
            nav = bench.pilots.nav
            for m in bench.sent():
                seen[m.get_type()] = (m, nav.position[0].copy(), nav.velocity[0].copy())
        hud, position, velocity = seen["VFR_HUD"]
        where, where_p, where_v = seen["LOCAL_POSITION_NED"]
        alt, alt_p, _ = seen["ALTITUDE"]
        att, quat = seen["ATTITUDE"][0], seen["ATTITUDE_QUATERNION"][0]
        assert hud.climb == pytest.approx(velocity[2], abs=0.01) and hud.climb > 0.5 and 0 < hud.throttle <= 100
        assert (where.z, where.vz) == (pytest.approx(-where_p[2], abs=0.01), pytest.approx(-where_v[2], abs=0.01))
        home_z = float(bench.pilots.nav.home[0, 2])
        assert alt.altitude_relative == pytest.approx(alt_p[2] - home_z, abs=0.01)  # above home
        assert alt.altitude_amsl - alt.altitude_relative == pytest.approx(hud.alt - (position[2] - home_z), abs=0.01)
        w, x, y, z = quat.q1, quat.q2, quat.q3, quat.q4
        assert w * w + x * x + y * y + z * z == pytest.approx(1.0)
        assert math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)) == pytest.approx(att.yaw, abs=1e-3)
        assert status.flags & mav.ESTIMATOR_POS_HORIZ_ABS and status.flags & mav.ESTIMATOR_POS_VERT_ABS


def step_for(bench: Bench, seconds: float) -> None:
    for _ in range(round(seconds / TICK_S)):
        bench.step()


def step_until(bench: Bench, predicate: Callable[[], bool], seconds: float = 60.0) -> None:
    """Step the bench until `predicate` holds, within `seconds` of sim time."""
    for _ in range(round(seconds / TICK_S)):
        bench.step()
        if predicate():
            return
    raise AssertionError(f"condition not met within {seconds} sim s")


def test_a_vehicle_armed_on_the_ground_disarms_after_com_disarm_prflt_and_after_landing_com_disarm_land() -> None:
    """As PX4's commander: armed and never taking off, it disarms after COM_DISARM_PRFLT (10 s); landed, it stays
    armed COM_DISARM_LAND (2 s), long enough to take off again, then disarms; 0 turns a timer off."""
    arm = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    with Bench([uav(1, (0, 0, 0))], threaded=False) as bench:
        nav = bench.pilots.nav
        bench.step()
        bench.send(arm)
        step_for(bench, 9.5)
        assert nav.armed[0]
        step_for(bench, 1.0)
        assert not nav.armed[0]
        assert [t.text for t in of("STATUSTEXT", bench.sent())] == ["Armed by external command",
                                                                    "Disarmed by auto preflight disarming"]
        bench.send(param_set("COM_DISARM_PRFLT", 0.0, mav.MAV_PARAM_TYPE_REAL32))
        bench.send(arm)
        step_for(bench, 15.0)
        assert nav.armed[0]  # the preflight timer is off

        bench.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, NAN, 0, 0, 0))
        step_for(bench, 6.0)
        assert nav.airborne[0]
        bench.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_NAV_LAND, 0, 0, 0, 0, NAN, 0, 0, 0))
        step_until(bench, lambda: not nav.airborne[0])
        bench.sent()
        step_for(bench, 1.5)
        assert nav.armed[0]  # landed, and still armed for COM_DISARM_LAND
        step_for(bench, 1.0)
        assert not nav.armed[0]
        assert [t.text for t in of("STATUSTEXT", bench.sent())] == ["Disarmed by landing"]


PLAN = ["takeoff 6", "setSpeed 4", "move 10 6 0", "setAltitude 8", "wait 1", "land"]
"""A scenario plan, and the mission items a ground station sees for it, placed where the plan flies them."""
PLAN_ITEMS = [(mav.MAV_CMD_NAV_TAKEOFF, (0, 0, 6)), (mav.MAV_CMD_DO_CHANGE_SPEED, None),
              (mav.MAV_CMD_NAV_WAYPOINT, (10, 0, 6)), (mav.MAV_CMD_NAV_WAYPOINT, (10, 0, 8)),
              (mav.MAV_CMD_NAV_LOITER_TIME, (10, 0, 8)), (mav.MAV_CMD_NAV_LAND, (10, 0, 0))]


def download(bench: Bench) -> list[mav.MAVLink_message]:
    """The vehicle's mission, as QGroundControl reads it (MISSION_REQUEST_LIST, then each item)."""
    bench.send(mav.MAVLink_mission_request_list_message(1, 1, mav.MAV_MISSION_TYPE_MISSION))
    bench.step()
    count = of("MISSION_COUNT", bench.sent())[0].count
    for seq in range(count):
        bench.send(mav.MAVLink_mission_request_int_message(1, 1, seq, mav.MAV_MISSION_TYPE_MISSION))
    bench.step()
    return of("MISSION_ITEM_INT", bench.sent())


def test_a_scripted_plan_is_shown_as_the_px4_mission_being_flown() -> None:
    """As PX4 shows a mission in flight: Mission mode, the plan's legs as items where they are flown, MISSION_CURRENT
    advancing, each item reached once, then "Mission finished" and Hold; a plan without legs shows no mission."""
    with Bench([uav(1, (0, 0, 0), PLAN), uav(2, (5, 5, 0))], threaded=False) as bench:
        bench.step()
        items = download(bench)
        assert [(m.seq, m.command) for m in items] == [(i, c) for i, (c, _) in enumerate(PLAN_ITEMS)]
        for m, (_, where) in zip(items, PLAN_ITEMS):
            if where is None:
                assert m.frame == mav.MAV_FRAME_MISSION and (m.param2, m.x, m.y) == (4, 0, 0)
                continue
            lat, lon, alt = geodetic(*where)
            assert m.frame == mav.MAV_FRAME_GLOBAL
            assert (m.x, m.y) == (round(lat * 1e7), round(lon * 1e7))
            assert m.z == pytest.approx(alt, abs=1e-3) or m.command == mav.MAV_CMD_NAV_LAND
        assert items[4].param1 == 1.0
        modes: list[int] = []
        currents, reached, texts = [], [], []
        moving_current = set()
        for _ in range(round(40 / TICK_S)):
            bench.step()
            for m in bench.sent():
                if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 and modes[-1:] != [m.custom_mode]:
                    modes.append(m.custom_mode)
                elif m.get_type() == "MISSION_CURRENT" and m.get_srcSystem() == 1:
                    currents.append((m.seq, m.mission_state))
                elif m.get_type() == "MISSION_ITEM_REACHED":
                    reached.append(m.seq)
                elif m.get_type() == "STATUSTEXT" and m.get_srcSystem() == 1:
                    texts.append(m.text)
            if abs(bench.position()[0] - 5.0) < 0.2:
                moving_current.add(currents[-1][0])
            if "Mission finished, landed" in texts:
                break
        assert reached == list(range(len(PLAN_ITEMS)))
        seqs = [seq for seq, state in currents if state == mav.MISSION_STATE_ACTIVE]
        assert seqs == sorted(seqs) and set(seqs) == {0, 2, 3, 4, 5}  # the speed change is current for no time
        assert currents[-1] == (len(PLAN_ITEMS) - 1, mav.MISSION_STATE_COMPLETE)
        assert moving_current == {2}  # halfway to the waypoint, it is the current item
        assert modes in ([MISSION_MODE], [MISSION_MODE, HOLD_MODE])
        assert texts[-1] == "Mission finished, landed"
        assert np.allclose(bench.position(), (10, 0, 0), atol=0.3)
        step_for(bench, 1.0)
        assert bench.pilots.nav.flight_mode[0] == HOLD_MODE
        # the second vehicle has no plan to show: no mission, in Hold
        bench.send(mav.MAVLink_mission_request_list_message(2, 1, mav.MAV_MISSION_TYPE_MISSION), sysid=2)
        bench.step()
        assert of("MISSION_COUNT", bench.sent())[0].count == 0
        assert bench.pilots.nav.flight_mode[1] == HOLD_MODE


def test_a_ground_station_takes_over_a_shown_plan_and_flies_the_rest_of_it_as_a_mission() -> None:
    """An operator's reposition takes the vehicle from its plan (Hold, the mission paused at its leg); Mission mode
    then flies the plan's remaining items as a mission; an upload replaces the plan shown."""
    with Bench([uav(1, (0, 0, 0), PLAN)], threaded=False) as bench:
        nav = bench.pilots.nav
        step_until(bench, lambda: bench.position()[0] > 3.0)
        lat, lon, alt = geodetic(3, 5, 6)
        bench.send(mav.MAVLink_command_int_message(1, 1, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_DO_REPOSITION, 0, 0,
                                                   -1, 0, 0, NAN, round(lat * 1e7), round(lon * 1e7), alt))
        step_for(bench, 8.0)
        assert nav.flight_mode[0] == HOLD_MODE and np.allclose(bench.position(), (3, 5, 6), atol=0.3)
        bench.sent()
        step_for(bench, 1.0)
        current = of("MISSION_CURRENT", bench.sent())[-1]
        assert (current.seq, current.mission_state) == (2, mav.MISSION_STATE_PAUSED)
        bench.send(mav.MAVLink_set_mode_message(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MISSION_MODE))
        bench.step()
        assert nav.flight_mode[0] == MISSION_MODE
        step_until(bench, lambda: not nav.airborne[0])
        assert nav.flight_mode[0] == HOLD_MODE  # the mission is complete
        assert np.allclose(bench.position(), (10, 0, 0), atol=0.3)  # the rest: waypoint, altitude, wait, land
        assert [m.seq for m in of("MISSION_ITEM_REACHED", bench.sent())] == [2, 3, 4, 5]

    with Bench([uav(1, (0, 0, 0), PLAN)], threaded=False) as bench:
        nav = bench.pilots.nav
        step_until(bench, lambda: bench.position()[2] > 3.0)
        lat, lon, _ = geodetic(0, 10, 0)
        bench.send(mav.MAVLink_mission_count_message(1, 1, 1, mav.MAV_MISSION_TYPE_MISSION))
        bench.send(mav.MAVLink_mission_item_int_message(1, 1, 0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                                        mav.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, NAN,
                                                        round(lat * 1e7), round(lon * 1e7), 6,
                                                        mav.MAV_MISSION_TYPE_MISSION))
        bench.step()
        assert of("MISSION_ACK", bench.sent())[0].type == mav.MAV_MISSION_ACCEPTED
        assert [m.command for m in download(bench)] == [mav.MAV_CMD_NAV_WAYPOINT]
        step_for(bench, 5.0)
        assert nav.flight_mode[0] == HOLD_MODE and bench.position()[0] < 0.3  # the plan stopped: it holds


def orbit(radius: float, speed: float, yaw: float, center: tuple[float, float, float]) -> mav.MAVLink_message:
    """DO_ORBIT as a COMMAND_INT in MAV_FRAME_GLOBAL, as QGroundControl's and MAVSDK's Orbit send it."""
    lat, lon, alt = geodetic(*center)
    return mav.MAVLink_command_int_message(1, 1, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_DO_ORBIT, 0, 0, radius, speed,
                                           yaw, NAN, round(lat * 1e7), round(lon * 1e7), alt)


def test_do_orbit_circles_the_centre_at_its_radius_speed_and_direction_facing_as_asked() -> None:
    """As PX4's Orbit: denied on the ground; in flight the vehicle flies to the circle, then around it at the
    speed asked (clockwise for a positive radius), facing the centre, reported as Orbit with
    ORBIT_EXECUTION_STATUS; too fast for the radius, it flies what MPC_ACC_HOR allows; a reposition ends it."""
    takeoff = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, NAN, NAN, NAN, 510.0)
    with Bench([uav(1, (0, 0, 0))], threaded=False) as bench:
        nav = bench.pilots.nav
        bench.step()
        bench.send(orbit(8, 3, 0, (20, 0, 10)))
        bench.step()
        assert of("COMMAND_ACK", bench.sent())[0].result == mav.MAV_RESULT_DENIED
        bench.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        bench.send(takeoff)
        step_until(bench, lambda: bench.position()[2] > 9.5)
        bench.send(orbit(8, 3, 0, (20, 0, 10)))
        bench.step()
        assert of("COMMAND_ACK", bench.sent())[-1].result == mav.MAV_RESULT_ACCEPTED
        assert nav.flight_mode[0] == ORBIT_MODE
        step_for(bench, 15.0)  # to the circle, 12 m away, and onto it
        angles, radii, facing = [], [], []
        for _ in range(round(10.0 / TICK_S)):
            bench.step()
            rel = bench.position()[:2] - (20, 0)
            angles.append(math.atan2(rel[1], rel[0]))
            radii.append(float(np.hypot(*rel)))
            facing.append(math.remainder(float(bench.world.fleet.yaw_rad[0]) - math.atan2(-rel[1], -rel[0]), 2 * math.pi))
        assert max(abs(r - 8) for r in radii) < 0.5
        rate = np.diff(np.unwrap(angles)) / TICK_S
        assert np.median(rate) == pytest.approx(-3 / 8, rel=0.05)  # clockwise: the angle from east falls
        assert max(abs(f) for f in facing[-100:]) < 0.1
        assert abs(bench.position()[2] - 10) < 0.3
        sent = bench.sent()
        status = of("ORBIT_EXECUTION_STATUS", sent)[-1]
        lat, lon, alt = geodetic(20, 0, 10)
        assert (status.radius, status.frame, status.x, status.y) == (8, mav.MAV_FRAME_GLOBAL, round(lat * 1e7),
                                                                     round(lon * 1e7))
        assert status.z == pytest.approx(alt, abs=0.01)
        assert {m.custom_mode for m in of("HEARTBEAT", sent)} == {ORBIT_MODE}

        # counterclockwise on a 2 m circle, asked 10 m/s: MPC_ACC_HOR (3 m/s^2) allows sqrt(3 * 2) m/s
        bench.send(orbit(-2, 10, NAN, (20, 0, 10)))
        step_for(bench, 15.0)
        angles, radii, speeds = [], [], []
        for _ in range(round(5.0 / TICK_S)):
            bench.step()
            rel = bench.position()[:2] - (20, 0)
            angles.append(math.atan2(rel[1], rel[0]))
            radii.append(float(np.hypot(*rel)))
            speeds.append(float(np.hypot(*bench.velocity()[:2])))
        assert np.median(np.diff(np.unwrap(angles))) > 0
        assert np.median(speeds) == pytest.approx(math.sqrt(6), rel=0.05)
        assert max(abs(r - 2) for r in radii) < 1.0  # at the acceleration limit the inner loop lags outward
        bench.send(mav.MAVLink_command_int_message(1, 1, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_DO_REPOSITION, 0, 0, -1,
                                                   0, 0, NAN, round(lat * 1e7), round(lon * 1e7), alt))
        step_for(bench, 1.0)
        assert nav.flight_mode[0] == HOLD_MODE
        bench.sent()
        step_for(bench, 1.0)
        assert of("ORBIT_EXECUTION_STATUS", bench.sent()) == []


def test_a_request_refused_or_taken_and_a_jump_while_disarmed_leave_the_shown_plan_truthful() -> None:
    """A gotoStation request that cannot be flown changes nothing shown; a setHeading taken ends the plan shown
    without reporting its items reached; MISSION_SET_CURRENT on the ground stops the plan there, and arming
    flies the rest as a mission from that item."""
    from utsim.scenario import GotoStation, SetHeading
    from utsim.scenario import Source as Src
    with Bench([uav(1, (0, 0, 0), PLAN)], threaded=False) as bench:
        nav, missions, plan = bench.pilots.nav, bench.pilots.missions, bench.pilots.plan
        step_until(bench, lambda: bench.position()[0] > 3.0)
        missions.reached.clear()
        assert not plan.request(0, GotoStation("gotoStation nowhere", Src("t", 1), "nowhere"), "test")
        assert missions.plan_shown[0] and missions.reached == [] and nav.flight_mode[0] == MISSION_MODE
        assert plan.request(0, SetHeading("setHeading 90", Src("t", 1), 90.0), "test")
        assert not missions.plan_shown[0] and missions.reached == [] and nav.flight_mode[0] == OFFBOARD_MODE
        assert missions.current[0] == 2  # paused at the leg it was flying

    with Bench([uav(1, (0, 0, 0), ["wait 30", *PLAN])], threaded=False) as bench:
        nav, missions = bench.pilots.nav, bench.pilots.missions
        step_for(bench, 1.0)
        bench.send(mav.MAVLink_mission_set_current_message(1, 1, 3))  # the first move
        bench.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        step_for(bench, 0.2)
        assert nav.flight_mode[0] == MISSION_MODE and missions.current[0] == 3 and nav.armed[0]
        step_until(bench, lambda: not nav.airborne[0] and bench.position()[0] > 9.0)  # move, altitude, wait, land
        assert [m.seq for m in of("MISSION_ITEM_REACHED", bench.sent())] == [3, 4, 5, 6]


def test_do_orbit_keeps_the_first_heading_and_its_direction_through_a_stop() -> None:
    """Yaw behaviour 1 holds the heading the vehicle had when the orbit was commanded, not the one it flew in on;
    a speed of 0 keeps the orbit's direction for the next command that gives none."""
    with Bench([uav(1, (0, 0, 0))], threaded=False) as bench:
        nav = bench.pilots.nav
        bench.step()
        bench.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        bench.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, NAN, NAN, NAN, 498.0))
        step_until(bench, lambda: bench.position()[2] > 9.5)
        lat, lon, alt = geodetic(0, 0, 10)
        bench.send(mav.MAVLink_command_int_message(1, 1, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0,
                                                   0, math.radians(30), round(lat * 1e7), round(lon * 1e7), alt))
        step_for(bench, 4.0)
        first = float(bench.world.fleet.yaw_rad[0])  # facing 30 degrees east of north
        assert math.remainder(first - math.radians(60), 2 * math.pi) == pytest.approx(0, abs=0.05)
        bench.send(orbit(-6, 2, 1, (15, 0, 10)))
        step_for(bench, 20.0)
        headings = []
        for _ in range(100):
            bench.step()
            headings.append(math.remainder(float(bench.world.fleet.yaw_rad[0]) - first, 2 * math.pi))
        assert max(abs(h) for h in headings) < 0.05
        bench.send(orbit(NAN, 0, NAN, (15, 0, 10)))
        step_for(bench, 2.0)
        bench.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_ORBIT, 0, NAN, 2, NAN, NAN, NAN, NAN, NAN))
        step_for(bench, 5.0)
        angles = []
        for _ in range(100):
            bench.step()
            rel = bench.position()[:2] - (15, 0)
            angles.append(math.atan2(rel[1], rel[0]))
        assert np.median(np.diff(np.unwrap(angles))) > 0  # still counterclockwise
        assert nav.orbit_radius_m[0] == -6.0
