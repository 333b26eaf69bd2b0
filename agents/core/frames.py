"""Positions in commands, in the world frame: MAVLink's geodetic frames, altitudes above home or the ground.

Positions in commands are geodetic as in MAVLink (latitude, longitude in degrees, altitude
in metres AMSL, or relative to home in the *_RELATIVE_ALT frames, or above the ground in the
*_TERRAIN_ALT frames); UTSim's scripted plan gives its own in WORLD_FRAME metres. The
conversions go through :mod:`utsim.geo` about the scenario's origin.
"""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import common as mav

from agents.core.cmd import WORLD_FRAME, Cmd, finite
from agents.core.nav import Mode, Nav
from agents.core.params import Params
from utsim import geo
from utsim.geo import GeoOrigin

RELATIVE_FRAMES = (mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
TERRAIN_FRAMES = (mav.MAV_FRAME_GLOBAL_TERRAIN_ALT, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)


class Frames:
    """The world-frame points of N UAVs' commands (their homes and targets in `nav`, about `origin`)."""

    def __init__(self, nav: Nav, params: Params, origin: GeoOrigin) -> None:
        self.nav = nav
        self.params = params
        self.origin = origin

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
        """The altitude AMSL of world z."""
        return float(self.origin.alt_m + z)

    def home_at(self, row: int, cmd: Cmd) -> bool:
        """DO_SET_HOME: here (param1 1) or at cmd's latitude, longitude and altitude AMSL; False if not given."""
        nav = self.nav
        if cmd.p1 == 1.0:
            nav.home[row] = nav.position[row]
            return True
        if not (finite(cmd.x) and finite(cmd.y) and finite(cmd.z)):
            return False
        nav.home[row] = geo.geodetic_to_enu(self.origin, np.float64(cmd.x), np.float64(cmd.y), np.float64(cmd.z))
        return True
