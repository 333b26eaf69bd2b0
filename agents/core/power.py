"""UTSim's power switch and stations: MAV_CMD_USER_1 power on/off, USER_2 recharge, USER_3 refuel.

A station serves a UAV landed within STATION_RADIUS_M of it: a recharge lasts the time its
charge_time_s takes to fill what is missing, a refuel is at once.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np

from agents.core.battery import Battery
from agents.core.cmd import ACCEPTED, DENIED, Cmd
from agents.core.nav import DISARMED_BY_COMMAND, Nav, Until
from utsim.scenario.model import Station

log = logging.getLogger(__name__)

STATION_RADIUS_M = 2.0
"""A UAV recharges or refuels at a station only if it landed within this horizontal distance."""


class Power:
    """The power switch and the energy store of N UAVs, and the scenario's stations."""

    def __init__(self, nav: Nav, battery: Battery, stations: Sequence[Station] = ()) -> None:
        self.nav = nav
        self.battery = battery
        self.stations = tuple(stations)

    def switch(self, row: int, cmd: Cmd) -> int:
        """USER_1: power on (param1 1: armed again and holding if it is in the air) or off (0: disarmed)."""
        nav = self.nav
        if cmd.p1 == 1.0:
            nav.powered[row] = True
            if nav.airborne[row] and not nav.collided[row]:
                nav.armed[row] = True
                nav.hold(row)
            return ACCEPTED
        if cmd.p1 == 0.0:
            nav.powered[row] = False
            nav.disarm(row, DISARMED_BY_COMMAND)
            return ACCEPTED
        return DENIED

    def recharge(self, row: int, cmd: Cmd) -> int:
        """USER_2: charge to full at the station here, for as long as that takes."""
        station = self.station_here(row)
        if station is None:
            return DENIED
        nav = self.nav
        missing = 1.0 - float(self.battery.charge[row])
        seconds = missing * station.charge_time_s
        if seconds <= 0.0:
            self.battery.charge[row] = 1.0
            return ACCEPTED
        nav.charge_rate_per_s[row] = 1.0 / station.charge_time_s
        nav.until[row] = Until.TIME
        nav.wait_until_ns[row] = nav.now_ns + int(round(seconds * 1e9))
        log.info("uav %d: recharging at %s for %.1f s", int(nav.fleet.ids[row]), station.name, seconds)
        return ACCEPTED

    def refuel(self, row: int, cmd: Cmd) -> int:
        """USER_3: full at once at the station here (no separate fuel model: the energy store is full again)."""
        if self.station_here(row) is None:
            return DENIED
        self.battery.charge[row] = 1.0
        self.nav.failsafe[row] = False
        return ACCEPTED

    def charged(self, row: int) -> None:
        """A recharge's time is up: it lasted exactly the time to full."""
        if self.nav.charge_rate_per_s[row] > 0:
            self.battery.charge[row] = 1.0
            self.nav.charge_rate_per_s[row] = 0.0

    def station_here(self, row: int) -> Station | None:
        nav = self.nav
        if nav.airborne[row]:
            return None
        for station in self.stations:
            if np.hypot(*(nav.position[row, :2] - np.asarray(station.position[:2]))) <= STATION_RADIUS_M:
                return station
        return None
