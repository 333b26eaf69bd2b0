"""Each part of a MAVLink vehicle alone (parameters, missions, streams, commands): no socket, no bench.

A part is built on real autopilots and a `Send` that keeps what it sends with its destination
(None: every peer), and is fed pymavlink messages as a ground station sends them.
"""

from __future__ import annotations

import numpy as np
from helpers import PointMassWorld, uav
from pymavlink.dialects.v20 import common as mav

from agents.autopilot import Autopilots
from agents.core.cmd import Cmd
from agents.core.params import INDEX, REAL32, SPECS
from agents.mavlink.commands_protocol import UNSET_INT, CommandProtocol
from agents.mavlink.mission_protocol import UPLOAD_RETRIES, UPLOAD_RETRY_S, MissionProtocol
from agents.mavlink.params_protocol import ParamProtocol
from agents.mavlink.streams import Streams
from agents.mavlink.telemetry import Telemetry
from agents.mavlink.udp import Address
from utsim import geo

GCS: Address = ("10.0.0.9", 14550)
NAN = float("nan")


class Outbox:
    """A part's Send: (message, destination) in order."""

    def __init__(self) -> None:
        self.sent: list[tuple[mav.MAVLink_message, Address | None]] = []

    def __call__(self, msg: mav.MAVLink_message, to: Address | None = None) -> None:
        self.sent.append((msg, to))

    def take(self) -> list[tuple[mav.MAVLink_message, Address | None]]:
        out, self.sent = self.sent, []
        return out


def wire(msg: mav.MAVLink_message, sysid: int = 255, compid: int = 190) -> mav.MAVLink_message:
    """`msg` as the vehicle receives it from a ground station: packed, then parsed."""
    return mav.MAVLink(None).decode(bytearray(msg.pack(mav.MAVLink(None, srcSystem=sysid, srcComponent=compid))))


def flying_pilots(commands: tuple[str, ...] = ()) -> tuple[Autopilots, PointMassWorld]:
    craft = uav(1, (0, 0, 10), commands)
    pilots = Autopilots.for_uavs([craft], 5_000_000_000)
    world = PointMassWorld([craft])
    world.apply(pilots.step(world.observe()))
    return pilots, world


def test_parameters_alone_read_by_name_and_index_set_within_range_echo_to_all_and_refuse_the_unknown() -> None:
    pilots, _ = flying_pilots()
    out = Outbox()
    params = ParamProtocol(pilots, 0, 1, out)
    params.on_request_read(wire(mav.MAVLink_param_request_read_message(1, 1, b"MPC_XY_CRUISE", -1)), GCS)
    index = INDEX["RTL_RETURN_ALT"]
    params.on_request_read(wire(mav.MAVLink_param_request_read_message(1, 1, b"", index)), GCS)
    (by_name, to1), (by_index, to2) = out.take()
    assert (by_name.param_id, by_name.param_value, by_name.param_count, to1) == ("MPC_XY_CRUISE", 5.0, len(SPECS), GCS)
    assert (by_index.param_id, by_index.param_index, to2) == ("RTL_RETURN_ALT", index, GCS)

    params.on_set(wire(mav.MAVLink_param_set_message(1, 1, b"MPC_XY_CRUISE", 99.0, REAL32)), GCS)
    (echo, to), = out.take()
    assert (echo.param_value, to) == (99.0, None)  # within MPC_XY_CRUISE's range; the echo goes to every peer
    assert pilots.nav.cruise_mps[0] == float(pilots.fleet.max_speed_mps[0])  # flown at most at the type's speed
    params.on_set(wire(mav.MAVLink_param_set_message(1, 1, b"MAV_SYS_ID", 7.0, mav.MAV_PARAM_TYPE_INT32)), GCS)
    assert pilots.params.get(0, "MAV_SYS_ID") == 1.0  # the live id stays
    out.take()

    params.on_set(wire(mav.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 1.0, REAL32)), GCS)
    params.on_request_read(wire(mav.MAVLink_param_request_read_message(1, 1, b"", 9999)), GCS)
    (unknown, to1), (beyond, to2) = out.take()
    assert (unknown.get_type(), unknown.param_id, unknown.error, to1) == (
        "PARAM_ERROR", "NO_SUCH_PARAM", mav.MAV_PARAM_ERROR_DOES_NOT_EXIST, GCS)
    assert (beyond.param_index, beyond.target_system, beyond.target_component, to2) == (9999, 255, 190, GCS)


def test_a_mission_upload_alone_asks_again_on_its_clock_then_gives_up_and_reports_progress() -> None:
    pilots, _ = flying_pilots()
    out = Outbox()
    now = [100.0]
    missions = MissionProtocol(pilots, 0, 1, out, Telemetry(pilots, 0), clock=lambda: now[0])
    missions.on_count(wire(mav.MAVLink_mission_count_message(1, 1, 2, 0)), GCS)
    (ask, to), = out.take()
    assert (ask.get_type(), ask.seq, ask.target_system, to) == ("MISSION_REQUEST_INT", 0, 255, GCS)
    now[0] += UPLOAD_RETRY_S * 0.9
    missions.retry()
    assert out.take() == []  # not yet
    asked = []
    for _ in range(UPLOAD_RETRIES):
        now[0] += UPLOAD_RETRY_S
        missions.retry()
        asked += [m.seq for m, _ in out.take()]
    assert asked == [0] * UPLOAD_RETRIES
    now[0] += UPLOAD_RETRY_S
    missions.retry()
    (cancel, to), = out.take()
    assert (cancel.get_type(), cancel.type, to) == ("MISSION_ACK", mav.MAV_MISSION_OPERATION_CANCELLED, GCS)
    assert missions.upload is None

    lat, lon, _ = geo.enu_to_geodetic(pilots.handler.origin, np.array([20.0, 0.0, 10.0]))
    missions.on_count(wire(mav.MAVLink_mission_count_message(1, 1, 1, 0)), GCS)
    missions.on_item_int(wire(mav.MAVLink_mission_item_int_message(
        1, 1, 0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, NAN,
        round(float(lat) * 1e7), round(float(lon) * 1e7), 10)), GCS)
    assert [m.get_type() for m, _ in out.take()] == ["MISSION_REQUEST_INT", "MISSION_ACK"]
    pilots.missions.reached.append((0, 0))
    missions.progress()
    sent = out.take()
    assert [(m.get_type(), to) for m, to in sent] == [("MISSION_ITEM_REACHED", None), ("MISSION_CURRENT", None)]
    assert (sent[1][0].seq, sent[1][0].total) == (0, 1)


def test_streams_alone_send_at_their_intervals_and_the_interval_commands_change_them() -> None:
    pilots, _ = flying_pilots()
    streams = Streams(Telemetry(pilots, 0))
    sent: list[str] = []
    for tick in range(500):  # 10 s of 20 ms ticks
        sent += [m.get_type() for m in streams.due(tick * 20_000_000)]
    assert sent.count("HEARTBEAT") == 10 and sent.count("GLOBAL_POSITION_INT") == 100
    assert "ORBIT_EXECUTION_STATUS" not in sent and "ATTITUDE_QUATERNION" not in sent  # not orbiting; not asked

    def command(cmd: int, *params: float) -> tuple[int, list[mav.MAVLink_message]]:
        p = list(params) + [0.0] * (7 - len(params))
        return streams.command(Cmd(cmd, *p))

    quaternion = mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
    assert command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, quaternion, 50_000) == (mav.MAV_RESULT_ACCEPTED, [])
    assert command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HEARTBEAT, -1)[0] == mav.MAV_RESULT_ACCEPTED
    sent = []
    for tick in range(500, 550):  # 1 s
        sent += [m.get_type() for m in streams.due(tick * 20_000_000)]
    assert sent.count("ATTITUDE_QUATERNION") == 20 and "HEARTBEAT" not in sent
    result, (reply,) = command(mav.MAV_CMD_GET_MESSAGE_INTERVAL, quaternion)
    assert (result, reply.message_id, reply.interval_us) == (mav.MAV_RESULT_ACCEPTED, quaternion, 50_000)
    command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HEARTBEAT, 0)  # back to the default
    assert command(mav.MAV_CMD_GET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HEARTBEAT)[1][0].interval_us == 1_000_000
    assert command(mav.MAV_CMD_GET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_SCALED_IMU)[1][0].interval_us == -1
    assert command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_SCALED_IMU, 1000)[0] == mav.MAV_RESULT_DENIED
    assert command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 99_999, 1000)[0] == mav.MAV_RESULT_DENIED  # no such message
    orbit_status = mav.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS
    assert command(mav.MAV_CMD_REQUEST_MESSAGE, orbit_status) == (mav.MAV_RESULT_DENIED, [])  # not orbiting
    result, (version,) = command(mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert (result, version.get_type()) == (mav.MAV_RESULT_ACCEPTED, "AUTOPILOT_VERSION")


def test_commands_alone_are_acknowledged_once_to_their_sender_and_an_unset_int_keeps_the_target() -> None:
    pilots, _ = flying_pilots()
    out = Outbox()
    commands = CommandProtocol(pilots, 0, Streams(Telemetry(pilots, 0)), out)
    lat, lon, alt = geo.enu_to_geodetic(pilots.handler.origin, np.array([30.0, 40.0, 12.0]))
    commands.on_command_int(wire(mav.MAVLink_command_int_message(
        1, 1, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, NAN, round(float(lat) * 1e7),
        round(float(lon) * 1e7), float(alt)), sysid=254, compid=1), GCS)
    (ack, to), = out.take()
    assert (ack.command, ack.result, ack.target_system, ack.target_component, to) == (
        mav.MAV_CMD_DO_REPOSITION, mav.MAV_RESULT_ACCEPTED, 254, 1, GCS)
    assert np.allclose(pilots.nav.target[0], (30, 40, 12), atol=0.01)
    # QGroundControl's Change Altitude: x and y left out (INT32_MAX) keep the target's, the altitude changes
    commands.on_command_int(wire(mav.MAVLink_command_int_message(
        1, 1, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, NAN, UNSET_INT, UNSET_INT,
        float(alt) + 5)), GCS)
    assert np.allclose(pilots.nav.target[0], (30, 40, 17), atol=0.01)
    commands.on_command_long(wire(mav.MAVLink_command_long_message(
        1, 1, mav.MAV_CMD_GET_MESSAGE_INTERVAL, 0, mav.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0)), GCS)
    commands.on_command_long(wire(mav.MAVLink_command_long_message(1, 1, 42424, 0, 0, 0, 0, 0, 0, 0, 0)), GCS)
    sent = out.take()
    assert [(m.get_type(), getattr(m, "result", None)) for m, _ in sent] == [
        ("COMMAND_ACK", mav.MAV_RESULT_ACCEPTED), ("COMMAND_ACK", mav.MAV_RESULT_ACCEPTED),
        ("MESSAGE_INTERVAL", None), ("COMMAND_ACK", mav.MAV_RESULT_UNSUPPORTED)]
    assert commands.acks == {mav.MAV_RESULT_ACCEPTED: 3, mav.MAV_RESULT_UNSUPPORTED: 1}
    commands.on_position_target_local(wire(mav.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mav.MAV_FRAME_BODY_NED, 0b110111111000, 1, 2, -3, 0, 0, 0, 0, 0, 0, 0, 0)), GCS)
    assert commands.ignored == 1  # a frame the vehicle does not take
