"""The flight plan: each UAV runs its UTSim command list, as a ground station would.

Every action becomes the MAV_CMD commands a ground station would send for it, and
they go through the same :class:`agents.core.commands.CommandHandler` the MAVLink
endpoints use. The plan only sequences: when a UAV's lasting command ends (checked
for every UAV at once by ``Nav.ended``) it issues that UAV's next commands.

=============  =====================================================================
setSpeed V     DO_CHANGE_SPEED (instant)
move           (ARM if disarmed) DO_REPOSITION to the point; ends on arrival
takeoff ALT    (ARM if disarmed) NAV_TAKEOFF to ALT metres above the ground; ends on arrival
land           NAV_LAND here; ends when the world reports the UAV on the ground
wait S         NAV_LOITER_TIME S seconds: keeps doing what it does (hold, or fly on a heading)
powerOn/Off    MAV_CMD_USER_1 1/0 (UTSim's power switch; instant)
gotoStation N  DO_REPOSITION above the station, then NAV_LAND on it
setAltitude A  DO_REPOSITION keeping the current leg's horizontal target, at A metres
setHeading D   a velocity setpoint along compass heading D at cruise speed, then OFFBOARD mode
recharge       MAV_CMD_USER_2: at a station, battery back to full over its charge time
refuel         MAV_CMD_USER_3: at a station, full at once
=============  =====================================================================

A command the autopilot refuses is logged and skipped; the plan goes on.

A vehicle a ground station may fly shows its plan as a PX4 mission
(:meth:`Plan.show_as_mission`): each of those commands is one mission item (takeoff
NAV_TAKEOFF, move and setAltitude NAV_WAYPOINT, land NAV_LAND, wait NAV_LOITER_TIME,
gotoStation a NAV_WAYPOINT and a NAV_LAND, setSpeed DO_CHANGE_SPEED, the rest their
MAV_CMD_USER_*), placed where the plan will be when it issues them; the listing ends
at a setHeading, after which where the UAV flies is not known beforehand.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence

import numpy as np
from pymavlink.dialects.v20 import common as mav

from agents.core.cmd import ACCEPTED, CMD_POWER, CMD_RECHARGE, CMD_REFUEL, WORLD_FRAME, Cmd, MissionItem
from agents.core.commands import CommandHandler
from agents.core.nav import (
    ARRIVE_DISTANCE_M,
    ARRIVE_SPEED_MPS,
    OFFBOARD_MODE,
    POSITION_MODES,
    Driver,
    Mode,
    Phase,
    Until,
)
from agents.errors import AgentError
from utsim import geo
from utsim.scenario import (
    Action,
    GotoStation,
    Land,
    Move,
    PowerOff,
    PowerOn,
    Recharge,
    Refuel,
    SetAltitude,
    SetHeading,
    SetSpeed,
    TakeOff,
    Wait,
)

__all__ = ["ARRIVE_DISTANCE_M", "ARRIVE_SPEED_MPS", "DEFAULT_CRUISE_MPS", "POSITION_MODES", "Mode", "Plan", "Until"]

log = logging.getLogger(__name__)

DEFAULT_CRUISE_MPS = 5.0
"""Cruise speed until a setSpeed, m/s (PX4's MPC_XY_CRUISE default)."""
SETPOINT_VELOCITY = -1
"""Not a MAV_CMD: an offboard velocity setpoint (x, y, z: east, north, up m/s), as SET_POSITION_TARGET_* gives."""
STATION_CLEARANCE_M = 2.0
"""gotoStation flies at least this high above the station's landing surface."""
ITEM_COMMANDS = (mav.MAV_CMD_DO_REPOSITION, mav.MAV_CMD_NAV_TAKEOFF, mav.MAV_CMD_NAV_LAND, mav.MAV_CMD_NAV_LOITER_TIME,
                 mav.MAV_CMD_DO_CHANGE_SPEED, CMD_POWER, CMD_RECHARGE, CMD_REFUEL)
"""The plan's commands that are one mission item each where the plan is shown as a mission."""
ARMING = (Move, TakeOff, GotoStation, SetAltitude, SetHeading)
"""The actions that arm a disarmed UAV to fly."""


class Plan:
    """Command sequencing for N UAVs (rows in the order of the handler's fleet)."""

    def __init__(self, handler: CommandHandler, actions: Sequence[Sequence[Action]]) -> None:
        n = handler.nav.size
        if len(actions) != n:
            raise AgentError(f"plan for {n} UAVs given {len(actions)} command lists")
        self.handler = handler
        self.nav = handler.nav
        self.actions: tuple[tuple[Action, ...], ...] = tuple(tuple(a) for a in actions)
        self.length = np.array([len(a) for a in self.actions], dtype=np.int64)
        self.next_index = np.zeros(n, dtype=np.int64)
        """(N,) index of the next action to start."""
        self.pending: list[list[Cmd]] = [[] for _ in range(n)]
        """Per row, commands of a multi-command action still to issue."""
        self.has_pending = np.zeros(n, dtype=bool)
        """(N,) whether `pending` of the row is not empty (kept in step with it)."""
        self.skipped = 0
        """Actions or commands refused by the autopilot (logged and skipped)."""
        self.first_item: dict[int, list[int]] = {}
        """Per row that shows its plan as a mission: the item of each action's first leg."""
        self.next_item = np.zeros(n, dtype=np.int64)
        """(N,) where the plan is shown: the item of the next leg the running action issues."""
        self.gate: Callable[[int], bool] | None = None
        """Whether a row on the ground may arm for its next action (False: the plan waits there, and `advance` is
        called again when it may); None: always (agents.planning.authorisation's flight authorisation sets it)."""

    @property
    def size(self) -> int:
        return int(self.length.size)

    @property
    def done(self) -> np.ndarray:
        """(N,) bool: command list exhausted (and nothing running), or collided."""
        nav = self.nav
        idle = (nav.until == Until.NOTHING) & (nav.phase == Phase.NONE)
        finished = (nav.driver == Driver.PLAN) & idle & (self.next_index >= self.length) & ~self.has_pending
        done: np.ndarray = nav.collided | finished
        return done

    def advance(self, row: int) -> None:
        """Issue row's next commands until one lasts or the list is done."""
        nav = self.nav
        while int(nav.driver[row]) == Driver.PLAN and not nav.collided[row]:  # ints: numpy against IntEnum is slow
            if self.pending[row]:
                cmd = self.pending[row].pop(0)
                lasting = self._issue(row, cmd, None)
                self.has_pending[row] = bool(self.pending[row])
                if lasting:
                    return
                continue
            actions = self.actions[row]
            if self.next_index[row] >= len(actions):
                log.info("uav %d: plan done", nav.fleet.ids[row])
                self._shown_past(row)
                return
            action = actions[self.next_index[row]]
            if self.gate is not None and not nav.armed[row] and isinstance(action, ARMING) and not self.gate(row):
                return
            firsts = self.first_item.get(row)
            if firsts is not None:
                self.next_item[row] = firsts[self.next_index[row]]
                if isinstance(action, SetHeading):
                    self._shown_past(row)
            self.next_index[row] += 1
            log.debug("uav %d: %s (%s)", nav.fleet.ids[row], action.text, action.source)
            commands = self._commands(row, action)
            if commands is None:
                continue
            self.pending[row] = commands[1:]
            lasting = self._issue(row, commands[0], action)
            self.has_pending[row] = bool(self.pending[row])
            if lasting:
                return

    def give_up(self, row: int) -> None:
        """Row's plan ends here, what is left of it not flown (a flight not authorised)."""
        self._shown_past(row)
        self.next_index[row] = self.length[row]
        self.pending[row] = []
        self.has_pending[row] = False

    def request(self, row: int, action: Action, note: str) -> bool:
        """Do what a request asks, now; False if the autopilot refused it.

        setSpeed and setAltitude change the running leg (the plan, or mission, goes on from
        it); gotoStation ends the plan there (the UAV lands on the station); setHeading hands
        the UAV to its operator, flying the heading until told otherwise.
        """
        nav, handler = self.nav, self.handler
        driver = Driver(nav.driver[row])
        match action:
            case SetSpeed(speed_mps=speed):
                cmd = Cmd(mav.MAV_CMD_DO_CHANGE_SPEED, 1.0, speed, -1.0)
                return handler.handle(row, cmd, driver, note) == ACCEPTED
            case SetAltitude(altitude_m=altitude):
                cmd = Cmd(mav.MAV_CMD_DO_REPOSITION, -1.0, z=handler.frames.amsl(altitude))
                return handler.handle(row, cmd, driver, note) == ACCEPTED
            case GotoStation():
                commands = self._commands(row, action) or []  # (ARM,) DO_REPOSITION above it, NAV_LAND
                if not commands:
                    return False
                if handler.handle(row, commands[0], Driver.PLAN, note) != ACCEPTED:
                    return False
                self._abandon_shown(row)  # the rest of the plan, as shown, is not flown
                self.next_index[row] = self.length[row]  # the rest of the plan is given up
                self.pending[row] = list(commands[1:])
                self.has_pending[row] = bool(self.pending[row])
                return True
            case SetHeading():
                commands = self._commands(row, action) or []  # (ARM,) the velocity setpoint, then OFFBOARD
                if not commands:
                    return False
                for cmd in commands:
                    if cmd.command == SETPOINT_VELOCITY:
                        if not handler.setpoints.set_velocity(row, np.array([cmd.x, cmd.y, cmd.z]), planned=True):
                            return False
                    elif handler.handle(row, cmd, Driver.OPERATOR, note) != ACCEPTED:
                        return False
                self._abandon_shown(row)
                nav.driver[row] = Driver.OPERATOR
                return True
        return False

    def _issue(self, row: int, cmd: Cmd, action: Action | None) -> bool:
        """Send one command; True if it lasts (the row then waits for its end)."""
        nav = self.nav
        if cmd.command == SETPOINT_VELOCITY:  # setHeading, before the switch to OFFBOARD (which needs it)
            self.handler.setpoints.set_velocity(row, np.array([cmd.x, cmd.y, cmd.z]), planned=True)
            return False
        if cmd.command in ITEM_COMMANDS and row in self.first_item:
            self._follow(row, int(self.next_item[row]))
            self.next_item[row] += 1
        result = self.handler.handle(row, cmd, Driver.PLAN, action.text if action else "")
        if result != ACCEPTED:
            self.skipped += 1
            what = f"{action.text!r} ({action.source})" if action else f"command {cmd.command}"
            log.warning("uav %d: %s refused by the autopilot (MAV_RESULT %d): skipped", nav.fleet.ids[row], what,
                        result)
            if action is not None or cmd.command != mav.MAV_CMD_COMPONENT_ARM_DISARM:
                return False
            self.pending[row] = []  # arming failed: the flight it was for is skipped too
            return False
        return int(nav.until[row]) != Until.NOTHING or int(nav.phase[row]) != Phase.NONE

    def _commands(self, row: int, action: Action) -> list[Cmd] | None:
        """The MAV_CMD commands of one action, None (logged) if the agents cannot run it."""
        nav, handler = self.nav, self.handler
        uav = int(nav.fleet.ids[row])
        arm = [] if nav.armed[row] else [Cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)]
        match action:
            case SetSpeed(speed_mps=speed):
                return [Cmd(mav.MAV_CMD_DO_CHANGE_SPEED, 1.0, speed, -1.0)]
            case PowerOn():
                return [Cmd(CMD_POWER, 1.0)]
            case PowerOff():
                return [Cmd(CMD_POWER, 0.0)]
            case Move(target=target):
                return arm + [self._reposition(row, np.asarray(target, dtype=float), action)]
            case TakeOff(altitude_m=altitude):
                top = float(nav.fleet.max_elevation_m[row])
                return arm + [Cmd(mav.MAV_CMD_NAV_TAKEOFF, z=handler.frames.amsl(min(max(altitude, 0.0), top)))]
            case Land():
                return [Cmd(mav.MAV_CMD_NAV_LAND)]
            case Wait(seconds=seconds):
                return [Cmd(mav.MAV_CMD_NAV_LOITER_TIME, seconds)]
            case GotoStation(station=name):
                station = next((s for s in handler.power.stations if s.name == name), None)
                if not station:
                    log.warning("uav %d: %s: no station %r here: skipped (%s)", uav, action.text, name, action.source)
                    return None
                sx, sy, sz = station.position
                z = max(float(nav.position[row, 2]), sz + STATION_CLEARANCE_M)
                return arm + [self._reposition(row, np.array([sx, sy, z]), action),
                              Cmd(mav.MAV_CMD_NAV_LAND, x=sx, y=sy, frame=WORLD_FRAME)]
            case SetAltitude(altitude_m=altitude):
                return arm + [Cmd(mav.MAV_CMD_DO_REPOSITION, -1.0, z=handler.frames.amsl(self._capped(row, altitude,
                                                                                               action)))]
            case SetHeading(heading_deg=heading):
                rad = np.radians(heading)
                speed = float(nav.cruise_mps[row])
                v = (speed * np.sin(rad), speed * np.cos(rad), 0.0)
                offboard = Cmd(mav.MAV_CMD_DO_SET_MODE, float(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                               float((OFFBOARD_MODE >> 16) & 0xFF), 0.0)
                return arm + [Cmd(SETPOINT_VELOCITY, x=v[0], y=v[1], z=v[2]), offboard]
            case Recharge():
                return [Cmd(CMD_RECHARGE)]
            case Refuel():
                return [Cmd(CMD_REFUEL)]
        log.warning("uav %d: the agents cannot run %r: skipped (%s)", uav, action.text, action.source)
        self.skipped += 1
        return None

    def _capped(self, row: int, z: float, action: Action) -> float:
        top = float(self.nav.fleet.max_elevation_m[row])
        if not 0.0 <= z <= top:
            log.warning("uav %d: %s: altitude %.1f m kept within 0..%.1f m (%s)", self.nav.fleet.ids[row],
                        action.text, z, top, action.source)
        return min(max(z, 0.0), top)

    def _reposition(self, row: int, target: np.ndarray, action: Action) -> Cmd:
        x, y, z = target.tolist()
        return Cmd(mav.MAV_CMD_DO_REPOSITION, -1.0, x=x, y=y, z=self._capped(row, z, action), frame=WORLD_FRAME)

    # -- the plan shown as a mission -----------------------------------------------------------

    def show_as_mission(self, row: int) -> None:
        """Show row's plan, from where the UAV is now, as its mission (through the handler's missions)."""
        missions = self.handler.missions
        if missions is None:
            return
        items, firsts = self.mission_items(row, self.nav.position[row].copy())
        if items:
            self.first_item[row] = firsts
            missions.show_plan(row, items)

    def mission_items(self, row: int, start: np.ndarray) -> tuple[list[MissionItem], list[int]]:
        """Row's plan as mission items (MAV_FRAME_GLOBAL, AMSL), flown from world point `start`, and the item
        of each action's first leg (the number of items for actions past the listing's end)."""
        handler, fleet = self.handler, self.nav.fleet
        top = float(fleet.max_elevation_m[row])
        here = np.asarray(start, dtype=float).copy()
        items: list[MissionItem] = []
        firsts: list[int] = []
        ended = False

        def add(command: int, at: np.ndarray | None = None, p1: float = 0.0, p2: float = 0.0,
                p3: float = 0.0) -> None:
            if at is None:
                items.append(MissionItem(len(items), mav.MAV_FRAME_MISSION, command, p1, p2, p3, 0.0, 0.0, 0.0, 0.0))
                return
            lat, lon, alt = geo.enu_to_geodetic(handler.origin, at)
            items.append(MissionItem(len(items), mav.MAV_FRAME_GLOBAL, command, p1, p2, p3, float("nan"),
                                     float(lat), float(lon), float(alt)))

        for action in self.actions[row]:
            firsts.append(len(items))
            ended = ended or isinstance(action, SetHeading)
            if ended:
                continue
            match action:
                case SetSpeed(speed_mps=speed):
                    add(mav.MAV_CMD_DO_CHANGE_SPEED, p1=1.0, p2=speed, p3=-1.0)
                case PowerOn():
                    add(CMD_POWER, p1=1.0)
                case PowerOff():
                    add(CMD_POWER, p1=0.0)
                case Recharge():
                    add(CMD_RECHARGE)
                case Refuel():
                    add(CMD_REFUEL)
                case Move(target=target):
                    here = np.asarray(target, dtype=float).copy()
                    here[2] = min(max(here[2], 0.0), top)
                    add(mav.MAV_CMD_NAV_WAYPOINT, here)
                case TakeOff(altitude_m=altitude):
                    here[2] = max(here[2], min(max(altitude, 0.0), top))
                    add(mav.MAV_CMD_NAV_TAKEOFF, here)
                case Land():
                    here[2] = 0.0
                    add(mav.MAV_CMD_NAV_LAND, here)
                case Wait(seconds=seconds):
                    add(mav.MAV_CMD_NAV_LOITER_TIME, here, p1=seconds)
                case SetAltitude(altitude_m=altitude):
                    here[2] = min(max(altitude, 0.0), top)
                    add(mav.MAV_CMD_NAV_WAYPOINT, here)
                case GotoStation(station=name):
                    station = next((s for s in handler.power.stations if s.name == name), None)
                    if station is not None:
                        sx, sy, sz = station.position
                        add(mav.MAV_CMD_NAV_WAYPOINT, np.array([sx, sy, max(here[2], sz + STATION_CLEARANCE_M)]))
                        here = np.array([sx, sy, sz], dtype=float)
                        add(mav.MAV_CMD_NAV_LAND, here)
        return items, firsts

    def _follow(self, row: int, seq: int) -> None:
        missions = self.handler.missions
        if missions is not None:
            missions.follow(row, seq)

    def _abandon_shown(self, row: int) -> None:
        """A request took the UAV from its plan: the plan is no longer shown, and none of its items is reached."""
        missions = self.handler.missions
        if self.first_item.pop(row, None) is not None and missions is not None:
            missions.abandon_plan(row)

    def _shown_past(self, row: int) -> None:
        """The plan goes past what its mission shows (its end, a setHeading, a request that ends it)."""
        missions = self.handler.missions
        if self.first_item.pop(row, None) is not None and missions is not None:
            missions.follow(row, len(missions.items[row]))
