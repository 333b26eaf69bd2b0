"""The vehicles between two frames: the inner loop and the point mass at every physics step.

One control period is `substeps` physics steps. At each the velocity controller turns the
host's last setpoint into thrust (world.control), the point mass moves in the wind
(world.dynamics), and the heading turns toward its setpoint at the type's yaw rate. The
positions after every physics step are kept as the period's path, so collisions can be
tested along every step of it at once (world.collisions) rather than once per step.
No zenoh, no scene: a test steps this as the world does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from world import dynamics
from world.control import ControlGains, VelocityController
from world.fleet import Fleet, wrap_angle
from world.weather import Wind


@dataclass(frozen=True)
class Path:
    """Where the fleet went during one control period."""

    position: np.ndarray
    """(M + 1, N, 3) metres: at the period's start, then after each of its M physics steps."""
    impact_mps: np.ndarray
    """(M, N) metres per second: the downward speed of a UAV that came down on the ground in that step, else 0."""
    moving: np.ndarray
    """(N,) bool: the UAVs the physics moved (flying at the period's start)."""

    @property
    def steps(self) -> int:
        return int(self.impact_mps.shape[0])


class Flight:
    """The fleet's vehicle model: one `fly` per control period."""

    def __init__(self, fleet: Fleet, step_s: float, wind: Wind | None = None,
                 gains: ControlGains = ControlGains()) -> None:
        self.fleet = fleet
        self.step_s = step_s
        self.wind = wind
        self.controller = VelocityController(fleet, gains)

    def fly(self, substeps: int) -> Path:
        """Advance the fleet by `substeps` physics steps on its current setpoints."""
        f = self.fleet
        n = f.size
        moving = f.flying.copy()
        path = np.empty((substeps + 1, n, 3))
        path[0] = f.position
        impact = np.zeros((substeps, n))
        thrust_sum = np.zeros((n, 3))
        for s in range(substeps):
            pushing = f.pushing
            f.force = self.controller.force(f.setpoint_mps, f.velocity, pushing, self.step_s)
            thrust_sum += f.force
            impact[s] = dynamics.step(f, self.step_s, self.wind.step() if self.wind is not None else None)
            path[s + 1] = f.position
        f.thrust_mean_n = thrust_sum / substeps
        self._turn(f.pushing, substeps * self.step_s)
        return Path(path, impact, moving)

    def _turn(self, turning: np.ndarray, period_s: float) -> None:
        """Headings toward their setpoints, the short way round, at most the type's rate over `period_s`."""
        f = self.fleet
        error = wrap_angle(f.yaw_setpoint_rad - f.yaw_rad)
        limit = f.max_yaw_rate_rps * period_s
        f.yaw_rad = np.where(turning, wrap_angle(f.yaw_rad + np.clip(error, -limit, limit)), f.yaw_rad)
