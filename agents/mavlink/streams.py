"""The message streams of one vehicle and the commands about them, as PX4's mavlink_main serves them.

Each message streams at its interval (telemetry.DEFAULT_INTERVALS_S to start with), in sim
time. SET_MESSAGE_INTERVAL changes one (0: back to the default, -1: off), GET_MESSAGE_INTERVAL
reports one in MESSAGE_INTERVAL (-1 for one not streamed), REQUEST_MESSAGE sends one once,
and REQUEST_AUTOPILOT_CAPABILITIES and GET_HOME_POSITION are the requests of AUTOPILOT_VERSION
and HOME_POSITION they stand for.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mav

from agents.core.cmd import ACCEPTED, DENIED, Cmd, finite
from agents.mavlink.telemetry import DEFAULT_INTERVALS_S, Telemetry

STREAM_COMMANDS = (mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAV_CMD_GET_MESSAGE_INTERVAL, mav.MAV_CMD_REQUEST_MESSAGE,
                   mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, mav.MAV_CMD_GET_HOME_POSITION)
"""The commands a vehicle's streams answer (the rest go to the autopilots' command handler)."""


class Streams:
    """What one vehicle streams, built by `telemetry`."""

    def __init__(self, telemetry: Telemetry) -> None:
        self.telemetry = telemetry
        self.interval_ns = {m: int(s * 1e9) for m, s in DEFAULT_INTERVALS_S.items()}
        """Sim ns between two of each message streamed (0 or absent: not streamed)."""
        self.next_ns: dict[int, int] = {}
        """Sim time each streamed message is next due."""

    def due(self, now_ns: int) -> list[mav.MAVLink_message]:
        """The messages due at sim time `now_ns` (a late one is not sent twice to catch up)."""
        out = []
        for msg_id, interval in self.interval_ns.items():
            if interval <= 0:
                continue
            due = self.next_ns.get(msg_id, now_ns)
            if now_ns >= due:
                msg = self.telemetry.build(msg_id)
                if msg is not None:
                    out.append(msg)
                self.next_ns[msg_id] = max(due + interval, now_ns - interval // 2)
        return out

    def command(self, cmd: Cmd) -> tuple[int, list[mav.MAVLink_message]]:
        """The MAV_RESULT of one of STREAM_COMMANDS, and what to send after its COMMAND_ACK."""
        c = cmd.command
        msg_id = int(cmd.p1) if finite(cmd.p1) else -1
        if c == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not finite(cmd.p2) or mav.mavlink_map.get(msg_id) is None:
                return DENIED, []
            interval_us = cmd.p2
            if interval_us == 0:
                default = DEFAULT_INTERVALS_S.get(msg_id)
                self.interval_ns[msg_id] = int(default * 1e9) if default else 0
            elif interval_us < 0:
                self.interval_ns[msg_id] = 0
            else:
                if not self.telemetry.builds(msg_id):
                    return DENIED, []
                self.interval_ns[msg_id] = int(interval_us * 1000)
            self.next_ns.pop(msg_id, None)
            return ACCEPTED, []
        if c == mav.MAV_CMD_GET_MESSAGE_INTERVAL:
            if mav.mavlink_map.get(msg_id) is None:
                return DENIED, []
            interval_ns = self.interval_ns.get(msg_id, 0)
            # as PX4: the interval in us, -1 for a message not streamed (0 would mean "the default rate")
            return ACCEPTED, [mav.MAVLink_message_interval_message(msg_id, interval_ns // 1000 if interval_ns > 0
                                                                   else -1)]
        if c == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            msg_id = mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        elif c == mav.MAV_CMD_GET_HOME_POSITION:
            msg_id = mav.MAVLINK_MSG_ID_HOME_POSITION
        elif c != mav.MAV_CMD_REQUEST_MESSAGE:
            return DENIED, []
        reply = self.telemetry.build(msg_id)
        return (ACCEPTED, [reply]) if reply is not None else (DENIED, [])
