"""Point-mass UAV flight dynamics, vectorized over the fleet.

a = F / m + g - (c / m) (v - w), w the wind, semi-implicit Euler (velocity first, then position), with
the ground at z = 0: a UAV that reaches it stops there, rests while its thrust does
not lift it, and is reported not airborne.
"""

from __future__ import annotations

import numpy as np

from utsim.messages import AIRBORNE, POWERED
from utsim.scenario.model import GRAVITY_MPS2
from world.fleet import Fleet

GROUND_Z_M = 0.0


def step(fleet: Fleet, dt_s: float, wind_mps: np.ndarray | None = None) -> np.ndarray:
    """Advance every flying UAV by `dt_s` in the wind `wind_mps` ((3,) or (N, 3) m/s; None: still air).

    Returns (N,) metres per second: the downward speed of each UAV that came down on the
    ground this step, 0 for the others.
    UAVs without power get no thrust whatever was commanded.
    """
    moving = fleet.flying
    thrust = np.where((fleet.status & POWERED)[:, None] != 0, fleet.force, 0.0)
    airspeed = fleet.velocity if wind_mps is None else fleet.velocity - wind_mps
    accel = thrust / fleet.mass_kg[:, None] - (fleet.drag_n_per_mps / fleet.mass_kg)[:, None] * airspeed
    accel[:, 2] -= GRAVITY_MPS2
    velocity = fleet.velocity + accel * dt_s
    position = fleet.position + velocity * dt_s

    below = moving & (position[:, 2] <= GROUND_Z_M)
    touched = below & ((fleet.status & AIRBORNE) != 0)
    impact_mps = np.where(touched, np.maximum(-velocity[:, 2], 0.0), 0.0)
    if below.any():
        position[below, 2] = GROUND_Z_M
        velocity[below] = np.where(velocity[below, 2:3] < 0.0, 0.0, velocity[below])
    np.copyto(fleet.position, position, where=moving[:, None])
    np.copyto(fleet.velocity, velocity, where=moving[:, None])

    airborne = fleet.position[:, 2] > GROUND_Z_M
    fleet.status[:] = np.where(moving, np.where(airborne, fleet.status | AIRBORNE, fleet.status & ~np.uint32(AIRBORNE)),
                               fleet.status)
    return impact_mps
