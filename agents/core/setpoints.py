"""Offboard setpoints: the velocity or position a ground station streams (or the plan's setHeading sets).

A ground station's setpoints (SET_POSITION_TARGET_*) must follow each other within
COM_OF_LOSS_T, or the offboard loss failsafe acts (agents.safety.offboard); the plan's
setHeading is flown until the next command and is never lost.
"""

from __future__ import annotations

import numpy as np

from agents.core.cmd import NEVER_NS
from agents.core.nav import OFFBOARD_MODE, Mode, Nav, Until
from agents.core.params import Params


class Setpoints:
    """The last offboard setpoint of N UAVs and when it came."""

    def __init__(self, nav: Nav, params: Params) -> None:
        self.nav = nav
        self.params = params
        self.velocity = np.full((nav.size, 3), np.nan)
        """(N, 3) the last offboard velocity setpoint, m/s world frame (NaN: none, or a position came last)."""
        self.at_ns = np.full(nav.size, NEVER_NS, dtype=np.int64)
        """(N,) sim time of the last offboard setpoint, velocity or position (NEVER_NS: none)."""
        self.planned = np.zeros(nav.size, dtype=bool)
        """(N,) the last setpoint is the plan's setHeading, flown until the next command; False: a ground
        station's (or none), of a stream that must go on (COM_OF_LOSS_T)."""

    def set_velocity(self, row: int, velocity_enu: np.ndarray, planned: bool = False) -> bool:
        """An offboard velocity setpoint (world frame, m/s), flown while in OFFBOARD mode; False if not finite.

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
        self.velocity[row] = v
        self._received(row, planned)
        if nav.flight_mode[row] == OFFBOARD_MODE and nav.armed[row]:
            nav.fly_velocity(row, v)
        return True

    def set_position(self, row: int, position: np.ndarray) -> bool:
        """A ground station's offboard position setpoint (world frame); False when it cannot be flown."""
        nav = self.nav
        if not np.isfinite(position).all() or not (0.0 <= position[2] <= nav.fleet.max_elevation_m[row]):
            return False
        self.velocity[row] = np.nan
        self._received(row, False)
        if nav.flight_mode[row] == OFFBOARD_MODE and nav.armed[row]:
            nav.target[row] = position
            nav.mode[row] = Mode.MOVE
            nav.until[row] = Until.NOTHING
        return True

    def stale(self, rows: np.ndarray | int) -> np.ndarray:
        """Whether each of `rows`' last offboard setpoint is COM_OF_LOSS_T old or older (no stream, for PX4)."""
        timeout_ns = np.round(self.params.column("COM_OF_LOSS_T")[rows] * 1e9).astype(np.int64)
        return np.asarray(self.nav.now_ns - self.at_ns[rows] >= timeout_ns)

    def fly_last(self, row: int) -> None:
        """Entering OFFBOARD armed: fly the last velocity setpoint, or hold if the last was a position (held until
        the next one)."""
        if np.isfinite(self.velocity[row]).all():
            self.nav.fly_velocity(row, self.velocity[row])
        else:
            self.nav.hold(row)

    def _received(self, row: int, planned: bool) -> None:
        self.at_ns[row] = self.nav.now_ns
        self.planned[row] = planned
