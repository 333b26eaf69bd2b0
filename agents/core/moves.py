"""The commands that move a UAV: take off, land, return, reposition, orbit, change speed, loiter, set home.

Each answers a MAV_RESULT and sets the row's navigation state (agents.core.nav); the
command handler (agents.core.commands) chooses them by MAV_CMD and says which flight mode
to show through `show` (a mission's legs show MISSION instead).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import common as mav

from agents.core.cmd import ACCEPTED, DENIED, Cmd, finite
from agents.core.frames import Frames
from agents.core.nav import HOLD_MODE, LAND_MODE, ORBIT_MODE, RTL_MODE, TAKEOFF_MODE, Mode, Nav, Phase, Until
from agents.core.params import Params

log = logging.getLogger(__name__)


class Moves:
    """The moving commands of N UAVs."""

    def __init__(self, nav: Nav, params: Params, frames: Frames, show: Callable[[int, int], None]) -> None:
        self.nav = nav
        self.params = params
        self.frames = frames
        self.show = show
        """show(row, custom_mode): report the flight mode a command flies."""
        self.takeoff_z = np.full(nav.size, np.nan)
        """(N,) world z of a takeoff accepted while disarmed, flown once armed (NaN: MIS_TAKEOFF_ALT)."""

    # --- take off, land, return --------------------------------------------------------------

    def takeoff(self, row: int, cmd: Cmd) -> int:
        nav = self.nav
        z = self.frames.altitude_z(row, cmd.z, cmd.frame) if finite(cmd.z) else float("nan")
        if nav.armed[row]:
            return self.climb(row, z)
        # As PX4's commander: on the ground, Takeoff mode may be chosen disarmed and is flown once armed
        # (QGroundControl's Takeoff sends NAV_TAKEOFF, then arms when it is accepted).
        if not nav.powered[row] or nav.collided[row] or nav.airborne[row]:
            return DENIED
        ground = float(nav.position[row, 2])  # home once armed
        if not 0.0 <= self._takeoff_z(row, z, ground, ground) <= nav.fleet.max_elevation_m[row]:
            return DENIED
        self.takeoff_z[row] = z
        self.show(row, TAKEOFF_MODE)
        return ACCEPTED

    def chosen_takeoff(self, row: int) -> int:
        """Armed on the ground in Takeoff mode: fly the takeoff chosen while disarmed."""
        z, self.takeoff_z[row] = float(self.takeoff_z[row]), np.nan
        return self.climb(row, z)

    def climb(self, row: int, z: float) -> int:
        """Armed: take off (or climb) to world `z`. As PX4's navigator: no altitude, or one not above the
        UAV (MAVProxy's `takeoff 6` means 6 m up, not 6 m AMSL), takes off to MIS_TAKEOFF_ALT above home."""
        nav = self.nav
        here = nav.position[row]
        z = self._takeoff_z(row, z, float(here[2]), float(nav.home[row, 2]))
        if not 0.0 <= z <= nav.fleet.max_elevation_m[row]:
            return DENIED
        nav.go(row, np.array([here[0], here[1], max(z, here[2])]), Mode.TAKEOFF)
        self.show(row, TAKEOFF_MODE)
        return ACCEPTED

    def _takeoff_z(self, row: int, z: float, here_z: float, home_z: float) -> float:
        """The takeoff's world z: `z` if above the UAV, else MIS_TAKEOFF_ALT above home."""
        return z if z > here_z else home_z + self.params.get(row, "MIS_TAKEOFF_ALT")

    def land(self, row: int, cmd: Cmd) -> int:
        nav = self.nav
        if not nav.powered[row]:
            return DENIED
        xy = self.frames.world_point(row, Cmd(cmd.command, x=cmd.x, y=cmd.y, frame=cmd.frame))[:2] \
            if finite(cmd.x) else nav.position[row, :2]
        if not nav.airborne[row]:
            xy = nav.position[row, :2]
        nav.land_at(row, xy)
        nav.phase[row] = Phase.NONE
        self.show(row, LAND_MODE)
        return ACCEPTED

    def rtl(self, row: int, cmd: Cmd) -> int:
        nav = self.nav
        if not nav.armed[row] or not nav.airborne[row]:
            return DENIED
        return self.return_home(row)

    def return_home(self, row: int) -> int:
        """Climb to RTL_RETURN_ALT above home (or stay higher), fly over home, land there (the next legs come
        from `leg_done`)."""
        nav = self.nav
        top = float(nav.fleet.max_elevation_m[row])
        z = min(max(float(nav.position[row, 2]), float(nav.home[row, 2]) + self.params.get(row, "RTL_RETURN_ALT")), top)
        here = nav.position[row]
        nav.go(row, np.array([here[0], here[1], z]), Mode.MOVE)
        nav.phase[row] = Phase.RTL_CLIMB
        self.show(row, RTL_MODE)
        return ACCEPTED

    def leg_done(self, row: int) -> bool:
        """A return's leg ended: fly its next (True), or it was none of a return's (False)."""
        nav = self.nav
        phase = Phase(nav.phase[row])
        if phase == Phase.RTL_CLIMB:
            nav.phase[row] = Phase.RTL_RETURN
            nav.go(row, np.array([nav.home[row, 0], nav.home[row, 1], nav.target[row, 2]]), Mode.MOVE)
            return True
        if phase == Phase.RTL_RETURN:
            nav.phase[row] = Phase.RTL_LAND
            nav.land_at(row, nav.home[row, :2])
            return True
        return False

    # --- where and how fast ------------------------------------------------------------------

    def reposition(self, row: int, cmd: Cmd) -> int:
        nav = self.nav
        if not nav.armed[row]:
            return DENIED
        if not (finite(cmd.x) or finite(cmd.y) or finite(cmd.z)):
            point = self.frames.stop_point(row)  # QGroundControl's Pause: every field NaN
        else:
            point = self.frames.world_point(row, cmd)
        if not 0.0 <= point[2] <= nav.fleet.max_elevation_m[row]:
            return DENIED
        if finite(cmd.p1) and cmd.p1 > 0:
            nav.cruise_mps[row] = min(cmd.p1, nav.fleet.max_speed_mps[row])
        nav.go(row, point, Mode.MOVE)
        if finite(cmd.p4):  # a heading, radians clockwise from north, as PX4 reads param 4 (NaN: face the way)
            nav.yaw_target[row] = math.pi / 2 - cmd.p4
        nav.phase[row] = Phase.NONE
        self.show(row, HOLD_MODE)
        return ACCEPTED

    def orbit(self, row: int, cmd: Cmd) -> int:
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
            center[:2] = self.frames.world_point(row, Cmd(cmd.command, x=cmd.x, y=cmd.y, frame=cmd.frame))[:2]
        if finite(cmd.z):  # AMSL in any frame, as PX4's Orbit reads it (MAVSDK sends its AMSL altitude in
            center[2] = self.frames.altitude_z(row, cmd.z, mav.MAV_FRAME_GLOBAL)  # MAV_FRAME_GLOBAL_RELATIVE_ALT)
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
        self.show(row, ORBIT_MODE)
        return ACCEPTED

    def change_speed(self, row: int, cmd: Cmd) -> int:
        speed = cmd.p2
        if not finite(speed) or speed < 0:  # -1: no change
            return ACCEPTED
        cap = float(self.nav.fleet.max_speed_mps[row])
        if speed > cap:
            log.warning("uav %d: speed %.1f m/s above its max, flying %.1f m/s", int(self.nav.fleet.ids[row]),
                        speed, cap)
        self.nav.cruise_mps[row] = min(speed, cap)
        return ACCEPTED

    def loiter_time(self, row: int, cmd: Cmd) -> int:
        seconds = cmd.p1 if finite(cmd.p1) else 0.0
        if seconds < 0:
            return DENIED
        self.nav.until[row] = Until.TIME
        self.nav.wait_until_ns[row] = self.nav.now_ns + int(round(seconds * 1e9))
        return ACCEPTED

    def set_home(self, row: int, cmd: Cmd) -> int:
        return ACCEPTED if self.frames.home_at(row, cmd) else DENIED
