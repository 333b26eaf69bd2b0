"""Battery state of charge of N UAVs.

A powered UAV draws its type's hover power scaled by how hard it pushes::

    power_w = hover_power_w * |thrust| / (m g)

so a control period of dt seconds removes ``power_w * dt / 3600 / battery_wh`` of charge,
|thrust| being the mean thrust the world reports for that period.
Nothing happens at zero charge yet beyond reporting it.
"""

from __future__ import annotations

import numpy as np

from agents.core.airframes import Airframes
from utsim.spatial import row_norm


class Battery:
    """(N,) state of charge, 0..1, one row per UAV of `fleet`."""

    def __init__(self, fleet: Airframes, charge: np.ndarray | None = None) -> None:
        self.fleet = fleet
        self.charge = np.ones(fleet.size) if charge is None else np.clip(charge, 0.0, 1.0).astype(float)
        """(N,) float64 state of charge, 0..1."""

    def drain(self, force_n: np.ndarray, powered: np.ndarray, dt_s: float) -> np.ndarray:
        """Take one tick of consumption; returns the (N,) charge afterwards.

        force_n: (N, 3) thrust, newtons; powered: (N,) bool; dt_s: seconds.
        """
        fleet = self.fleet
        power_w = fleet.hover_power_w * row_norm(force_n) / fleet.weight_n
        used = np.divide(power_w * dt_s / 3600.0, fleet.battery_wh, out=np.zeros_like(power_w),
                         where=fleet.battery_wh > 0)
        self.charge = np.where(powered, np.maximum(self.charge - used, 0.0), self.charge)
        return self.charge
