"""The vehicle's inner loop: the velocity setpoint in, thrust out, for all UAVs at once, every physics step.

The autopilots in the agents (navigator and commander, as PX4's) send one velocity
setpoint per UAV per control period; this controller (PX4's velocity controller, the
part of a vehicle that runs fastest) turns it into thrust at every physics step.
The world integrates each UAV as a point mass (semi-implicit Euler, step dt)::

    a = F / m + (0, 0, -g) - (drag / m) v

so the controller asks for the acceleration ``kp (v_des - v) + ki ∫(v_des - v) dt
- kd dv/dt`` and adds what the world takes away, gravity and drag::

    F = m (a_cmd + (0, 0, g)) + drag v

then clips the thrust vector to the UAV's max_thrust_n, vertical support first.
Rows whose motors are off (unpowered, disarmed, idle, collided, lost) get zero force and
their PID memory is cleared.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from utsim.scenario.model import GRAVITY_MPS2
from world.fleet import Fleet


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


def clip_thrust(force: np.ndarray, max_thrust_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Clip (N, 3) thrust vectors to norm max_thrust_n (N,), vertical component first.

    The vertical part is clipped to [0, max]; the horizontal part gets what is left
    of the norm. Returns the clipped force and an (N,) bool mask of the rows clipped.
    """
    out = force.copy()
    vertical = np.clip(out[:, 2], 0.0, max_thrust_n)
    clipped = vertical != out[:, 2]
    out[:, 2] = vertical
    budget = np.sqrt(np.maximum(max_thrust_n**2 - vertical**2, 0.0))
    horizontal = np.hypot(out[:, 0], out[:, 1])
    over = horizontal > budget
    if over.any():
        scale = np.divide(budget, horizontal, out=np.ones_like(horizontal), where=over)
        out[:, :2] *= scale[:, None]
    return out, clipped | over


class VelocityController:
    """A vectorized velocity PID with gravity and drag feed-forward, for N UAVs."""

    def __init__(self, fleet: Fleet, gains: ControlGains = ControlGains()) -> None:
        self.fleet = fleet
        self.gains = gains
        n = fleet.size
        self.integral = np.zeros((n, 3))
        """(N, 3) accumulated velocity error, m/s · s."""
        self.last_velocity = np.zeros((n, 3))
        """(N, 3) velocity at the previous physics step, m/s (for the derivative term)."""
        self.warm = np.zeros(n, dtype=bool)
        """(N,) whether last_velocity holds a real sample."""

    def force(self, desired_mps: np.ndarray, velocity_mps: np.ndarray, active: np.ndarray,
              dt_s: float) -> np.ndarray:
        """(N, 3) float64 thrust, newtons, world frame; zero where `active` (N,) is False.

        desired_mps, velocity_mps: (N, 3) m/s; dt_s: the physics step, seconds.
        Rows are those of the world's fleet (its mass, drag and thrust limit).
        """
        g = self.gains
        fleet = self.fleet
        error = desired_mps - velocity_mps
        accel = g.kp_per_s * error + g.ki_per_s2 * self.integral
        if g.kd:
            measured = np.where(self.warm[:, None], (velocity_mps - self.last_velocity) / dt_s, 0.0)
            accel -= g.kd * measured
        accel[:, 2] += GRAVITY_MPS2
        wanted = fleet.mass_kg[:, None] * accel + fleet.drag_n_per_mps[:, None] * velocity_mps
        force, clipped = clip_thrust(wanted, fleet.max_thrust_n)
        # Conditional integration: only in rows that fly, are not saturated and are near the set point.
        calm = active & ~clipped
        grow = calm[:, None] & (np.abs(error) < g.integral_band_mps)
        self.integral = np.where(grow, np.clip(self.integral + error * dt_s, -g.integral_limit_mps,
                                               g.integral_limit_mps), self.integral)
        self.integral[~active] = 0.0
        self.last_velocity = velocity_mps.copy()
        self.warm = active.copy()
        force[~active] = 0.0
        return force
