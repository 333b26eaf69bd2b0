"""What a command is and what it answers: MAV_CMD with its parameters, MAV_RESULT, mission items.

Everything that steers a UAV (the scenario's command lists, uploaded missions, ground
control) is a :class:`Cmd` handled by :class:`agents.core.commands.CommandHandler`, which
answers a MAV_RESULT. UTSim's own actions that MAVLink lacks use the user commands:
MAV_CMD_USER_1 power on/off (param1 1/0), MAV_CMD_USER_2 recharge at a station,
MAV_CMD_USER_3 refuel at a station.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mav

ACCEPTED = mav.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = mav.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = mav.MAV_RESULT_DENIED
UNSUPPORTED = mav.MAV_RESULT_UNSUPPORTED
FAILED = mav.MAV_RESULT_FAILED

CMD_POWER = mav.MAV_CMD_USER_1
CMD_RECHARGE = mav.MAV_CMD_USER_2
CMD_REFUEL = mav.MAV_CMD_USER_3
FORCE_DISARM_MAGIC = 21196.0

NAN = float("nan")
NEVER_NS = -(1 << 62)
"""A sim time long before any run: of a setpoint never received."""


WORLD_FRAME = 256
"""Not a MAVLink frame (theirs are a byte): a command's x, y, z in world-frame metres (x east, y north, z up).
The scripted plan's own commands are given so: they need no round trip through WGS-84."""


@dataclass(frozen=True)
class Cmd:
    """A MAV_CMD with its seven parameters; x, y, z are latitude, longitude (degrees) and altitude, or metres in
    WORLD_FRAME."""

    command: int
    p1: float = NAN
    p2: float = NAN
    p3: float = NAN
    p4: float = NAN
    x: float = NAN
    y: float = NAN
    z: float = NAN
    frame: int = mav.MAV_FRAME_GLOBAL


def finite(value: float) -> bool:
    return value is not None and math.isfinite(value)


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT of an uploaded mission (or one leg of the plan a vehicle shows as its mission)."""

    seq: int
    frame: int
    command: int
    p1: float
    p2: float
    p3: float
    p4: float
    x: float
    """Latitude, degrees (MISSION_ITEM_INT x / 1e7)."""
    y: float
    """Longitude, degrees."""
    z: float
    autocontinue: int = 1
