"""The mean of a sample and its confidence interval by Student's t: mean ± t_{(1+level)/2, n-1} · s / √n.

s is the sample standard deviation (n - 1 in the denominator). The t interval assumes the
values are independent draws of a roughly normal quantity (one per seed); with one value
there is no spread to measure, so the interval is empty.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

LEVEL = 0.95


@dataclass(frozen=True)
class Estimate:
    n: int
    mean: float | None
    """None: no value."""
    sd: float | None
    """Sample standard deviation; None with fewer than two values."""
    low: float | None
    high: float | None
    """The confidence interval's ends; None with fewer than two values."""

    @property
    def half_width(self) -> float | None:
        return None if self.low is None or self.high is None else (self.high - self.low) / 2


def t_interval(sample: Sequence[float], level: float = LEVEL) -> Estimate:
    n = len(sample)
    if n == 0:
        return Estimate(0, None, None, None, None)
    mean = math.fsum(sample) / n
    if n == 1:
        return Estimate(1, mean, None, None, None)
    from scipy.stats import t  # only when a table is made: scipy.stats takes a while to import

    sd = math.sqrt(math.fsum((x - mean) ** 2 for x in sample) / (n - 1))
    half = float(t.ppf((1 + level) / 2, n - 1)) * sd / math.sqrt(n)
    return Estimate(n, mean, sd, mean - half, mean + half)
