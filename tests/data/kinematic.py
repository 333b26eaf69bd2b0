"""A vehicle model plug-in for the tests: each flying UAV moves at its velocity setpoint at once (no inertia)."""

import numpy as np

from utsim.messages import AIRBORNE
from world.flight import Path


class Kinematic:
    def __init__(self, fleet, step_s, wind, scale=1.0):
        self.fleet, self.step_s, self.scale = fleet, step_s, float(scale)

    def fly(self, substeps):
        f = self.fleet
        moving = f.flying
        path = np.empty((substeps + 1, f.size, 3))
        path[0] = f.position
        v = np.where(moving[:, None], f.setpoint_mps * self.scale, 0.0)
        for s in range(substeps):
            f.position[:] = f.position + v * self.step_s
            f.position[:, 2] = np.maximum(f.position[:, 2], 0.0)
            path[s + 1] = f.position
        f.velocity[:] = v
        up = f.position[:, 2] > 0.0
        f.status[:] = np.where(moving, np.where(up, f.status | AIRBORNE, f.status & ~np.uint32(AIRBORNE)), f.status)
        f.thrust_mean_n = np.zeros((f.size, 3))
        return Path(path, np.zeros((substeps, f.size)), moving)


class NoFly:
    def __init__(self, fleet, step_s, wind):
        pass
