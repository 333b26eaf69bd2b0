"""STATUSTEXT announcements of what changed in a vehicle, worded as PX4 words them.

PX4's commander and land detector tell the ground station when a vehicle arms or
disarms and why, when it takes off and lands, and its navigator when a mission ends;
QGroundControl shows and speaks them. Here they come from comparing each vehicle's
state after a tick with the last announced state, for the vehicles that have a MAVLink
endpoint only (the rest of a large fleet costs one masked comparison).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import common as mav

from agents.core.nav import DISARM_TEXT, MISSION_MODE, RTL_MODE, Nav

INFO = mav.MAV_SEVERITY_INFO
CRITICAL = mav.MAV_SEVERITY_CRITICAL


class Announcements:
    """For N vehicles: what to announce since the last check."""

    def __init__(self, nav: Nav, mission_done: Callable[[int], bool]) -> None:
        self.nav = nav
        self.mission_done = mission_done
        """Whether row has flown its mission's last item."""
        self.armed = nav.armed.copy()
        self.airborne = nav.airborne.copy()
        self.flight_mode = nav.flight_mode.copy()
        self.collided = nav.collided.copy()
        self._seen = False
        """Whether a tick has been checked: the first one only sets the state (a UAV may start in the air)."""

    def check(self, rows: np.ndarray) -> list[tuple[int, int, str]]:
        """(row, MAV_SEVERITY, text) of each change of `rows` since the last check, in PX4's order."""
        nav = self.nav
        if not self._seen:
            self._seen = True
            self.armed[:], self.airborne[:], self.flight_mode[:] = nav.armed, nav.airborne, nav.flight_mode
            self.collided[:] = nav.collided
            return []
        changed = rows[(nav.armed[rows] != self.armed[rows]) | (nav.airborne[rows] != self.airborne[rows])
                       | (nav.flight_mode[rows] != self.flight_mode[rows]) | (nav.collided[rows] != self.collided[rows])]
        out: list[tuple[int, int, str]] = []
        for row in changed.tolist():
            if nav.collided[row] and not self.collided[row]:
                out.append((row, CRITICAL, "Collision detected: motors stopped"))
            was_armed, was_airborne, was_mode = bool(self.armed[row]), bool(self.airborne[row]), self.flight_mode[row]
            armed, airborne, mode = bool(nav.armed[row]), bool(nav.airborne[row]), nav.flight_mode[row]
            if armed and not was_armed:
                out.append((row, INFO, "Armed by external command"))
            if airborne and not was_airborne:
                out.append((row, INFO, "Takeoff detected"))
            if was_airborne and not airborne and not nav.collided[row]:
                out.append((row, INFO, "Landing detected"))
            if mode == RTL_MODE and was_mode != RTL_MODE:
                out.append((row, INFO, "RTL: start return"))
            if was_mode == MISSION_MODE and mode != MISSION_MODE and self.mission_done(row):
                out.append((row, INFO, "Mission finished, loitering" if airborne else "Mission finished, landed"))
            if was_armed and not armed:
                out.append((row, INFO, DISARM_TEXT[int(nav.disarmed_by[row])]))
        self.armed[changed] = nav.armed[changed]
        self.airborne[changed] = nav.airborne[changed]
        self.flight_mode[changed] = nav.flight_mode[changed]
        self.collided[changed] = nav.collided[changed]
        return out
