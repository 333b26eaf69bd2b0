"""What a failsafe does to a UAV, as PX4's commander does it; the data-link and offboard-loss failsafes share it.

Each failsafe maps its parameter's values (NAV_DLL_ACT, COM_OBL_RC_ACT) to one of these
actions; the commands go through the command handler, so the recording has them as command
events with the failsafe's note.
"""

from __future__ import annotations

import logging
from enum import Enum

import numpy as np
from pymavlink.dialects.v20 import common as mav

from agents.core.cmd import ACCEPTED, FORCE_DISARM_MAGIC, Cmd
from agents.core.commands import CommandHandler
from agents.core.nav import HOLD_MODE, Driver, Mode

log = logging.getLogger(__name__)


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


def battery_failsafe(handler: CommandHandler, charge: np.ndarray) -> list[tuple[int, str]]:
    """As PX4's battery failsafe: at BAT_CRIT_THR return to launch (or land, COM_LOW_BAT_ACT 2) once; at
    BAT_EMERGEN_THR land (COM_LOW_BAT_ACT 3). The (row, reason) of each emergency it raises."""
    nav, params = handler.nav, handler.params
    action = params.column("COM_LOW_BAT_ACT")
    live = nav.armed & nav.airborne & ~nav.collided
    raised = []
    critical = live & ~nav.failsafe & (charge <= params.column("BAT_CRIT_THR")) & (action > 0)
    for row in np.flatnonzero(critical).tolist():
        nav.failsafe[row] = True
        nav.driver[row] = Driver.OPERATOR
        if action[row] == 2:
            handler.land(row)
            what = "land"
        else:
            handler.return_to_launch(row)
            what = "return to launch"
        reason = f"battery critical ({charge[row]:.0%}): {what}"
        log.warning("uav %d: %s", handler.uid(row), reason)
        raised.append((row, reason))
    emergency = live & nav.failsafe & (charge <= params.column("BAT_EMERGEN_THR")) & (action == 3) \
        & (nav.mode != Mode.LAND)
    for row in np.flatnonzero(emergency).tolist():
        handler.land(row)
        raised.append((row, f"battery emergency ({charge[row]:.0%}): land"))
    return raised
