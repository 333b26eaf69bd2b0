"""Guidance: the velocity each UAV should fly now, toward its current target.

All functions take and return struct-of-arrays: positions and velocities are (N, 3)
float64 arrays in the world frame (x east, y north, z up; metres, m/s), per-UAV
scalars are (N,) arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.core.nav import POSITION_MODES, Mode, Nav
from utsim.spatial import row_norm


@dataclass(frozen=True)
class GuidanceGains:
    """How the desired velocity is shaped."""

    approach_gain_per_s: float = 1.0
    """Near a target the desired speed is gain * distance: the UAV closes the gap
    exponentially (time constant 1/gain seconds) and its force fades to the hover
    force as it arrives. Far away the speed is capped at the cruise speed."""
    land_speed_mps: float = 1.5
    """Descent speed of a landing, far above the ground."""
    land_slowdown_per_s: float = 0.5
    """Below land_speed / slowdown metres the descent speed is slowdown * height."""
    touchdown_speed_mps: float = 0.3
    """The descent never gets slower than this, so a landing always reaches the ground."""


def toward(position: np.ndarray, target: np.ndarray, speed_cap_mps: np.ndarray,
           gain_per_s: float) -> np.ndarray:
    """(N, 3) desired velocity pointing at `target`, of speed min(cap, gain * distance).

    position, target: (N, 3) metres; speed_cap_mps: (N,) m/s.
    """
    offset = target - position
    distance = row_norm(offset)
    speed = np.minimum(speed_cap_mps, gain_per_s * distance)
    scale = np.divide(speed, distance, out=np.zeros_like(distance), where=distance > 1e-9)
    velocity: np.ndarray = offset * scale[:, None]
    return velocity


def landing(position: np.ndarray, target: np.ndarray, speed_cap_mps: np.ndarray,
            gains: GuidanceGains) -> np.ndarray:
    """(N, 3) desired velocity of a vertical landing above `target`'s x, y.

    Horizontally the UAV holds target x, y; vertically it sinks at land_speed_mps,
    slowing near the ground (z = 0) down to touchdown_speed_mps.
    """
    flat = position.copy()
    flat[:, 2] = 0.0
    aim = target.copy()
    aim[:, 2] = 0.0
    velocity = toward(flat, aim, speed_cap_mps, gains.approach_gain_per_s)
    height = np.maximum(position[:, 2], 0.0)
    sink = np.clip(gains.land_slowdown_per_s * height, gains.touchdown_speed_mps, gains.land_speed_mps)
    velocity[:, 2] = -sink
    return velocity


ORBIT_ACCEPT_M = 2.0
"""An orbiting UAV farther than this from its circle first flies to it (PX4's orbit acceptance radius)."""
ORBIT_ALT_ACCEPT_M = 0.8
"""... or farther than this from its altitude (PX4's NAV_MC_ALT_RAD)."""
FACE_CENTER, KEEP_FIRST, FACE_ALONG = 0, 1, 3
"""ORBIT_YAW_BEHAVIOUR values whose heading guidance sets (the others leave the heading as it is)."""


def orbiting(position: np.ndarray, center: np.ndarray, radius_m: np.ndarray, speed_mps: np.ndarray,
             cruise_mps: np.ndarray, yaw_mode: np.ndarray, first_rad: np.ndarray,
             gain_per_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) desired velocity and (K,) heading (NaN: keep the one set) of K UAVs orbiting `center` (K, 3).

    As PX4's FlightTaskOrbit: off the circle a UAV flies to its nearest point at cruise speed, facing the
    centre; on it, it flies along it at `speed_mps`, clockwise seen from above where `radius_m` is positive,
    pulled back onto the radius by the radial error (1/s), holding the centre's altitude, and faces as
    `yaw_mode` says (KEEP_FIRST: `first_rad`, its heading when the orbit was commanded).
    """
    rel = position[:, :2] - center[:, :2]
    distance = np.hypot(rel[:, 0], rel[:, 1])
    unit = np.divide(rel, distance[:, None], out=np.tile([1.0, 0.0], (len(rel), 1)), where=distance[:, None] > 1e-6)
    radius = np.abs(radius_m)
    error = radius - distance
    nearest = center.copy()
    nearest[:, :2] += unit * radius[:, None]
    velocity = toward(position, nearest, cruise_mps, gain_per_s)
    tangent = np.stack([unit[:, 1], -unit[:, 0]], axis=1) * (speed_mps * np.sign(radius_m))[:, None]
    on = (np.abs(error) <= ORBIT_ACCEPT_M) & (np.abs(position[:, 2] - center[:, 2]) <= ORBIT_ALT_ACCEPT_M)
    velocity[on, :2] = tangent[on] + error[on, None] * unit[on]
    velocity[on, 2] = np.clip(gain_per_s * (center[on, 2] - position[on, 2]), -cruise_mps[on], cruise_mps[on])
    face = np.arctan2(-rel[:, 1], -rel[:, 0])
    along = np.arctan2(tangent[:, 1], tangent[:, 0])
    held = np.where(yaw_mode == KEEP_FIRST, first_rad, np.nan)
    yaw = np.where(~on | (yaw_mode == FACE_CENTER), face, np.where(yaw_mode == FACE_ALONG, along, held))
    return velocity, yaw


FACE_TRAVEL_MPS = 0.5
"""Above this horizontal speed setpoint, a UAV without a heading of its own faces where it flies."""


def heading(desired_mps: np.ndarray, target_rad: np.ndarray, yaw_rad: np.ndarray) -> np.ndarray:
    """(N,) radians: the heading setpoint, counterclockwise from east.

    `target_rad` (N,): a heading commanded (by a ground station or the plan), NaN where none is:
    those UAVs face the direction of their horizontal velocity setpoint `desired_mps` (N, 3), as
    PX4 multicopters do toward a waypoint, and keep their heading `yaw_rad` (N,) when slower.
    """
    speed = np.hypot(desired_mps[:, 0], desired_mps[:, 1])
    travel = np.where(speed > FACE_TRAVEL_MPS, np.arctan2(desired_mps[:, 1], desired_mps[:, 0]), yaw_rad)
    out: np.ndarray = np.where(np.isnan(target_rad), travel, target_rad)
    return out


_STEERED = np.isin(np.arange(len(Mode)), POSITION_MODES)
"""By mode value: whether guidance steers toward the target (POSITION_MODES)."""


def desired_velocity(nav: Nav, position: np.ndarray, velocity: np.ndarray, lead_s: float,
                     gains: GuidanceGains) -> np.ndarray:
    """(N, 3) m/s: what guidance asks of each UAV in its mode (zero when idle), from its (N, 3) observed position
    and velocity. The setpoint is held for the whole control period: it steers from where the UAV will be
    `lead_s` on (half-way through the period, beyond the one physics step every setpoint is held), so a longer
    period neither lags nor hurries."""
    ahead = position + velocity * lead_s
    desired = toward(ahead, nav.target, nav.cruise_mps, gains.approach_gain_per_s)
    land = nav.mode == Mode.LAND
    if land.any():
        desired[land] = landing(ahead[land], nav.target[land], nav.fleet.max_speed_mps[land], gains)
    flown = nav.mode == Mode.VELOCITY
    if flown.any():
        desired[flown] = nav.velocity_target[flown]
    orbit = nav.mode == Mode.ORBIT
    if orbit.any():
        desired[orbit], yaw = orbiting(ahead[orbit], nav.orbit_center[orbit], nav.orbit_radius_m[orbit],
                                       nav.orbit_speed_mps[orbit], nav.cruise_mps[orbit], nav.orbit_yaw[orbit],
                                       nav.orbit_heading[orbit], gains.approach_gain_per_s)
        nav.yaw_target[orbit] = np.where(np.isnan(yaw), nav.yaw_target[orbit], yaw)
    desired[~_STEERED[nav.mode] & ~land & ~flown & ~orbit] = 0.0
    return desired
