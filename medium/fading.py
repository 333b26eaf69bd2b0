"""Fading: the probability that a receiver in range gets a message, by distance.

Models (chosen in the scenario's ``<environment><medium>``):

``disk``
    every receiver within the sender's transmit range R gets the message.
``logDistance``
    log-distance path loss with log-normal shadowing: a message is received when
    ``10 n log10(d / R) + A(d) + X <= 0``, X ~ N(0, sigma) dB, so the transmit range R is
    the distance at which half of the messages get through; n is the path-loss exponent.

Rain adds ``A(d) = a * rain * d / 1000`` dB (a in dB per km per mm/h), which shortens
the range in both models. Draws come from a generator seeded by (run seed, tick): the
same seed gives the same drops.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

SHADOW_SPAN = 3.0
"""Receivers are looked for out to where shadowing lets through 1 in 1,000 (3 sigma)."""


@dataclass(frozen=True)
class Fading:
    model: str = "disk"
    """'disk' or 'logDistance'."""
    path_loss_exponent: float = 2.7
    shadowing_db: float = 4.0
    rain_db_per_km_per_mm_h: float = 0.0
    rain_mm_per_h: float = 0.0

    def margin_db(self, distance_m: np.ndarray, range_m: np.ndarray) -> np.ndarray:
        """(L,) dB by which each link falls short of the median received power (> 0: worse)."""
        d = np.maximum(distance_m, 1e-3)
        loss = 10.0 * self.path_loss_exponent * np.log10(d / np.maximum(range_m, 1e-3))
        return loss + self.rain_db_per_km_per_mm_h * self.rain_mm_per_h * d / 1000.0

    def probability(self, distance_m: np.ndarray, range_m: np.ndarray) -> np.ndarray:
        """(L,) probability that each link gets through."""
        margin = self.margin_db(np.asarray(distance_m, float), np.asarray(range_m, float))
        if self.model == "disk" or self.shadowing_db <= 0:
            return (margin <= 0.0).astype(float)
        return ndtr(-margin / self.shadowing_db)

    @property
    def reach_factor(self) -> float:
        """How far beyond the transmit range a message can get, as a factor of the range."""
        if self.model == "disk" or self.shadowing_db <= 0:
            return 1.0
        return float(10 ** (SHADOW_SPAN * self.shadowing_db / (10.0 * self.path_loss_exponent)))

    def survive(self, distance_m: np.ndarray, range_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(L,) bool: the links that get through this time (one uniform draw per link, in link order)."""
        p = self.probability(distance_m, range_m)
        if self.model == "disk" or self.shadowing_db <= 0:
            return p > 0.5
        return rng.random(p.size) < p
