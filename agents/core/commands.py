"""The one command handler: MAV_CMD commands in, navigation state changed, a MAV_RESULT out.

Everything that steers a UAV comes through :meth:`CommandHandler.handle`: the
scenario's command lists (``agents.core.plan`` turns each UTSim action into the MAV_CMD
commands a ground station would send), uploaded missions (``agents.core.mission``) and
COMMAND_LONG / COMMAND_INT / SET_MODE / SET_POSITION_TARGET_* from ground-control
software (``agents.mavlink``). Per-UAV Python runs only when a command arrives or a
lasting command ends (:meth:`CommandHandler.finish`).

Positions in commands are geodetic as in MAVLink (latitude, longitude in degrees,
altitude in metres AMSL, or relative to home in the *_RELATIVE_ALT frames); the
handler converts them to the world frame with :mod:`utsim.geo`. UTSim's own
actions that MAVLink lacks use the user commands: MAV_CMD_USER_1 power on/off
(param1 1/0), MAV_CMD_USER_2 recharge at a station, MAV_CMD_USER_3 refuel at a station.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np
from pymavlink.dialects.v20 import common as mav

from agents.core.battery import Battery
from agents.core.cmd import (
    ACCEPTED,
    CMD_POWER,
    CMD_RECHARGE,
    CMD_REFUEL,
    DENIED,
    FORCE_DISARM_MAGIC,
    NEVER_NS,
    TEMPORARILY_REJECTED,
    UNSUPPORTED,
    WORLD_FRAME,
    Cmd,
    MissionItem,
    finite,
)
from agents.core.nav import (
    DISARMED_BY_COMMAND,
    DISARMED_BY_LANDING,
    HOLD_MODE,
    KNOWN_MODES,
    LAND_MODE,
    MISSION_MODE,
    OFFBOARD_MODE,
    ORBIT_MODE,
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
from utsim import geo
from utsim.geo import GeoOrigin
from utsim.scenario.model import Station

log = logging.getLogger(__name__)

STATION_RADIUS_M = 2.0
"""A UAV recharges or refuels at a station only if it landed within this horizontal distance."""

RELATIVE_FRAMES = (mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
TERRAIN_FRAMES = (mav.MAV_FRAME_GLOBAL_TERRAIN_ALT, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
NAV_COMMANDS = (mav.MAV_CMD_NAV_TAKEOFF, mav.MAV_CMD_NAV_LAND, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                mav.MAV_CMD_DO_REPOSITION, mav.MAV_CMD_DO_SET_MODE, mav.MAV_CMD_NAV_LOITER_TIME,
                mav.MAV_CMD_MISSION_START, mav.MAV_CMD_DO_ORBIT)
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
        self.battery = battery
        self.origin = origin
        self.stations = tuple(stations)
        self.missions: MissionControl | None = None
        self.setpoint = np.full((nav.size, 3), np.nan)
        """(N, 3) the last offboard velocity setpoint, m/s world frame (NaN: none)."""
        self.setpoint_ns = np.full(nav.size, NEVER_NS, dtype=np.int64)
        """(N,) sim time of the last offboard setpoint, velocity or position (NEVER_NS: none)."""
        self.planned = np.zeros(nav.size, dtype=bool)
        """(N,) the last setpoint is the plan's setHeading, flown until the next command; False: a ground
        station's (or none), of a stream that must go on (COM_OF_LOSS_T)."""
        self.on_emergency: Callable[[int, str], None] | None = None
        self.driver = Driver.OPERATOR
        """Who sent the command being handled."""
        self.journal: list[tuple[int, int, int, int, str]] = []
        """(row, MAV_CMD, MAV_RESULT, driver, note) of every command handled since the host last drained it."""
        self.takeoff_z = np.full(nav.size, np.nan)
        """(N,) world z of a takeoff accepted while disarmed, flown once armed (NaN: MIS_TAKEOFF_ALT)."""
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

    def set_velocity(self, row: int, velocity_enu: np.ndarray, planned: bool = False) -> bool:
        """An offboard velocity setpoint (world frame, m/s), flown while in OFFBOARD mode; False if not finite.

        A ground station's (SET_POSITION_TARGET_*) must be followed by the next within COM_OF_LOSS_T;
        `planned`: the plan's setHeading, which is never lost.
        """
        nav = self.nav
        v = np.asarray(velocity_enu, dtype=float)
        if not np.isfinite(v).all():
            return False
        speed = float(np.linalg.norm(v))
        cap = float(nav.fleet.max_speed_mps[row])
        if speed > cap:
            v = v * (cap / speed)
        self.setpoint[row] = v
        self._received(row, planned)
        if nav.flight_mode[row] == OFFBOARD_MODE and nav.armed[row]:
            self._fly_velocity(row, v)
        return True

    def set_position(self, row: int, position: np.ndarray) -> bool:
        """A ground station's offboard position setpoint (world frame); False when it cannot be flown."""
        nav = self.nav
        if not np.isfinite(position).all() or not (0.0 <= position[2] <= nav.fleet.max_elevation_m[row]):
            return False
        self.setpoint[row] = np.nan
        self._received(row, False)
        if nav.flight_mode[row] == OFFBOARD_MODE and nav.armed[row]:
            nav.target[row] = position
            nav.mode[row] = Mode.MOVE
            nav.until[row] = Until.NOTHING
        return True

    def setpoint_stale(self, rows: np.ndarray | int) -> np.ndarray:
        """Whether each of `rows`' last offboard setpoint is COM_OF_LOSS_T old or older (no stream, for PX4)."""
        timeout_ns = np.round(self.params.column("COM_OF_LOSS_T")[rows] * 1e9).astype(np.int64)
        return np.asarray(self.nav.now_ns - self.setpoint_ns[rows] >= timeout_ns)

    def finish(self, row: int) -> bool:
        """Row's lasting command ended; go on with its next leg. True when nothing more is to do."""
        nav = self.nav
        mode, phase = Mode(nav.mode[row]), Phase(nav.phase[row])
        nav.until[row] = Until.NOTHING
        if nav.charge_rate_per_s[row] > 0:
            self.battery.charge[row] = 1.0  # the recharge lasted exactly the time to full
            nav.charge_rate_per_s[row] = 0.0
        if phase == Phase.RTL_CLIMB:
            nav.phase[row] = Phase.RTL_RETURN
            self._go(row, np.array([nav.home[row, 0], nav.home[row, 1], nav.target[row, 2]]), Mode.MOVE)
            return False
        if phase == Phase.RTL_RETURN:
            nav.phase[row] = Phase.RTL_LAND
            self._land_at(row, nav.home[row, :2])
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

    def uid(self, row: int) -> int:
        return int(self.nav.fleet.ids[row])

    # -- conversions -------------------------------------------------------------------------

    def world_point(self, row: int, cmd: Cmd) -> np.ndarray:
        """(3,) world-frame metres of cmd's x, y, z; NaN lat/lon keep the current target, NaN alt too."""
        nav = self.nav
        here = nav.target[row] if int(nav.mode[row]) in (Mode.HOLD, Mode.MOVE, Mode.TAKEOFF) else nav.position[row]
        point = here.copy()
        if cmd.frame == WORLD_FRAME:
            point[:] = [v if finite(v) else p for v, p in zip((cmd.x, cmd.y, cmd.z), point.tolist())]
            return point
        if finite(cmd.z):
            point[2] = self.altitude_z(row, cmd.z, cmd.frame)
        if finite(cmd.x) and finite(cmd.y) and not (cmd.x == 0.0 and cmd.y == 0.0):
            local = geo.geodetic_to_enu(self.origin, np.float64(cmd.x), np.float64(cmd.y),
                                        np.float64(self.amsl(float(point[2]))))
            point = local
        return point

    def stop_point(self, row: int) -> np.ndarray:
        """(3,) where braking at MPC_ACC_HOR from the current velocity stops, at the current altitude (PX4's pause)."""
        nav = self.nav
        point = nav.position[row].copy()
        v = nav.velocity[row, :2]
        point[:2] += v * (float(np.hypot(*v)) / (2.0 * self.params.get(row, "MPC_ACC_HOR")))
        return point

    def altitude_z(self, row: int, alt: float, frame: int) -> float:
        """World z of an altitude in `frame` (AMSL, relative to home, or above the ground)."""
        if frame in RELATIVE_FRAMES:
            return float(self.nav.home[row, 2] + alt)
        if frame in TERRAIN_FRAMES:
            return float(alt)
        return float(alt - self.origin.alt_m)

    def amsl(self, z: float) -> float:
        return float(self.origin.alt_m + z)

    # -- commands ----------------------------------------------------------------------------

    def _table(self) -> dict[int, Callable[[int, Cmd], int]]:
        return {
            mav.MAV_CMD_COMPONENT_ARM_DISARM: self._arm,
            mav.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            mav.MAV_CMD_NAV_LAND: self._land,
            mav.MAV_CMD_NAV_RETURN_TO_LAUNCH: self._rtl,
            mav.MAV_CMD_DO_SET_MODE: self._do_set_mode,
            mav.MAV_CMD_DO_REPOSITION: self._reposition,
            mav.MAV_CMD_DO_ORBIT: self._orbit,
            mav.MAV_CMD_DO_CHANGE_SPEED: self._change_speed,
            mav.MAV_CMD_NAV_LOITER_TIME: self._loiter_time,
            mav.MAV_CMD_DO_SET_HOME: self._set_home,
            mav.MAV_CMD_MISSION_START: self._mission_start,
            mav.MAV_CMD_DO_SET_MISSION_CURRENT: self._mission_current,
            CMD_POWER: self._power,
            CMD_RECHARGE: self._recharge,
            CMD_REFUEL: self._refuel,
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
                nav.armed[row] = True
                nav.failsafe[row] = False
                if nav.airborne[row]:
                    self._hold(row)
                else:
                    nav.home[row] = nav.position[row]
                    self._start_selected(row)
                log.info("uav %d: armed", self.uid(row))
            return ACCEPTED
        if cmd.p1 == 0.0:
            if nav.airborne[row] and cmd.p2 != FORCE_DISARM_MAGIC:
                return DENIED
            self.disarm(row)
            return ACCEPTED
        return DENIED

    def _can_arm_in(self, row: int, mode: int) -> bool:
        """As PX4's arming checks: never in Return or Land (modes that prevent arming), and in OFFBOARD only
        with the ground station's setpoint stream already going (the mode could not run otherwise)."""
        if mode in (RTL_MODE, LAND_MODE):
            return False
        return mode != OFFBOARD_MODE or not self.setpoint_stale(row)

    def _takeoff(self, row: int, cmd: Cmd) -> int:
        nav = self.nav
        z = self.altitude_z(row, cmd.z, cmd.frame) if finite(cmd.z) else float("nan")
        if nav.armed[row]:
            return self._climb(row, z)
        # As PX4's commander: on the ground, Takeoff mode may be chosen disarmed and is flown once armed
        # (QGroundControl's Takeoff sends NAV_TAKEOFF, then arms when it is accepted).
        if not nav.powered[row] or nav.collided[row] or nav.airborne[row]:
            return DENIED
        ground = float(nav.position[row, 2])  # home once armed
        if not 0.0 <= self._takeoff_z(row, z, ground, ground) <= nav.fleet.max_elevation_m[row]:
            return DENIED
        self.takeoff_z[row] = z
        self._show(row, TAKEOFF_MODE)
        return ACCEPTED

    def _climb(self, row: int, z: float) -> int:
        """Armed: take off (or climb) to world `z`. As PX4's navigator: no altitude, or one not above the
        UAV (MAVProxy's `takeoff 6` means 6 m up, not 6 m AMSL), takes off to MIS_TAKEOFF_ALT above home."""
        nav = self.nav
        here = nav.position[row]
        z = self._takeoff_z(row, z, float(here[2]), float(nav.home[row, 2]))
        if not 0.0 <= z <= nav.fleet.max_elevation_m[row]:
            return DENIED
        self._go(row, np.array([here[0], here[1], max(z, here[2])]), Mode.TAKEOFF)
        self._show(row, TAKEOFF_MODE)
        return ACCEPTED

    def _takeoff_z(self, row: int, z: float, here_z: float, home_z: float) -> float:
        """The takeoff's world z: `z` if above the UAV, else MIS_TAKEOFF_ALT above home."""
        return z if z > here_z else home_z + self.params.get(row, "MIS_TAKEOFF_ALT")

    def _start_selected(self, row: int) -> None:
        """Armed on the ground: fly the mode chosen while disarmed (Takeoff, or Mission, as PX4 does)."""
        nav = self.nav
        mode = nav.flight_mode[row]
        if self.driver == Driver.PLAN:
            return  # the plan arms for its next leg, which it flies itself
        if mode == TAKEOFF_MODE:
            z, self.takeoff_z[row] = float(self.takeoff_z[row]), np.nan
            if self._climb(row, z) != ACCEPTED:
                nav.flight_mode[row] = HOLD_MODE
        elif mode == MISSION_MODE and self.missions is not None and nav.driver[row] != Driver.MISSION:
            if self.missions.start(row) != ACCEPTED:
                nav.flight_mode[row] = HOLD_MODE

    def _land(self, row: int, cmd: Cmd) -> int:
        nav = self.nav
        if not nav.powered[row]:
            return DENIED
        xy = self.world_point(row, Cmd(cmd.command, x=cmd.x, y=cmd.y, frame=cmd.frame))[:2] if finite(cmd.x) \
            else nav.position[row, :2]
        if not nav.airborne[row]:
            xy = nav.position[row, :2]
        self._land_at(row, xy)
        nav.phase[row] = Phase.NONE
        self._show(row, LAND_MODE)
        return ACCEPTED

    def _rtl(self, row: int, cmd: Cmd) -> int:
        nav = self.nav
        if not nav.armed[row] or not nav.airborne[row]:
            return DENIED
        return self._return(row)

    def land(self, row: int) -> int:
        """Land where the UAV is (a failsafe's land, for the driver the row has now)."""
        self.driver = Driver(int(self.nav.driver[row]))
        return self._land(row, Cmd(mav.MAV_CMD_NAV_LAND))

    def return_to_launch(self, row: int) -> int:
        """Return to home (a failsafe's return, for the driver the row has now)."""
        self.driver = Driver(int(self.nav.driver[row]))
        return self._return(row)

    def _return(self, row: int) -> int:
        nav = self.nav
        top = float(nav.fleet.max_elevation_m[row])
        z = min(max(float(nav.position[row, 2]), float(nav.home[row, 2]) + self.params.get(row, "RTL_RETURN_ALT")), top)
        here = nav.position[row]
        self._go(row, np.array([here[0], here[1], z]), Mode.MOVE)
        nav.phase[row] = Phase.RTL_CLIMB
        self._show(row, RTL_MODE)
        return ACCEPTED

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
            return self._takeoff(row, Cmd(mav.MAV_CMD_NAV_TAKEOFF))
        if custom == LAND_MODE:
            return self._land(row, Cmd(mav.MAV_CMD_NAV_LAND))
        if custom == RTL_MODE:
            return self._rtl(row, Cmd(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH))
        if custom == MISSION_MODE:
            return self._mission_start(row, Cmd(mav.MAV_CMD_DO_SET_MODE))
        if not nav.powered[row]:
            return DENIED
        if custom == OFFBOARD_MODE and nav.armed[row] and self.setpoint_stale(row):
            # As PX4: armed, OFFBOARD needs a setpoint stream already going (disarmed, any mode may be chosen).
            return TEMPORARILY_REJECTED
        nav.flight_mode[row] = custom
        nav.phase[row] = Phase.NONE
        if custom in (HOLD_MODE, POSCTL_MODE):
            if nav.armed[row] and nav.airborne[row]:
                self._hold(row)
        elif custom == OFFBOARD_MODE and nav.armed[row]:
            if np.isfinite(self.setpoint[row]).all():
                self._fly_velocity(row, self.setpoint[row])
            else:
                self._hold(row)  # the last setpoint was a position: held until the next one
        return ACCEPTED

    def _reposition(self, row: int, cmd: Cmd) -> int:
        nav = self.nav
        if not nav.armed[row]:
            return DENIED
        if not (finite(cmd.x) or finite(cmd.y) or finite(cmd.z)):
            point = self.stop_point(row)  # QGroundControl's Pause: every field NaN
        else:
            point = self.world_point(row, cmd)
        if not 0.0 <= point[2] <= nav.fleet.max_elevation_m[row]:
            return DENIED
        if finite(cmd.p1) and cmd.p1 > 0:
            nav.cruise_mps[row] = min(cmd.p1, nav.fleet.max_speed_mps[row])
        self._go(row, point, Mode.MOVE)
        if finite(cmd.p4):  # a heading, radians clockwise from north, as PX4 reads param 4 (NaN: face the way)
            nav.yaw_target[row] = math.pi / 2 - cmd.p4
        nav.phase[row] = Phase.NONE
        self._show(row, HOLD_MODE)
        return ACCEPTED

    def _orbit(self, row: int, cmd: Cmd) -> int:
        """DO_ORBIT, as PX4's Orbit flight task takes it, in flight only.

        p1 the radius (its sign the direction: positive clockwise seen from above), p2 the speed along the
        circle, p3 the ORBIT_YAW_BEHAVIOUR, x y the centre and z its altitude AMSL; each NaN keeps the orbit's own
        (a new orbit's: 1 m, 1 m/s, MC_ORBIT_YAW_MOD, about where the UAV is, at its altitude). The radius is
        kept within 1 m..MC_ORBIT_RAD_MAX and the speed within MPC_XY_VEL_MAX and what MPC_ACC_HOR allows on
        that radius (v^2 < a r). p4 (the angle to fly) is not used: PX4 orbits until told otherwise.
        """
        nav = self.nav
        if not (nav.armed[row] and nav.airborne[row]):
            return DENIED
        if int(nav.mode[row]) != Mode.ORBIT:
            nav.orbit_center[row] = nav.position[row]
            nav.orbit_radius_m[row], nav.orbit_speed_mps[row] = 1.0, 1.0
            nav.orbit_yaw[row] = int(self.params.get(row, "MC_ORBIT_YAW_MOD"))
        center = nav.orbit_center[row].copy()
        if finite(cmd.x) and finite(cmd.y):
            center[:2] = self.world_point(row, Cmd(cmd.command, x=cmd.x, y=cmd.y, frame=cmd.frame))[:2]
        if finite(cmd.z):  # AMSL in any frame, as PX4's Orbit reads it (MAVSDK sends its AMSL altitude in
            center[2] = self.altitude_z(row, cmd.z, mav.MAV_FRAME_GLOBAL)  # MAV_FRAME_GLOBAL_RELATIVE_ALT)
        if not 0.0 <= center[2] <= nav.fleet.max_elevation_m[row]:
            return DENIED
        signed = float(nav.orbit_radius_m[row])
        if finite(cmd.p1) and cmd.p1 != 0:
            signed = cmd.p1
        speed = cmd.p2 if finite(cmd.p2) else float(nav.orbit_speed_mps[row])
        if speed < 0:  # as PX4: a negative speed flies the other way
            signed, speed = -signed, -speed
        radius = min(max(abs(signed), 1.0), self.params.get(row, "MC_ORBIT_RAD_MAX"))
        most = min(self.params.get(row, "MPC_XY_VEL_MAX"), float(nav.fleet.max_speed_mps[row]),
                   math.sqrt(self.params.get(row, "MPC_ACC_HOR") * radius))
        if finite(cmd.p3):
            if not 0 <= cmd.p3 <= 4:
                return DENIED
            nav.orbit_yaw[row] = int(cmd.p3)
        nav.orbit_center[row] = center
        nav.orbit_radius_m[row], nav.orbit_speed_mps[row] = math.copysign(radius, signed), min(speed, most)
        nav.orbit_heading[row] = nav.yaw[row]
        nav.target[row] = center
        nav.mode[row] = Mode.ORBIT
        nav.until[row] = Until.NOTHING
        nav.phase[row] = Phase.NONE
        nav.yaw_target[row] = nav.yaw[row]  # kept where the behaviour sets none (uncontrolled)
        self._show(row, ORBIT_MODE)
        return ACCEPTED

    def _change_speed(self, row: int, cmd: Cmd) -> int:
        speed = cmd.p2
        if not finite(speed) or speed < 0:  # -1: no change
            return ACCEPTED
        cap = float(self.nav.fleet.max_speed_mps[row])
        if speed > cap:
            log.warning("uav %d: speed %.1f m/s above its max, flying %.1f m/s", self.uid(row), speed, cap)
        self.nav.cruise_mps[row] = min(speed, cap)
        return ACCEPTED

    def _loiter_time(self, row: int, cmd: Cmd) -> int:
        seconds = cmd.p1 if finite(cmd.p1) else 0.0
        if seconds < 0:
            return DENIED
        self.nav.until[row] = Until.TIME
        self.nav.wait_until_ns[row] = self.nav.now_ns + int(round(seconds * 1e9))
        return ACCEPTED

    def _set_home(self, row: int, cmd: Cmd) -> int:
        nav = self.nav
        if cmd.p1 == 1.0:
            nav.home[row] = nav.position[row]
        else:
            if not (finite(cmd.x) and finite(cmd.y) and finite(cmd.z)):
                return DENIED
            nav.home[row] = geo.geodetic_to_enu(self.origin, np.float64(cmd.x), np.float64(cmd.y),
                                                np.float64(cmd.z))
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

    def _power(self, row: int, cmd: Cmd) -> int:
        nav = self.nav
        if cmd.p1 == 1.0:
            nav.powered[row] = True
            if nav.airborne[row] and not nav.collided[row]:
                nav.armed[row] = True
                self._hold(row)
            return ACCEPTED
        if cmd.p1 == 0.0:
            nav.powered[row] = False
            self.disarm(row)
            return ACCEPTED
        return DENIED

    def disarm(self, row: int, reason: int = DISARMED_BY_COMMAND) -> None:
        """Motors stopped: nothing running, no leg of any command left."""
        nav = self.nav
        nav.armed[row] = False
        nav.disarmed_by[row] = reason
        nav.mode[row] = Mode.IDLE
        nav.until[row] = Until.NOTHING
        nav.phase[row] = Phase.NONE

    def _station_here(self, row: int) -> Station | None:
        nav = self.nav
        if nav.airborne[row]:
            return None
        for station in self.stations:
            if np.hypot(*(nav.position[row, :2] - np.asarray(station.position[:2]))) <= STATION_RADIUS_M:
                return station
        return None

    def _recharge(self, row: int, cmd: Cmd) -> int:
        station = self._station_here(row)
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
        log.info("uav %d: recharging at %s for %.1f s", self.uid(row), station.name, seconds)
        return ACCEPTED

    def _refuel(self, row: int, cmd: Cmd) -> int:
        station = self._station_here(row)
        if station is None:
            return DENIED
        self.battery.charge[row] = 1.0  # no separate fuel model: the energy store is full again
        self.nav.failsafe[row] = False
        return ACCEPTED

    # -- helpers -----------------------------------------------------------------------------

    def _received(self, row: int, planned: bool) -> None:
        self.setpoint_ns[row] = self.nav.now_ns
        self.planned[row] = planned

    def _fly_velocity(self, row: int, v: np.ndarray) -> None:
        nav = self.nav
        nav.mode[row] = Mode.VELOCITY
        nav.velocity_target[row] = v
        nav.until[row] = Until.NOTHING

    def _show(self, row: int, custom_mode: int) -> None:
        """Report `custom_mode`, unless the command is part of a mission (which reports MISSION)."""
        if not self._in_mission(row):
            self.nav.flight_mode[row] = custom_mode

    def _in_mission(self, row: int) -> bool:
        """Whether the command being handled flies a mission leg: an uploaded mission's, or the plan's where the
        vehicle shows its plan as its mission."""
        return self.driver == Driver.MISSION or (self.driver == Driver.PLAN and self.missions is not None
                                                 and self.missions.plan_shown[row])

    def _go(self, row: int, point: np.ndarray, mode: Mode) -> None:
        nav = self.nav
        nav.target[row] = point
        nav.mode[row] = mode
        nav.until[row] = Until.ARRIVED
        nav.yaw_target[row] = np.nan  # facing the way it flies, unless the command gives a heading

    def _hold(self, row: int) -> None:
        nav = self.nav
        nav.target[row] = nav.position[row]
        nav.mode[row] = Mode.HOLD
        nav.until[row] = Until.NOTHING

    def _land_at(self, row: int, xy: np.ndarray) -> None:
        nav = self.nav
        nav.target[row] = (xy[0], xy[1], 0.0)
        nav.mode[row] = Mode.LAND if nav.armed[row] else Mode.IDLE
        nav.until[row] = Until.GROUNDED
