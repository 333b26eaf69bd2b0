"""The vehicle's inner loop: the velocity setpoint in, thrust out, for every UAV at every physics step.

The autopilots in the agents (navigator and commander, as PX4's) send one velocity
setpoint per UAV per control period; this controller (PX4's velocity controller, the
part of a vehicle that runs fastest) turns it into thrust at every physics step.
The world integrates each UAV as a point mass (semi-implicit Euler, step dt)::

    a = F / m + (0, 0, -g) - (drag / m) v

so the controller asks for the acceleration ``kp (v_des - v) + ki ∫(v_des - v) dt
- kd dv/dt`` and adds what the world takes away, gravity and drag::

    F = m (a_cmd + (0, 0, g)) + drag v

then clips the thrust vector to the UAV's max_thrust_n, vertical support first
(:func:`clip_thrust`). The integral only grows in rows that are not clipped and near
their setpoint. Rows whose motors are off (unpowered, disarmed, idle, collided, lost)
get zero thrust and their PID memory is cleared. world.flight runs this and the point
mass together, compiled, for every step of a control period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from numba import njit


@dataclass(frozen=True)
class ControlGains:
    """Velocity PID gains, the same for every UAV (they act on acceleration, so on any mass)."""

    kp_per_s: float = 4.0
    """Proportional gain: m/s² of acceleration per m/s of velocity error."""
    ki_per_s2: float = 0.5
    """Integral gain: m/s² per (m/s · s) of accumulated velocity error; absorbs steady
    disturbances the feed-forward does not know (wind, a wrong mass)."""
    kd: float = 0.0
    """Derivative gain on the measured acceleration (dimensionless). A point mass with
    measured velocity needs none; kept for plant models that lag."""
    integral_band_mps: float = 0.2
    """The integral only accumulates while |velocity error| is below this (no wind-up
    while accelerating to cruise speed or braking)."""
    integral_limit_mps: float = 2.0
    """Bound on each component of the integral, m/s · s."""


@njit(cache=True)
def clip_thrust(fx: float, fy: float, fz: float, max_n: float) -> tuple[float, float, float, bool]:
    """The thrust (fx, fy, fz) newtons cut to norm `max_n`, vertical first; and whether it was cut.

    The vertical part is clipped to [0, max]; the horizontal part gets what is left of the norm.
    """
    vertical = min(max(fz, 0.0), max_n)
    clipped = vertical != fz
    budget = math.sqrt(max(max_n * max_n - vertical * vertical, 0.0))
    horizontal = math.hypot(fx, fy)
    if horizontal > budget:
        scale = budget / horizontal
        return fx * scale, fy * scale, vertical, True
    return fx, fy, vertical, clipped
