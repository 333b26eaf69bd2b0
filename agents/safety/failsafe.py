"""What a failsafe does to a UAV, as PX4's commander does it; the data-link and offboard-loss failsafes share it.

Each failsafe maps its parameter's values (NAV_DLL_ACT, COM_OBL_RC_ACT) to one of these
actions; the commands go through the command handler, so the recording has them as command
events with the failsafe's note.
"""

from __future__ import annotations

from enum import Enum

from pymavlink.dialects.v20 import common as mav

from agents.core.cmd import ACCEPTED, FORCE_DISARM_MAGIC, Cmd
from agents.core.commands import CommandHandler
from agents.core.nav import HOLD_MODE, Driver


class Action(Enum):
    NONE = "no action"
    HOLD = "hold"
    """Hold (AUTO.LOITER) where the UAV is."""
    RETURN = "return to launch"
    """Return to launch; Land where it cannot return."""
    LAND = "land"
    STOP = "motors stopped"
    """Force disarm (an airborne UAV falls), mode Hold shown: PX4's Terminate and Disarm."""


def act(handler: CommandHandler, row: int, action: Action, note: str) -> str:
    """Do `action` to `row`; what was done, for the STATUSTEXT (a Return that cannot be flown lands)."""
    def do(cmd: Cmd) -> bool:
        return handler.handle(row, cmd, Driver.OPERATOR, note) == ACCEPTED

    if action is Action.RETURN and do(Cmd(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH)):
        return Action.RETURN.value
    if action in (Action.RETURN, Action.LAND):
        do(Cmd(mav.MAV_CMD_NAV_LAND))
        return Action.LAND.value
    if action is Action.STOP:
        do(Cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, FORCE_DISARM_MAGIC))
    if action is not Action.NONE:
        handler.set_mode(row, HOLD_MODE, Driver.OPERATOR, note)
    return action.value
