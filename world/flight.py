"""The vehicles between two frames: the inner loop and the point mass at every physics step.

One control period is `substeps` physics steps. At each, the velocity controller turns the
host's last setpoint into thrust (world.control), and the point mass moves in the wind
(semi-implicit Euler, velocity first, then position, in the wind: a = F / m + g - (c / m)(v - w);
the ground at z = 0); at the end of the
period each heading has turned toward its setpoint at the type's yaw rate. The positions
after every physics step are kept as the period's path, so collisions can be tested along
every step of it at once (world.collisions) rather than once per step.

The steps run in one compiled loop over the rows (numba): with numpy, the same steps cost
about 40 array operations each, 1.65 ms a control period at 1,500 UAVs against 0.1 ms
compiled. `tests/test_reference.py` flies it against a per-UAV reference of the equations.
No zenoh, no scene: a test steps this as the world does.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Protocol

import numpy as np
from numba import njit

from utsim import plugins
from utsim.messages import AIRBORNE
from utsim.scenario.model import Scenario
from utsim.scenario.values import GRAVITY_MPS2
from world.control import ControlGains, clip_thrust
from world.fleet import Fleet, wrap_angle
from world.weather import Wind

GROUND_Z_M = 0.0
"""A UAV that reaches it stops there, rests while its thrust does not lift it, and is not airborne."""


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


class VehicleDynamics(Protocol):
    """A fleet's vehicle model, what moves the vehicles between two frames: this module's `Flight` (the inner loop
    and a point mass), or a plug-in (a scenario's `<dynamics name="..."/>`, an entry point of group
    utsim.dynamics, or `<dynamics file="..." class="..."/>`), made as `factory(fleet, step_s, wind, **params)`.

    `fly(substeps)` advances the fleet (world.fleet.Fleet's columns: position, velocity, the AIRBORNE bit of
    status, thrust_mean_n, yaw_rad) by `substeps` physics steps of `step_s` on its setpoints (setpoint_mps,
    yaw_setpoint_rad) for the UAVs it flies (`flying`: powered, motors on, not collided), and returns the
    period's Path, along which the world tests collisions, separation and zones.
    """

    def fly(self, substeps: int) -> Path: ...


def dynamics_of(scenario: Scenario, fleet: Fleet, wind: Wind | None) -> VehicleDynamics:
    """The vehicle model the scenario names (a plug-in's file relative to the scenario's folder), else `Flight`."""
    ref = scenario.dynamics
    if ref is None:
        return Flight(fleet, scenario.step_s, wind)
    folder = FilePath(ref.source.path).parent if ref.source.path else None
    made: VehicleDynamics = plugins.load(ref, plugins.DYNAMICS_GROUP, folder, (fleet, scenario.step_s, wind))
    return made


class Flight:
    """The fleet's vehicle model: one `fly` per control period."""

    def __init__(self, fleet: Fleet, step_s: float, wind: Wind | None = None,
                 gains: ControlGains = ControlGains()) -> None:
        self.fleet = fleet
        self.step_s = step_s
        self.wind = wind
        self.gains = gains
        self.believed_mass_kg = fleet.mass_kg.copy()
        """(N,) kg: the mass the inner loop's feed-forward assumes (the type's; the fleet's is the true one)."""
        n = fleet.size
        self.integral = np.zeros((n, 3))
        """(N, 3) the PID's accumulated velocity error, m/s · s."""
        self.last_velocity = np.zeros((n, 3))
        """(N, 3) velocity at the previous physics step, m/s (for the derivative term)."""
        self.warm = np.zeros(n, dtype=bool)
        """(N,) whether last_velocity holds a real sample."""
        _warm_up()

    def fly(self, substeps: int) -> Path:
        """Advance the fleet by `substeps` physics steps on its current setpoints."""
        f, g = self.fleet, self.gains
        moving = f.flying
        pushing = f.pushing
        airborne = (f.status & AIRBORNE) != 0
        wind = np.zeros((substeps, 3))
        if self.wind is not None:
            for s in range(substeps):
                wind[s] = self.wind.step()
        path = np.empty((substeps + 1, f.size, 3))
        path[0] = f.position
        impact = np.zeros((substeps, f.size))
        thrust = np.zeros((f.size, 3))
        _fly(f.position, f.velocity, f.force, thrust, f.setpoint_mps, self.integral, self.last_velocity, self.warm,
             pushing, moving, airborne, f.mass_kg, self.believed_mass_kg, f.drag_n_per_mps, f.max_thrust_n, wind,
             g.kp_per_s, g.ki_per_s2, g.kd, g.integral_band_mps, g.integral_limit_mps, GRAVITY_MPS2, self.step_s,
             path, impact)
        f.thrust_mean_n = thrust / substeps
        f.status[:] = np.where(moving, np.where(airborne, f.status | AIRBORNE, f.status & ~np.uint32(AIRBORNE)),
                               f.status)
        self._turn(pushing, substeps * self.step_s)
        return Path(path, impact, moving)

    def _turn(self, turning: np.ndarray, period_s: float) -> None:
        """Headings toward their setpoints, the short way round, at most the type's rate over `period_s`."""
        f = self.fleet
        error = wrap_angle(f.yaw_setpoint_rad - f.yaw_rad)
        limit = f.max_yaw_rate_rps * period_s
        f.yaw_rad = np.where(turning, wrap_angle(f.yaw_rad + np.clip(error, -limit, limit)), f.yaw_rad)


def _warm_up() -> None:
    """Compile (or load from numba's cache) the step loop now, not in the first tick: 0.3 to 0.7 s."""
    none3, none, flags = np.zeros((0, 3)), np.zeros(0), np.zeros(0, bool)
    _fly(none3, none3.copy(), none3.copy(), none3.copy(), none3.copy(), none3.copy(), none3.copy(), flags, flags,
         flags, flags.copy(), none, none, none, none, np.zeros((1, 3)), 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.02,
         np.zeros((2, 0, 3)), np.zeros((1, 0)))


@njit(cache=True)
def _fly(p: np.ndarray, v: np.ndarray, force: np.ndarray, thrust_sum: np.ndarray, setpoint: np.ndarray,
         integral: np.ndarray, last_v: np.ndarray, warm: np.ndarray, pushing: np.ndarray, moving: np.ndarray,
         airborne: np.ndarray, mass: np.ndarray, believed_mass: np.ndarray, drag: np.ndarray, max_thrust: np.ndarray,
         wind: np.ndarray, kp: float, ki: float, kd: float, band: float, limit: float, g: float, dt: float,
         path: np.ndarray, impact: np.ndarray) -> None:  # pragma: no cover - compiled
    """Every physics step of a period, row by row: the PID's thrust, then the point mass.

    In place: p, v (N, 3) the state; force (N, 3) the last step's thrust; thrust_sum (N, 3) its sum over
    the steps; integral, last_v, warm the PID's memory; airborne (N,) after each step. Out: path
    (M + 1, N, 3) positions (row 0 given), impact (M, N) landing speeds.
    """
    steps, n = wind.shape[0], p.shape[0]
    for i in range(n):  # the rows are independent within a period: each row's steps in turn, in registers
        px, py, pz = p[i, 0], p[i, 1], p[i, 2]
        if not moving[i]:
            for s in range(steps):
                path[s + 1, i, 0], path[s + 1, i, 1], path[s + 1, i, 2] = px, py, pz
            continue
        vx, vy, vz = v[i, 0], v[i, 1], v[i, 2]
        ix, iy, iz = integral[i, 0], integral[i, 1], integral[i, 2]
        lx, ly, lz = last_v[i, 0], last_v[i, 1], last_v[i, 2]
        was_warm, up = warm[i], airborne[i]
        m, c, true_m, top = believed_mass[i], drag[i], mass[i], max_thrust[i]
        c_m = c / true_m
        sx, sy, sz = setpoint[i, 0], setpoint[i, 1], setpoint[i, 2]
        fx = fy = fz = 0.0
        tx = ty = tz = 0.0
        for s in range(steps):
            if pushing[i]:
                ex, ey, ez = sx - vx, sy - vy, sz - vz
                ax = kp * ex + ki * ix
                ay = kp * ey + ki * iy
                az = kp * ez + ki * iz
                if kd != 0.0 and was_warm:
                    ax -= kd * ((vx - lx) / dt)
                    ay -= kd * ((vy - ly) / dt)
                    az -= kd * ((vz - lz) / dt)
                az += g
                fx, fy, fz, clipped = clip_thrust(m * ax + c * vx, m * ay + c * vy, m * az + c * vz, top)
                if not clipped:  # conditional integration: not saturated, near the setpoint
                    if abs(ex) < band:
                        ix = min(max(ix + ex * dt, -limit), limit)
                    if abs(ey) < band:
                        iy = min(max(iy + ey * dt, -limit), limit)
                    if abs(ez) < band:
                        iz = min(max(iz + ez * dt, -limit), limit)
                lx, ly, lz = vx, vy, vz
                was_warm = True
            else:
                ix = iy = iz = 0.0
                lx, ly, lz = vx, vy, vz
                was_warm = False
            tx += fx
            ty += fy
            tz += fz
            # a = F / m - (c / m)(v - w) - g; semi-implicit Euler: velocity first, then position
            vx = vx + (fx / true_m - c_m * (vx - wind[s, 0])) * dt
            vy = vy + (fy / true_m - c_m * (vy - wind[s, 1])) * dt
            vz = vz + (fz / true_m - c_m * (vz - wind[s, 2]) - g) * dt
            px, py, pz = px + vx * dt, py + vy * dt, pz + vz * dt
            if pz <= GROUND_Z_M:  # it stops on the ground, and rests while its thrust does not lift it
                if up:
                    impact[s, i] = max(-vz, 0.0)
                pz = GROUND_Z_M
                if vz < 0.0:
                    vx = vy = vz = 0.0
            up = pz > GROUND_Z_M
            path[s + 1, i, 0], path[s + 1, i, 1], path[s + 1, i, 2] = px, py, pz
        p[i, 0], p[i, 1], p[i, 2] = px, py, pz
        v[i, 0], v[i, 1], v[i, 2] = vx, vy, vz
        integral[i, 0], integral[i, 1], integral[i, 2] = ix, iy, iz
        last_v[i, 0], last_v[i, 1], last_v[i, 2] = lx, ly, lz
        warm[i], airborne[i] = was_warm, up
        force[i, 0], force[i, 1], force[i, 2] = fx, fy, fz
        thrust_sum[i, 0] += tx
        thrust_sum[i, 1] += ty
        thrust_sum[i, 2] += tz
