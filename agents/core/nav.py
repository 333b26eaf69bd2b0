"""The navigation state of N autopilots, struct-of-arrays, and the PX4 flight modes it reports.

Commands (:mod:`agents.core.commands`) write this state; guidance reads it every tick;
the end of a lasting command is detected for every UAV at once (:meth:`Nav.ended`).
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from agents.core.airframes import Airframes
from utsim import geo, messages
from utsim.geo import GeoOrigin
from utsim.spatial import row_norm

ARRIVE_DISTANCE_M = 0.3
ARRIVE_SPEED_MPS = 0.3


class Mode(IntEnum):
    """What guidance does with a UAV."""

    HOLD = 0      # hover at `target`
    MOVE = 1      # fly to `target`
    TAKEOFF = 2   # climb vertically to `target`
    LAND = 3      # sink vertically above `target` x, y to the ground
    IDLE = 4      # zero force: landed and disarmed, or powered off
    VELOCITY = 5  # fly `velocity_target` (offboard velocity, setHeading)
    ORBIT = 6     # circle `orbit_center` at `orbit_radius_m`, `orbit_speed_mps` (DO_ORBIT)


POSITION_MODES = (Mode.HOLD, Mode.MOVE, Mode.TAKEOFF)
"""Modes that steer toward `target`."""


class Until(IntEnum):
    """What ends the command a UAV runs."""

    NOTHING = 0   # no lasting command running
    ARRIVED = 1   # near `target` and slow
    GROUNDED = 2  # the world reports the UAV not airborne
    TIME = 3      # sim time reaches `wait_until_ns`


class Phase(IntEnum):
    """Steps of the commands that are several legs."""

    NONE = 0
    RTL_CLIMB = 1
    RTL_RETURN = 2
    RTL_LAND = 3


# PX4 custom modes (px4_custom_mode.h): main mode in bits 16..23, sub mode in bits 24..31.
# The numbers are pymavlink.mavutil's PX4_CUSTOM_MAIN_MODE_* and PX4_CUSTOM_SUB_MODE_AUTO_*
# (tests/test_mavlink_numbers.py holds them equal), not imported from there: mavutil is the only
# pymavlink module that has them, and importing it loads its MAVLink 1 dialect (about 8 MB and
# 50 ms in every agent process) and sets MAVLINK_DIALECT in the environment children inherit.
PX4_MAIN_MANUAL, PX4_MAIN_ALTCTL, PX4_MAIN_POSCTL, PX4_MAIN_AUTO = 1, 2, 3, 4
PX4_MAIN_ACRO, PX4_MAIN_OFFBOARD, PX4_MAIN_STABILIZED = 5, 6, 7
PX4_AUTO_READY, PX4_AUTO_TAKEOFF, PX4_AUTO_LOITER, PX4_AUTO_MISSION = 1, 2, 3, 4
PX4_AUTO_RTL, PX4_AUTO_LAND = 5, 6
PX4_POSCTL_ORBIT = 1
"""PX4's POSCTL sub mode ORBIT (PX4_CUSTOM_SUB_MODE_POSCTL_ORBIT): pymavlink has no POSCTL sub modes."""


def px4_mode(main: int, sub: int = 0) -> int:
    """The HEARTBEAT custom_mode of a PX4 main/sub mode."""
    return (main << 16) | (sub << 24)


HOLD_MODE = px4_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER)
TAKEOFF_MODE = px4_mode(PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF)
MISSION_MODE = px4_mode(PX4_MAIN_AUTO, PX4_AUTO_MISSION)
RTL_MODE = px4_mode(PX4_MAIN_AUTO, PX4_AUTO_RTL)
LAND_MODE = px4_mode(PX4_MAIN_AUTO, PX4_AUTO_LAND)
POSCTL_MODE = px4_mode(PX4_MAIN_POSCTL)
ORBIT_MODE = px4_mode(PX4_MAIN_POSCTL, PX4_POSCTL_ORBIT)
"""PX4's Orbit (POSCTL main mode, ORBIT sub mode): entered by DO_ORBIT only, as in PX4."""
OFFBOARD_MODE = px4_mode(PX4_MAIN_OFFBOARD)
KNOWN_MODES = (HOLD_MODE, TAKEOFF_MODE, MISSION_MODE, RTL_MODE, LAND_MODE, POSCTL_MODE, OFFBOARD_MODE)


class Driver(IntEnum):
    """Who issues a UAV's next command when the running one ends."""

    PLAN = 0      # the scenario's command list
    MISSION = 1   # the uploaded mission
    OPERATOR = 2  # nobody: a ground station commands it


DISARMED_BY_COMMAND, DISARMED_BY_LANDING, DISARMED_BY_PREFLIGHT, DISARMED_BY_CRASH = 0, 1, 2, 3
DISARM_TEXT = {DISARMED_BY_COMMAND: "Disarmed by external command", DISARMED_BY_LANDING: "Disarmed by landing",
               DISARMED_BY_PREFLIGHT: "Disarmed by auto preflight disarming",
               DISARMED_BY_CRASH: "Disarmed by failure detector"}
"""What PX4's commander says when it disarms, by reason."""

class Nav:
    """Per-UAV navigation state; every array has one row per UAV of `fleet`."""

    def __init__(self, fleet: Airframes, powered: np.ndarray, cruise_mps: np.ndarray) -> None:
        n = fleet.size
        self.fleet = fleet
        self.mode = np.full(n, Mode.IDLE, dtype=np.uint8)
        """(N,) Mode."""
        self.until = np.full(n, Until.NOTHING, dtype=np.uint8)
        """(N,) Until: the end condition of the running command."""
        self.phase = np.full(n, Phase.NONE, dtype=np.uint8)
        self.target = np.zeros((n, 3))
        """(N, 3) metres, world frame: the point held, flown to, or landed under."""
        self.velocity_target = np.zeros((n, 3))
        """(N, 3) m/s, world frame, in Mode.VELOCITY."""
        self.yaw_target = np.full(n, np.nan)
        """(N,) radians counterclockwise from east: a commanded heading; NaN: face the direction of flight."""
        self.cruise_mps = np.minimum(cruise_mps, fleet.max_speed_mps)
        """(N,) m/s, speed cap of moves and holds."""
        self.wait_until_ns = np.zeros(n, dtype=np.int64)
        self.orbit_center = np.zeros((n, 3))
        """(N, 3) metres, world frame: the centre of the circle flown in Mode.ORBIT, at its altitude."""
        self.orbit_radius_m = np.ones(n)
        """(N,) metres, MAVLink's sign: positive flies the circle clockwise seen from above, negative
        counterclockwise."""
        self.orbit_speed_mps = np.ones(n)
        """(N,) m/s along the circle (0 or more)."""
        self.orbit_yaw = np.zeros(n, dtype=np.uint8)
        """(N,) ORBIT_YAW_BEHAVIOUR: 0 face the centre, 1 keep the heading it had when commanded, 2 and 4
        uncontrolled (kept), 3 face along the circle."""
        self.orbit_heading = np.zeros(n)
        """(N,) radians counterclockwise from east: the heading when the orbit was commanded (behaviour 1)."""
        self.powered = powered.astype(bool).copy()
        """(N,) the autopilot and motors have power."""
        self.armed = np.zeros(n, dtype=bool)
        """(N,) the motors may spin."""
        self.collided = np.zeros(n, dtype=bool)
        self.attended = np.zeros(n, dtype=bool)
        """(N,) a ground station may fly it (a MAVLink vehicle): never done, and PX4's auto-disarm applies."""
        self.disarmed_by = np.zeros(n, dtype=np.uint8)
        """(N,) why it was last disarmed (DISARMED_BY_*), for the STATUSTEXT that says so."""
        self.flight_mode = np.full(n, HOLD_MODE, dtype=np.uint32)
        """(N,) PX4 custom mode reported in HEARTBEAT."""
        self.driver = np.full(n, Driver.PLAN, dtype=np.uint8)
        self.home = np.zeros((n, 3))
        """(N, 3) metres, world frame: where RTL returns to (set at start and on arming)."""
        self.charge_rate_per_s = np.zeros(n)
        """(N,) battery charge gained per second while recharging at a station."""
        self.failsafe = np.zeros(n, dtype=bool)
        """(N,) the battery failsafe has fired."""
        # The latest observation, so commands arriving between ticks see where the UAV is.
        self.position = np.zeros((n, 3))
        self.velocity = np.zeros((n, 3))
        self.yaw = np.zeros(n)
        """(N,) radians: the heading the world reports."""
        self.thrust = np.zeros((n, 3))
        """(N, 3) newtons: the mean thrust of the last period, as the world reports it."""
        self.airborne = np.zeros(n, dtype=bool)
        self.now_ns = 0
        self._geodetic: tuple[GeoOrigin, np.ndarray] | None = None

    @property
    def size(self) -> int:
        return int(self.fleet.size)

    def observe(self, position: np.ndarray, velocity: np.ndarray, status: np.ndarray, now_ns: int,
                yaw: np.ndarray | None = None, thrust: np.ndarray | None = None) -> None:
        self.position = position
        self.velocity = velocity
        if yaw is not None:
            self.yaw = yaw
        if thrust is not None:
            self.thrust = thrust
        self.airborne = (status & messages.AIRBORNE) != 0
        self.now_ns = now_ns
        self._geodetic = None

    def geodetic(self, origin: GeoOrigin) -> np.ndarray:
        """(N, 3) latitude, longitude (degrees) and altitude (metres AMSL) of the observed positions, worked out
        for every row at once, once per observation (telemetry asks for them row by row)."""
        if self._geodetic is None or self._geodetic[0] != origin:
            self._geodetic = origin, np.stack(geo.enu_to_geodetic(origin, self.position.reshape(-1, 3)), axis=-1)
        return self._geodetic[1]

    def ended(self) -> np.ndarray:
        """(N,) bool: rows whose running command is over at the observed tick."""
        near = row_norm(self.target - self.position) < ARRIVE_DISTANCE_M
        slow = row_norm(self.velocity) < ARRIVE_SPEED_MPS
        arrived = (self.until == Until.ARRIVED) & near & slow
        grounded = (self.until == Until.GROUNDED) & ~self.airborne
        timed = (self.until == Until.TIME) & (self.wait_until_ns <= self.now_ns)
        ended: np.ndarray = (arrived | grounded | timed) & ~self.collided
        return ended

    def flying(self) -> np.ndarray:
        """(N,) bool: rows whose motors push."""
        flying: np.ndarray = self.powered & self.armed & ~self.collided & (self.mode != Mode.IDLE)
        return flying

    # --- what a command sets a row to do ------------------------------------------------------

    def go(self, row: int, point: np.ndarray, mode: Mode) -> None:
        """Fly to `point` (world frame) in `mode` until arrived, facing the way it flies (unless a command then
        gives a heading)."""
        self.target[row] = point
        self.mode[row] = mode
        self.until[row] = Until.ARRIVED
        self.yaw_target[row] = np.nan

    def hold(self, row: int) -> None:
        """Hold where it is."""
        self.target[row] = self.position[row]
        self.mode[row] = Mode.HOLD
        self.until[row] = Until.NOTHING

    def land_at(self, row: int, xy: np.ndarray) -> None:
        """Descend to the ground under `xy` (world frame) until grounded."""
        self.target[row] = (xy[0], xy[1], 0.0)
        self.mode[row] = Mode.LAND if self.armed[row] else Mode.IDLE
        self.until[row] = Until.GROUNDED

    def fly_velocity(self, row: int, v: np.ndarray) -> None:
        """Fly the velocity `v` (world frame, m/s) until told otherwise."""
        self.mode[row] = Mode.VELOCITY
        self.velocity_target[row] = v
        self.until[row] = Until.NOTHING

    def disarm(self, row: int, reason: int) -> None:
        """Motors stopped (DISARMED_BY_* `reason`): nothing running, no leg of any command left."""
        self.armed[row] = False
        self.disarmed_by[row] = reason
        self.mode[row] = Mode.IDLE
        self.until[row] = Until.NOTHING
        self.phase[row] = Phase.NONE
