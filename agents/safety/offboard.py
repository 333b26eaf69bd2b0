"""The offboard loss failsafe: a ground station's setpoints stop, the UAV leaves OFFBOARD.

As PX4: once no SET_POSITION_TARGET_* has come for COM_OF_LOSS_T seconds (default 1 s),
an armed UAV in OFFBOARD switches to the mode COM_OBL_RC_ACT selects (default 0), and
says so in a STATUSTEXT. The switch goes through the command handler, so the recording
has it as a command event (note "offboard lost"). Without RC, which UTSim has none of,
the manual modes hold:

=====  ==================  ====================================================================
value  PX4                 here
=====  ==================  ====================================================================
0      Position mode       Hold (AUTO.LOITER) where the UAV is
1      Altitude mode       Hold
2      Manual, Stabilized  Hold
3      Return mode         Return to launch; Land where it cannot return (not airborne)
4      Land mode           Land where it is
5      Hold mode           Hold
6      Terminate           motors stopped (force disarm: an airborne UAV falls), mode Hold shown
7      Disarm              motors stopped, as Terminate
=====  ==================  ====================================================================

Not modelled: PX4's COM_FAIL_ACT_T delay (hold first, then the action); here the action
starts at once. The plan's setHeading is no stream (`Setpoints.planned`) and is
never lost; a disarmed UAV in OFFBOARD has nothing to lose either, but once armed
without a setpoint stream it leaves OFFBOARD at once.
"""

from __future__ import annotations

import logging

import numpy as np
from pymavlink.dialects.v20 import common as mav

from agents.core.commands import CommandHandler
from agents.core.nav import OFFBOARD_MODE
from agents.safety.failsafe import Action, act

log = logging.getLogger(__name__)

NOTE = "offboard lost"
"""The note of the commands the failsafe issues, in the command events."""
ACTIONS = {3: Action.RETURN, 4: Action.LAND, 6: Action.STOP, 7: Action.STOP}
"""The COM_OBL_RC_ACT values that do not hold."""


def lost(handler: CommandHandler) -> np.ndarray:
    """Rows (ascending) armed in OFFBOARD whose ground station's last setpoint is COM_OF_LOSS_T old or older."""
    nav = handler.nav
    watched = np.flatnonzero((nav.flight_mode == OFFBOARD_MODE) & nav.armed & ~handler.setpoints.planned)
    return watched[handler.setpoints.stale(watched)] if watched.size else watched


def leave(handler: CommandHandler, row: int) -> tuple[int, str]:
    """Take `row` out of OFFBOARD per its COM_OBL_RC_ACT; (MAV_SEVERITY, text) for the ground station."""
    action = ACTIONS.get(int(handler.params.get(row, "COM_OBL_RC_ACT")), Action.HOLD)
    seconds = handler.params.get(row, "COM_OF_LOSS_T")
    what = act(handler, row, action, NOTE)
    severity = mav.MAV_SEVERITY_CRITICAL if action is Action.STOP else mav.MAV_SEVERITY_WARNING
    text = f"offboard lost after {seconds:g} s: {what}"
    log.warning("uav %d: %s", handler.uid(row), text)
    return severity, text
