"""Uploaded missions and their execution, through the same command handler as everything else.

Each UAV holds one mission (a list of MISSION_ITEM_INT records). Flying it issues,
item by item, the MAV_CMD commands of the item to :class:`agents.core.commands.CommandHandler`:

====================  ===================================================================
NAV_TAKEOFF           NAV_TAKEOFF to the item's altitude
NAV_WAYPOINT          DO_REPOSITION to the item, then NAV_LOITER_TIME param1 s (hold time)
NAV_LOITER_TIME       DO_REPOSITION to the item (if it has a position), then NAV_LOITER_TIME
NAV_LAND              NAV_LAND at the item (or here)
NAV_RETURN_TO_LAUNCH  NAV_RETURN_TO_LAUNCH
DO_CHANGE_SPEED       DO_CHANGE_SPEED (instant)
====================  ===================================================================

MAV_CMD_USER_1/2/3 (UTSim's power switch, recharge and refuel) are issued as they are.
Any other item is skipped (logged). Each item, when done, is reported once through
`reached` (the MAVLink side turns it into MISSION_ITEM_REACHED); after the last
item the UAV holds where it is (PX4 loiters).

A vehicle a ground station may fly shows its scenario plan as its mission
(:meth:`Missions.show_plan`): the plan's legs are the items, and the plan moves the
current item as it flies them (:meth:`Missions.follow`), so a ground station sees
the mission being flown in Mission mode, as PX4 shows one. An upload replaces it.
"""

from __future__ import annotations

import logging

from pymavlink.dialects.v20 import common as mav

from agents.core.cmd import ACCEPTED, CMD_POWER, CMD_RECHARGE, CMD_REFUEL, DENIED, Cmd, MissionItem
from agents.core.commands import CommandHandler
from agents.core.nav import HOLD_MODE, MISSION_MODE, Driver, Phase, Until

log = logging.getLogger(__name__)


FLOWN = (mav.MAV_CMD_NAV_TAKEOFF, mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_TIME, mav.MAV_CMD_NAV_LAND,
         mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, mav.MAV_CMD_DO_CHANGE_SPEED, CMD_POWER, CMD_RECHARGE, CMD_REFUEL)


class Missions:
    """The missions of N UAVs and where each is in its own."""

    def __init__(self, handler: CommandHandler) -> None:
        n = handler.nav.size
        self.handler = handler
        self.nav = handler.nav
        self.items: list[list[MissionItem]] = [[] for _ in range(n)]
        self.current = [0] * n
        self.stage = [0] * n
        """Per row, which command of the current item runs (0 first, 1 the hold after a waypoint)."""
        self.reached: list[tuple[int, int]] = []
        """(row, seq) of items completed since the caller last emptied this list."""
        self.changed: list[int] = []
        """Rows whose current item changed since the caller last emptied this list."""
        self.plan_shown = [False] * n
        """Per row, whether its mission is its scenario plan, shown while the plan flies it."""
        handler.missions = self

    def upload(self, row: int, items: list[MissionItem]) -> None:
        """A ground station's mission replaces row's; one being flown (or the plan shown) stops, and the UAV
        holds once its running leg ends."""
        nav = self.nav
        flying = self.flying(row)
        self.items[row] = list(items)
        self.plan_shown[row] = False
        self._set(row, 0)
        if flying:
            nav.driver[row] = Driver.OPERATOR
            nav.flight_mode[row] = HOLD_MODE

    def show_plan(self, row: int, items: list[MissionItem]) -> None:
        """Show row's scenario plan as its mission, in Mission mode, before the plan starts."""
        if not items:
            return
        self.items[row] = list(items)
        self.plan_shown[row] = True
        self.nav.flight_mode[row] = MISSION_MODE
        self._set(row, 0)

    def follow(self, row: int, seq: int) -> None:
        """The plan starts the leg shown as item `seq` (the items before it are reached); past the last item the
        mission is complete and the UAV holds in Hold mode, as PX4 after a mission."""
        if not self.plan_shown[row] or seq == self.current[row]:
            return
        for done in range(self.current[row], min(seq, len(self.items[row]))):
            self.reached.append((row, done))
        self._set(row, seq)
        if seq >= len(self.items[row]):
            self.plan_shown[row] = False
            if self.nav.flight_mode[row] == MISSION_MODE:
                self.nav.flight_mode[row] = HOLD_MODE

    def abandon_plan(self, row: int) -> None:
        """The plan shown is given up before its end: its items stay the mission, paused where it was (nothing is
        reported reached), and a leg it was flying in Mission mode shows as Hold."""
        if not self.plan_shown[row]:
            return
        self.plan_shown[row] = False
        self.changed.append(row)
        if self.nav.flight_mode[row] == MISSION_MODE:
            self.nav.flight_mode[row] = HOLD_MODE

    def flying(self, row: int) -> bool:
        """Whether row flies its mission now: an uploaded one, or the plan it shows."""
        driver = self.nav.driver[row]
        return bool(driver == Driver.MISSION or (driver == Driver.PLAN and self.plan_shown[row]))

    def start(self, row: int, first: int | None = None) -> int:
        nav = self.nav
        if not self.items[row] or not nav.armed[row]:
            return DENIED
        if first is not None:
            if not 0 <= first < len(self.items[row]):
                return DENIED
            self._set(row, first)
        if self.current[row] >= len(self.items[row]):
            self._set(row, 0)
        nav.driver[row] = Driver.MISSION
        nav.flight_mode[row] = MISSION_MODE
        self.plan_shown[row] = False  # the plan's items, if they are the mission, are flown as uploaded ones
        self.stage[row] = 0
        self._run(row)
        return ACCEPTED

    def finished(self, row: int) -> bool:
        """Whether row has flown every item of its mission (and has one)."""
        return bool(self.items[row]) and self.current[row] >= len(self.items[row])

    def has_mission(self, row: int, first: int | None = None) -> bool:
        """Whether row has a mission to fly (from item `first`, if given)."""
        items = self.items[row]
        return bool(items) and (first is None or 0 <= first < len(items))

    def set_current(self, row: int, seq: int) -> int:
        if not 0 <= seq < len(self.items[row]):
            return DENIED
        if self.plan_shown[row] and self.nav.driver[row] == Driver.PLAN:
            if self.nav.armed[row]:
                return self.start(row, seq)  # a jump in the plan shown: the rest is flown as a mission from there
            # disarmed: the plan stops here, its items the mission to fly from `seq` once armed (Mission mode)
            self.plan_shown[row] = False
            self.nav.driver[row] = Driver.OPERATOR
        self._set(row, seq)
        if self.nav.driver[row] == Driver.MISSION:
            self._run(row)
        return ACCEPTED

    def advance(self, row: int) -> None:
        """Row's running command ended while it flies its mission."""
        item = self.items[row][self.current[row]]
        if self.stage[row] == 0 and item.command in (mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_TIME) \
                and item.p1 > 0:
            self.stage[row] = 1
            self.handler.handle(row, Cmd(mav.MAV_CMD_NAV_LOITER_TIME, item.p1), Driver.MISSION)
            return
        self._next(row)

    def _next(self, row: int) -> None:
        self.reached.append((row, self.current[row]))
        self._set(row, self.current[row] + 1)
        self._run(row)

    def _set(self, row: int, seq: int) -> None:
        self.current[row] = seq
        self.stage[row] = 0
        self.changed.append(row)

    def _run(self, row: int) -> None:
        """Issue the current item's command; instant ones and refused ones move straight on."""
        nav = self.nav
        while nav.driver[row] == Driver.MISSION:
            if self.current[row] >= len(self.items[row]):
                log.info("uav %d: mission complete", nav.fleet.ids[row])
                nav.driver[row] = Driver.OPERATOR
                nav.flight_mode[row] = HOLD_MODE
                return
            item = self.items[row][self.current[row]]
            cmd = self._command(item)
            if cmd is None:
                log.warning("uav %d: mission item %d: command %d not flown, skipped", nav.fleet.ids[row], item.seq,
                            item.command)
                self._set_reached_and_next(row)
                continue
            result = self.handler.handle(row, cmd, Driver.MISSION)
            if result == ACCEPTED and (nav.until[row] != Until.NOTHING or nav.phase[row] != Phase.NONE):
                return
            if result != ACCEPTED:
                log.warning("uav %d: mission item %d refused (MAV_RESULT %d), skipped", nav.fleet.ids[row],
                            item.seq, result)
            if item.command in (mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_TIME) and item.p1 > 0 \
                    and result == ACCEPTED:
                self.advance(row)
                return
            self._set_reached_and_next(row)

    def _set_reached_and_next(self, row: int) -> None:
        self.reached.append((row, self.current[row]))
        self._set(row, self.current[row] + 1)

    @staticmethod
    def _command(item: MissionItem) -> Cmd | None:
        c = item.command
        if c == mav.MAV_CMD_NAV_TAKEOFF:
            return Cmd(c, z=item.z, frame=item.frame)
        if c in (mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_TIME):
            return Cmd(mav.MAV_CMD_DO_REPOSITION, -1.0, x=item.x, y=item.y, z=item.z, frame=item.frame)
        if c == mav.MAV_CMD_NAV_LAND:
            return Cmd(c, x=item.x, y=item.y, frame=item.frame)
        if c == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return Cmd(c)
        if c == mav.MAV_CMD_DO_CHANGE_SPEED:
            return Cmd(c, item.p1, item.p2, item.p3)
        if c in (CMD_POWER, CMD_RECHARGE, CMD_REFUEL):
            return Cmd(c, item.p1)
        return None
