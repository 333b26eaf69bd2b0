"""The data-link loss failsafe: the ground station's heartbeats stop, the UAV does what NAV_DLL_ACT says.

As PX4's commander: once a ground station's HEARTBEAT (type GCS) has been heard, an armed
UAV that hears none for COM_DL_LOSS_T seconds (default 10) has lost its data link. The
seconds are wall seconds: ground stations send their heartbeats by the wall clock, so a run
faster than real time must not read their gaps as a loss (in a real-time run the two agree); NAV_DLL_ACT (default 0) says what it does, once per loss, with a STATUSTEXT. A
heartbeat again is "Data link regained"; the UAV stays in the mode the failsafe put it in,
as in PX4, until the operator changes it.

=====  ==============  ====================================================================
value  PX4             here
=====  ==============  ====================================================================
0      Disabled        nothing but the STATUSTEXT
1      Hold mode       Hold (AUTO.LOITER) where the UAV is
2      Return mode     Return to launch; Land where it cannot return
3      Land mode       Land where it is
5      Terminate       motors stopped (force disarm: an airborne UAV falls)
6      Disarm          motors stopped, as Terminate
=====  ==============  ====================================================================
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mav

from agents.core.commands import CommandHandler
from agents.safety.failsafe import Action, act

log = logging.getLogger(__name__)

NOTE = "data link lost"
"""The note of the commands the failsafe issues, in the command events."""
ACTIONS = {1: Action.HOLD, 2: Action.RETURN, 3: Action.LAND, 5: Action.STOP, 6: Action.STOP}
"""NAV_DLL_ACT values (any other: no action)."""


class DataLink:
    """One vehicle's link to its ground stations."""

    def __init__(self, handler: CommandHandler, row: int, clock: Callable[[], float] = time.monotonic) -> None:
        self.handler = handler
        self.row = row
        self.clock = clock
        """Wall seconds (a test gives its own)."""
        self.heard_s: float | None = None
        """Wall time of the last ground-station heartbeat; None before the first."""
        self.lost = False

    def heartbeat(self) -> str | None:
        """A ground station's heartbeat now; the notice to send when it ends a loss."""
        self.heard_s = self.clock()
        if self.lost:
            self.lost = False
            log.info("uav %d: data link regained", self.handler.uid(self.row))
            return "Data link regained"
        return None

    def check(self) -> tuple[int, str] | None:
        """(MAV_SEVERITY, text) when the link is lost now and the failsafe acts, else None."""
        if self.heard_s is None or self.lost:
            return None
        params = self.handler.params
        timeout_s = params.get(self.row, "COM_DL_LOSS_T")
        if self.clock() - self.heard_s < timeout_s or not self.handler.nav.armed[self.row]:
            return None
        self.lost = True
        action = ACTIONS.get(int(params.get(self.row, "NAV_DLL_ACT")), Action.NONE)
        severity, what = mav.MAV_SEVERITY_CRITICAL, act(self.handler, self.row, action, NOTE)
        text = f"Data link lost after {timeout_s:g} s: {what}"
        log.warning("uav %d: %s", self.handler.uid(self.row), text)
        return severity, text
