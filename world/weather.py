"""Wind: the scenario's mean wind plus gusts, one seeded Ornstein-Uhlenbeck process for the whole sky."""

from __future__ import annotations

import math

import numpy as np

from utsim.scenario.model import Weather

GUST_TIME_CONSTANT_S = 5.0


class Wind:
    """The air velocity over the area, stepped once per tick; same seed, same gusts."""

    def __init__(self, weather: Weather, seed: int, step_s: float) -> None:
        self.mean_mps = np.asarray(weather.wind_mps, dtype=np.float64)
        self.gust_sigma_mps = weather.gust_mps
        self._rng = np.random.default_rng([seed, 0x57494E44])  # a stream of its own ("WIND")
        self._decay = math.exp(-step_s / GUST_TIME_CONSTANT_S)
        self._kick = self.gust_sigma_mps * math.sqrt(1.0 - self._decay**2)
        self.gust_mps = np.zeros(3)

    def step(self) -> np.ndarray:
        """(3,) metres per second: the wind for the next physics step."""
        if self.gust_sigma_mps > 0:
            self.gust_mps = self._decay * self.gust_mps + self._kick * self._rng.standard_normal(3)
        return self.mean_mps + self.gust_mps
