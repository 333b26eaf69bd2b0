"""The world's vectorized vehicles fly as a plain per-UAV implementation of the same equations does.

The world's inner loop (the velocity controller and its thrust limit, world.control), its
point mass and its heading turn work on whole fleets, compiled, several physics steps per
control period (world.flight). Here they fly a small mixed fleet through changing velocity
and heading setpoints (climbs, turns, descents onto the ground), and a reference written one
UAV at a time in plain Python floats, straight from the documented equations, flies the
same; after every control period, every UAV must be where the reference says.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from utsim.messages import AIRBORNE, MOTORS, POWERED
from utsim.scenario import Uav, UavType
from utsim.scenario.generate import random_scenario
from utsim.scenario.values import GRAVITY_MPS2, Source
from world.control import ControlGains
from world.fleet import Fleet as WorldFleet
from world.flight import Flight

DT_S = 0.02
SUBSTEPS = 5
"""Physics steps per control period (0.1 s)."""
TYPES = (UavType(), UavType(name="heavy", mass_kg=4.0, drag_n_per_mps=0.8, max_thrust_per_weight=1.6,
                           max_yaw_rate_dps=30.0),
         UavType(name="light", mass_kg=0.6, drag_n_per_mps=0.1, max_thrust_per_weight=3.0, max_yaw_rate_dps=200.0))


class ReferenceUav:
    """One UAV: the velocity PID of world/control.py and the point mass of world/flight.py, in floats."""

    def __init__(self, kind: UavType, position: tuple[float, float, float], gains: ControlGains) -> None:
        self.m, self.c, self.max_thrust = kind.mass_kg, kind.drag_n_per_mps, kind.max_thrust_n
        self.yaw_rate = math.radians(kind.max_yaw_rate_dps)
        self.p = list(position)
        self.v = [0.0, 0.0, 0.0]
        self.yaw = math.pi / 2  # Unity yaw 0: facing north
        self.integral = [0.0, 0.0, 0.0]
        self.g = gains

    def thrust(self, desired: list[float]) -> list[float]:
        """F = m (kp e + ki integral + (0, 0, g)) + c v, clipped: vertical first, then the horizontal budget."""
        g = self.g
        error = [desired[k] - self.v[k] for k in range(3)]
        accel = [g.kp_per_s * error[k] + g.ki_per_s2 * self.integral[k] for k in range(3)]
        accel[2] += GRAVITY_MPS2
        f = [self.m * accel[k] + self.c * self.v[k] for k in range(3)]
        vertical = min(max(f[2], 0.0), self.max_thrust)
        clipped = vertical != f[2]
        budget = math.sqrt(max(self.max_thrust ** 2 - vertical ** 2, 0.0))
        horizontal = math.hypot(f[0], f[1])
        if horizontal > budget:
            clipped = True
            f[0], f[1] = f[0] * (budget / horizontal), f[1] * (budget / horizontal)
        f[2] = vertical
        for k in range(3):  # conditional integration: not saturated, near the set point
            if not clipped and abs(error[k]) < g.integral_band_mps:
                self.integral[k] = min(max(self.integral[k] + error[k] * DT_S, -g.integral_limit_mps),
                                       g.integral_limit_mps)
        return f

    def fly(self, f: list[float]) -> None:
        """a = F / m - (c / m) v - (0, 0, g), semi-implicit Euler; the ground stops a descent at z = 0."""
        a = [f[k] / self.m - (self.c / self.m) * self.v[k] for k in range(3)]
        a[2] -= GRAVITY_MPS2
        v = [self.v[k] + a[k] * DT_S for k in range(3)]
        p = [self.p[k] + v[k] * DT_S for k in range(3)]
        if p[2] <= 0.0:
            p[2] = 0.0
            if v[2] < 0.0:
                v = [0.0, 0.0, 0.0]
        self.p, self.v = p, v

    def turn(self, target: float, period_s: float) -> None:
        """Toward `target` the short way round, at most the type's yaw rate over the period."""
        error = math.remainder(target - self.yaw, 2 * math.pi)
        step = max(-self.yaw_rate * period_s, min(self.yaw_rate * period_s, error))
        self.yaw = math.remainder(self.yaw + step, 2 * math.pi)


def test_the_vectorized_flight_loop_matches_a_per_uav_reference() -> None:
    rng = np.random.default_rng(5)
    n = 9
    uavs = [Uav(i + 1, f"uav {i + 1}", TYPES[i % 3], (float(10 * i), 0.0, 0.0 if i % 2 else 20.0), (0.0, 0.0, 0.0),
                (), Source("reference", None)) for i in range(n)]
    gains = ControlGains()
    world = WorldFleet.from_scenario(replace(random_scenario(n), uavs=tuple(uavs)))
    flight = Flight(world, DT_S, gains=gains)
    reference = [ReferenceUav(u.type, u.position, gains) for u in uavs]
    desired = np.zeros((n, 3))
    heading = np.zeros(n)
    was_up = (world.status & AIRBORNE) != 0
    landings = takeoffs = 0
    for tick in range(120):
        if tick % 10 == 0:  # new setpoints each second: climbs, turns and descents to the ground
            desired = rng.uniform(-6, 6, (n, 3))
            desired[:, 2] = rng.choice([-3.0, 0.0, 2.5], n)
            heading = rng.uniform(-4, 4, n)  # also beyond -pi..pi: the vehicle takes it modulo a turn
        world.apply_commands(np.arange(n), desired, heading, np.full(n, POWERED | MOTORS, np.uint32),
                             np.ones(n, np.float32))
        flight.fly(SUBSTEPS)
        for row, uav in enumerate(reference):
            for _ in range(SUBSTEPS):
                uav.fly(uav.thrust(desired[row].tolist()))
            uav.turn(float(heading[row]), SUBSTEPS * DT_S)
        np.testing.assert_allclose(world.position, [u.p for u in reference], rtol=0, atol=1e-9,
                                   err_msg=f"tick {tick}")
        np.testing.assert_allclose(world.velocity, [u.v for u in reference], rtol=0, atol=1e-9,
                                   err_msg=f"tick {tick}")
        turned = np.remainder(world.yaw_rad - [u.yaw for u in reference] + np.pi, 2 * np.pi) - np.pi  # -pi is pi
        np.testing.assert_allclose(turned, 0.0, rtol=0, atol=1e-9, err_msg=f"tick {tick}")
        up = (world.status & AIRBORNE) != 0
        np.testing.assert_array_equal(up, [u.p[2] > 0.0 for u in reference])
        landings += int((was_up & ~up).sum())
        takeoffs += int((~was_up & up).sum())
        was_up = up
    assert landings and takeoffs  # the run did bring UAVs down onto the ground and up from it
