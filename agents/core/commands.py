"""The one command handler: MAV_CMD commands in, navigation state changed, a MAV_RESULT out.

Everything that steers a UAV comes through :meth:`CommandHandler.handle`: the
scenario's command lists (``agents.core.plan`` turns each UTSim action into the MAV_CMD
commands a ground station would send), uploaded missions (``agents.core.mission``) and
COMMAND_LONG / COMMAND_INT / SET_MODE / SET_POSITION_TARGET_* from ground-control
software (``agents.mavlink``). Per-UAV Python runs only when a command arrives or a
lasting command ends (:meth:`CommandHandler.finish`).

The handler itself arms and disarms and chooses flight modes; it hands the rest to one
part per concern: the moving commands (``agents.core.moves``), positions in the world frame
(``agents.core.frames``), offboard setpoints (``agents.core.setpoints``) and UTSim's power
switch and stations (``agents.core.power``). What a command is, and the MAV_RESULT names,
are in ``agents.core.cmd``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import Protocol

from pymavlink.dialects.v20 import common as mav

from agents.core.battery import Battery
from agents.core.cmd import (
    ACCEPTED,
    CMD_POWER,
    CMD_RECHARGE,
    CMD_REFUEL,
    DENIED,
    FORCE_DISARM_MAGIC,
    TEMPORARILY_REJECTED,
    UNSUPPORTED,
    Cmd,
    MissionItem,
    finite,
)
from agents.core.frames import Frames
from agents.core.moves import Moves
from agents.core.nav import (
    DISARMED_BY_COMMAND,
    DISARMED_BY_LANDING,
    HOLD_MODE,
    KNOWN_MODES,
    LAND_MODE,
    MISSION_MODE,
    OFFBOARD_MODE,
    POSCTL_MODE,
    RTL_MODE,
    TAKEOFF_MODE,
    Driver,
    Mode,
    Nav,
    Phase,
    Until,
)
from agents.core.params import Params
from agents.core.power import Power
from agents.core.setpoints import Setpoints
from utsim.geo import GeoOrigin
from utsim.scenario.model import Station

log = logging.getLogger(__name__)

NAV_COMMANDS = (mav.MAV_CMD_NAV_TAKEOFF, mav.MAV_CMD_NAV_LAND, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                mav.MAV_CMD_DO_REPOSITION, mav.MAV_CMD_DO_SET_MODE, mav.MAV_CMD_NAV_LOITER_TIME,
                mav.MAV_CMD_MISSION_START, mav.MAV_CMD_DO_ORBIT)
"""The commands that take a UAV over for their sender (the row's driver)."""


class MissionControl(Protocol):
    """What the handler needs of the mission executor (agents.core.mission.Missions)."""

    def start(self, row: int, first: int | None = None) -> int: ...
    def set_current(self, row: int, seq: int) -> int: ...
    def has_mission(self, row: int, first: int | None = None) -> bool: ...
    def show_plan(self, row: int, items: list[MissionItem]) -> None: ...
    def follow(self, row: int, seq: int) -> None: ...
    def abandon_plan(self, row: int) -> None: ...
    plan_shown: list[bool]
    items: list[list[MissionItem]]


class CommandHandler:
    """Applies commands to the navigation state of N UAVs."""

    def __init__(self, nav: Nav, params: Params, battery: Battery, origin: GeoOrigin,
                 stations: Sequence[Station] = ()) -> None:
        self.nav = nav
        self.params = params
        self.origin = origin
        self.frames = Frames(nav, params, origin)
        self.setpoints = Setpoints(nav, params)
        self.power = Power(nav, battery, stations)
        self.moves = Moves(nav, params, self.frames, self._show)
        self.missions: MissionControl | None = None
        self.arming_check: Callable[[int], str | None] = lambda row: None
        """Why row may not arm now (a geofence breach: PX4's health report), None if it may."""
        self.notify: Callable[[int, int, str], None] = lambda row, severity, text: None
        """A STATUSTEXT for the row's ground stations (row, MAV_SEVERITY, text)."""
        self.driver = Driver.OPERATOR
        """Who sent the command being handled."""
        self.journal: list[tuple[int, int, int, int, str]] = []
        """(row, MAV_CMD, MAV_RESULT, driver, note) of every command handled since the host last drained it."""
        self.counts: dict[int, int] = {}
        """Commands handled, by MAV_RESULT."""
        self._methods = self._table()

    # -- entry points ------------------------------------------------------------------------

    def handle(self, row: int, cmd: Cmd, driver: Driver = Driver.OPERATOR, note: str = "") -> int:
        """Apply `cmd` to UAV `row`; returns the MAV_RESULT. `driver` says who sent it, `note` what for."""
        method = self._methods.get(cmd.command)
        self.driver = driver
        if method is None:
            result = UNSUPPORTED
        else:
            try:
                result = method(row, cmd)
            except (ValueError, OverflowError) as exc:
                log.warning("uav %d: command %d with bad parameters: %s", self.uid(row), cmd.command, exc)
                result = DENIED
        nav = self.nav
        if result == ACCEPTED and cmd.command in NAV_COMMANDS and driver != Driver.MISSION:
            started = int(nav.driver[row]) == Driver.MISSION and nav.flight_mode[row] == MISSION_MODE and \
                cmd.command in (mav.MAV_CMD_MISSION_START, mav.MAV_CMD_DO_SET_MODE)
            if not started:
                nav.driver[row] = driver
        self.counts[result] = self.counts.get(result, 0) + 1
        self.journal.append((row, cmd.command, result, int(driver), note))
        if result != ACCEPTED:
            log.info("uav %d: command %d -> result %d", self.uid(row), cmd.command, result)
        return result

    def set_mode(self, row: int, custom_mode: int, driver: Driver = Driver.OPERATOR, note: str = "") -> int:
        """SET_MODE / DO_SET_MODE to a PX4 custom mode."""
        return self.handle(row, Cmd(mav.MAV_CMD_DO_SET_MODE, float(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                                    float((custom_mode >> 16) & 0xFF), float((custom_mode >> 24) & 0xFF)), driver,
                           note)

    def finish(self, row: int) -> bool:
        """Row's lasting command ended; go on with its next leg. True when nothing more is to do."""
        nav = self.nav
        mode = Mode(nav.mode[row])
        nav.until[row] = Until.NOTHING
        self.power.charged(row)
        if self.moves.leg_done(row):
            return False
        nav.phase[row] = Phase.NONE
        if mode in (Mode.MOVE, Mode.TAKEOFF):
            nav.mode[row] = Mode.HOLD
            if nav.flight_mode[row] == TAKEOFF_MODE:
                nav.flight_mode[row] = HOLD_MODE
        elif mode == Mode.LAND:
            nav.mode[row] = Mode.IDLE
            if not nav.attended[row]:  # (a vehicle a ground station flies disarms after COM_DISARM_LAND)
                nav.armed[row] = False
                nav.disarmed_by[row] = DISARMED_BY_LANDING
                log.info("uav %d: landed and disarmed", self.uid(row))
        return True

    def land(self, row: int) -> int:
        """Land where the UAV is (a failsafe's land, for the driver the row has now)."""
        self.driver = Driver(int(self.nav.driver[row]))
        return self.moves.land(row, Cmd(mav.MAV_CMD_NAV_LAND))

    def return_to_launch(self, row: int) -> int:
        """Return to home (a failsafe's return, for the driver the row has now)."""
        self.driver = Driver(int(self.nav.driver[row]))
        return self.moves.return_home(row)

    def uid(self, row: int) -> int:
        return int(self.nav.fleet.ids[row])

    # -- commands ----------------------------------------------------------------------------

    def _table(self) -> dict[int, Callable[[int, Cmd], int]]:
        moves, power = self.moves, self.power
        return {
            mav.MAV_CMD_COMPONENT_ARM_DISARM: self._arm,
            mav.MAV_CMD_NAV_TAKEOFF: moves.takeoff,
            mav.MAV_CMD_NAV_LAND: moves.land,
            mav.MAV_CMD_NAV_RETURN_TO_LAUNCH: moves.rtl,
            mav.MAV_CMD_DO_SET_MODE: self._do_set_mode,
            mav.MAV_CMD_DO_REPOSITION: moves.reposition,
            mav.MAV_CMD_DO_ORBIT: moves.orbit,
            mav.MAV_CMD_DO_CHANGE_SPEED: moves.change_speed,
            mav.MAV_CMD_NAV_LOITER_TIME: moves.loiter_time,
            mav.MAV_CMD_DO_SET_HOME: moves.set_home,
            mav.MAV_CMD_MISSION_START: self._mission_start,
            mav.MAV_CMD_DO_SET_MISSION_CURRENT: self._mission_current,
            CMD_POWER: power.switch,
            CMD_RECHARGE: power.recharge,
            CMD_REFUEL: power.refuel,
        }

    def _arm(self, row: int, cmd: Cmd) -> int:
        nav = self.nav
        if cmd.p1 == 1.0:
            if not nav.powered[row] or nav.collided[row]:
                return DENIED
            if not nav.armed[row] and not nav.airborne[row] and self.driver == Driver.OPERATOR \
                    and not self._can_arm_in(row, int(nav.flight_mode[row])):
                return DENIED  # (the plan's own arming before its next leg flies that leg's mode)
            if not nav.armed[row]:
                refused = self.arming_check(row)
                if refused is not None:  # as PX4's commander: a failed arming check, reported at once
                    self.notify(row, mav.MAV_SEVERITY_CRITICAL, refused)
                    return TEMPORARILY_REJECTED
                nav.armed[row] = True
                nav.failsafe[row] = False
                if nav.airborne[row]:
                    nav.hold(row)
                else:
                    nav.home[row] = nav.position[row]
                    self._start_selected(row)
                log.info("uav %d: armed", self.uid(row))
            return ACCEPTED
        if cmd.p1 == 0.0:
            if nav.airborne[row] and cmd.p2 != FORCE_DISARM_MAGIC:
                return DENIED
            nav.disarm(row, DISARMED_BY_COMMAND)
            return ACCEPTED
        return DENIED

    def _can_arm_in(self, row: int, mode: int) -> bool:
        """As PX4's arming checks: never in Return or Land (modes that prevent arming), and in OFFBOARD only
        with the ground station's setpoint stream already going (the mode could not run otherwise)."""
        if mode in (RTL_MODE, LAND_MODE):
            return False
        return mode != OFFBOARD_MODE or not self.setpoints.stale(row)

    def _start_selected(self, row: int) -> None:
        """Armed on the ground: fly the mode chosen while disarmed (Takeoff, or Mission, as PX4 does)."""
        nav = self.nav
        mode = nav.flight_mode[row]
        if self.driver == Driver.PLAN:
            return  # the plan arms for its next leg, which it flies itself
        if mode == TAKEOFF_MODE:
            if self.moves.chosen_takeoff(row) != ACCEPTED:
                nav.flight_mode[row] = HOLD_MODE
        elif mode == MISSION_MODE and self.missions is not None and nav.driver[row] != Driver.MISSION:
            if self.missions.start(row) != ACCEPTED:
                nav.flight_mode[row] = HOLD_MODE

    def _do_set_mode(self, row: int, cmd: Cmd) -> int:
        if not finite(cmd.p1) or not int(cmd.p1) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return UNSUPPORTED
        main = int(cmd.p2) if finite(cmd.p2) else 0
        sub = int(cmd.p3) if finite(cmd.p3) else 0
        custom = (main << 16) | (sub << 24)
        if custom == (4 << 16):  # AUTO without sub mode: PX4 takes it as hold
            custom = HOLD_MODE
        if custom not in KNOWN_MODES:
            return UNSUPPORTED
        nav = self.nav
        if custom == TAKEOFF_MODE:
            return self.moves.takeoff(row, Cmd(mav.MAV_CMD_NAV_TAKEOFF))
        if custom == LAND_MODE:
            return self.moves.land(row, Cmd(mav.MAV_CMD_NAV_LAND))
        if custom == RTL_MODE:
            return self.moves.rtl(row, Cmd(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH))
        if custom == MISSION_MODE:
            return self._mission_start(row, Cmd(mav.MAV_CMD_DO_SET_MODE))
        if not nav.powered[row]:
            return DENIED
        if custom == OFFBOARD_MODE and nav.armed[row] and self.setpoints.stale(row):
            # As PX4: armed, OFFBOARD needs a setpoint stream already going (disarmed, any mode may be chosen).
            return TEMPORARILY_REJECTED
        nav.flight_mode[row] = custom
        nav.phase[row] = Phase.NONE
        if custom in (HOLD_MODE, POSCTL_MODE):
            if nav.armed[row] and nav.airborne[row]:
                nav.hold(row)
        elif custom == OFFBOARD_MODE and nav.armed[row]:
            self.setpoints.fly_last(row)
        return ACCEPTED

    def _mission_start(self, row: int, cmd: Cmd) -> int:
        if self.missions is None:
            return UNSUPPORTED
        first = int(cmd.p1) if finite(cmd.p1) and cmd.p1 >= 0 else None
        nav = self.nav
        if not nav.armed[row] and not nav.airborne[row]:
            if not self.missions.has_mission(row, first):
                return DENIED
            if cmd.command == mav.MAV_CMD_DO_SET_MODE:
                # As PX4: Mission mode may be chosen disarmed and is flown once armed (QGroundControl's
                # Start Mission sets the mode, then arms).
                nav.flight_mode[row] = MISSION_MODE
                return ACCEPTED
            # MISSION_START arms and starts (from `first`, if given), as PX4's commander does
            if first is not None and self.missions.set_current(row, first) != ACCEPTED:
                return DENIED
            before, nav.flight_mode[row] = nav.flight_mode[row], MISSION_MODE
            result = self._arm(row, Cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0))
            if result != ACCEPTED:
                nav.flight_mode[row] = before
            return result
        return self.missions.start(row, first)

    def _mission_current(self, row: int, cmd: Cmd) -> int:
        if self.missions is None or not finite(cmd.p1):
            return UNSUPPORTED if self.missions is None else DENIED
        return self.missions.set_current(row, int(cmd.p1))

    # -- flight modes shown ------------------------------------------------------------------

    def _show(self, row: int, custom_mode: int) -> None:
        """Report `custom_mode`, unless the command is part of a mission (which reports MISSION)."""
        if not self._in_mission(row):
            self.nav.flight_mode[row] = custom_mode

    def _in_mission(self, row: int) -> bool:
        """Whether the command being handled flies a mission leg: an uploaded mission's, or the plan's where the
        vehicle shows its plan as its mission."""
        return self.driver == Driver.MISSION or (self.driver == Driver.PLAN and self.missions is not None
                                                 and self.missions.plan_shown[row])
