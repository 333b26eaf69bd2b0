"""PX4's automatic disarming on the ground, for the vehicles a ground station flies.

As PX4's commander does: a vehicle armed and waiting on the ground (motors idle, not
taking off) disarms by itself after COM_DISARM_LAND seconds when it has just landed, and
after COM_DISARM_PRFLT seconds when it was armed and never took off; a value of zero or
less turns that timer off. Scenario UAVs keep the simulator's rule (disarmed at
touchdown, never on a timer): their plans arm and fly legs themselves.
"""

from __future__ import annotations

import numpy as np

from agents.core.commands import CommandHandler
from agents.core.nav import DISARMED_BY_LANDING, DISARMED_BY_PREFLIGHT, Mode, Nav
from agents.core.params import Params


class AutoDisarm:
    """The two timers, per vehicle, in sim time."""

    def __init__(self, nav: Nav, params: Params, handler: CommandHandler) -> None:
        self.nav = nav
        self.params = params
        self.handler = handler
        n = nav.armed.size
        self.waiting_since_ns = np.full(n, -1, dtype=np.int64)
        """(N,) sim time since when it has waited armed on the ground (-1: it is not waiting)."""
        self.flew = np.zeros(n, dtype=bool)
        """(N,) it has been airborne since it was last armed (so it landed: COM_DISARM_LAND)."""

    def check(self, now_ns: int) -> None:
        nav = self.nav
        self.flew |= nav.airborne
        self.flew &= nav.armed
        waiting = nav.attended & nav.armed & ~nav.airborne & ~nav.collided & (nav.mode == Mode.IDLE)
        self.waiting_since_ns[~waiting] = -1
        self.waiting_since_ns[waiting & (self.waiting_since_ns < 0)] = now_ns
        limit_s = np.where(self.flew, self.params.column("COM_DISARM_LAND"), self.params.column("COM_DISARM_PRFLT"))
        due = waiting & (limit_s > 0) & (now_ns - self.waiting_since_ns >= limit_s * 1e9)
        for row in np.flatnonzero(due).tolist():
            self.handler.nav.disarm(row, DISARMED_BY_LANDING if self.flew[row] else DISARMED_BY_PREFLIGHT)
            self.waiting_since_ns[row] = -1
            self.flew[row] = False
