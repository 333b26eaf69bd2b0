"""`none`: no sense-and-avoid (the paper's third scenario: UAVs whose paths cross collide)."""

from __future__ import annotations

import numpy as np

from agents.avoidance.protocol import Situation


class NoAvoidance:
    """Always a zero correction."""

    rate_hz = 1.0

    def __call__(self, situation: Situation) -> np.ndarray:
        return np.zeros((situation.own.size, 3))
