"""The command protocol of one vehicle, as PX4's commander and mavlink_receiver answer it.

Every COMMAND_LONG / COMMAND_INT gets exactly one COMMAND_ACK, to its sender. The
commands about streams go to the vehicle's streams; every other command goes to the
autopilots' shared CommandHandler (the one the scenario plans use). SET_MODE is
DO_SET_MODE; SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT are offboard setpoints.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from pymavlink.dialects.v20 import common as mav

from agents.core.cmd import Cmd
from agents.core.nav import Driver
from agents.mavlink.protocol import GLOBAL_INT_FRAMES, Handler, Send, sender
from agents.mavlink.streams import STREAM_COMMANDS, Streams
from agents.mavlink.udp import Address
from utsim import geo

if TYPE_CHECKING:
    from agents.autopilot import Autopilots

UNSET_INT = 0x7FFFFFFF
"""COMMAND_INT's x or y left out (INT32_MAX): read as NaN, "keep the current value"."""
POSITION_IGNORED, VELOCITY_IGNORED = 0b111, 0b111000
"""SET_POSITION_TARGET_* type_mask bits: position, velocity ignored."""


class CommandProtocol:
    """Commands to row `row` of `pilots`."""

    def __init__(self, pilots: Autopilots, row: int, streams: Streams, send: Send) -> None:
        self.pilots = pilots
        self.row = row
        self.streams = streams
        self.send = send
        self.acks: dict[int, int] = {}
        """COMMAND_ACKs sent, by MAV_RESULT."""
        self.ignored = 0
        """Setpoints in a frame the vehicle does not take."""

    def handlers(self) -> dict[str, Handler]:
        return {"COMMAND_LONG": self.on_command_long, "COMMAND_INT": self.on_command_int,
                "SET_MODE": self.on_set_mode, "SET_POSITION_TARGET_LOCAL_NED": self.on_position_target_local,
                "SET_POSITION_TARGET_GLOBAL_INT": self.on_position_target_global}

    def on_command_long(self, msg: mav.MAVLink_message, addr: Address) -> None:
        self.command(Cmd(msg.command, msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                         msg.param7, mav.MAV_FRAME_GLOBAL), msg, addr)

    def on_command_int(self, msg: mav.MAVLink_message, addr: Address) -> None:
        if msg.frame in GLOBAL_INT_FRAMES:
            x = msg.x / 1e7 if msg.x != UNSET_INT else float("nan")
            y = msg.y / 1e7 if msg.y != UNSET_INT else float("nan")
        else:
            x, y = float(msg.x), float(msg.y)
        self.command(Cmd(msg.command, msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z, msg.frame), msg,
                     addr)

    def command(self, cmd: Cmd, msg: mav.MAVLink_message, addr: Address) -> None:
        """Obey `cmd` (from `msg`), acknowledge it once to its sender, then send what it asked for."""
        replies: list[mav.MAVLink_message] = []
        if cmd.command in STREAM_COMMANDS:
            result, replies = self.streams.command(cmd)
        else:
            result = self.pilots.handler.handle(self.row, cmd, Driver.OPERATOR)
        self.acks[result] = self.acks.get(result, 0) + 1
        self.send(mav.MAVLink_command_ack_message(cmd.command, result, 0, 0, *sender(msg)), addr)
        for reply in replies:
            self.send(reply, addr)

    def on_set_mode(self, msg: mav.MAVLink_message, addr: Address) -> None:
        if msg.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.pilots.handler.set_mode(self.row, msg.custom_mode, Driver.OPERATOR)

    # -- offboard ------------------------------------------------------------------------------

    def on_position_target_local(self, msg: mav.MAVLink_message, addr: Address) -> None:
        if msg.coordinate_frame != mav.MAV_FRAME_LOCAL_NED:
            self.ignored += 1
            return
        handler = self.pilots.handler
        if not msg.type_mask & POSITION_IGNORED:  # local NED about the world origin
            handler.setpoints.set_position(self.row, geo.ned_to_enu(np.array([msg.x, msg.y, msg.z])))
        elif not msg.type_mask & VELOCITY_IGNORED:
            handler.setpoints.set_velocity(self.row, geo.ned_to_enu(np.array([msg.vx, msg.vy, msg.vz])))
        self._note_offboard()

    def on_position_target_global(self, msg: mav.MAVLink_message, addr: Address) -> None:
        handler = self.pilots.handler
        if not msg.type_mask & POSITION_IGNORED:
            point = handler.frames.world_point(self.row, Cmd(mav.MAV_CMD_DO_REPOSITION, x=msg.lat_int / 1e7,
                                                      y=msg.lon_int / 1e7, z=msg.alt, frame=msg.coordinate_frame))
            handler.setpoints.set_position(self.row, point)
        elif not msg.type_mask & VELOCITY_IGNORED:
            handler.setpoints.set_velocity(self.row, geo.ned_to_enu(np.array([msg.vx, msg.vy, msg.vz])))
        self._note_offboard()

    def _note_offboard(self) -> None:
        nav = self.pilots.nav
        if nav.driver[self.row] == Driver.PLAN:
            nav.driver[self.row] = Driver.OPERATOR
