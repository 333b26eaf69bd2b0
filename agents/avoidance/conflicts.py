"""Closest point of approach of many (own, intruder) pairs at once: the geometry both built-ins share."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Approach:
    """K pairs: the intruder relative to the own UAV, and where they are closest."""

    offset: np.ndarray      # (K, 3) metres: intruder position - own position
    closing: np.ndarray     # (K, 3) m/s: own velocity - intruder velocity
    distance_m: np.ndarray  # (K,) now
    tcpa_s: np.ndarray      # (K,) time to closest approach (0 when moving apart or at rest relative)
    miss: np.ndarray        # (K, 3) metres: intruder relative to own at the closest approach
    miss_m: np.ndarray      # (K,) its length


def approach(own_position: np.ndarray, own_velocity: np.ndarray, other_position: np.ndarray,
             other_velocity: np.ndarray, horizontal: bool = False) -> Approach:
    """The closest approach of K straight-line pairs ((K, 3) arrays); `horizontal` ignores z."""
    offset = np.asarray(other_position, dtype=np.float64) - own_position
    closing = np.asarray(own_velocity, dtype=np.float64) - other_velocity
    if horizontal:
        offset = offset * np.array([1.0, 1.0, 0.0])
        closing = closing * np.array([1.0, 1.0, 0.0])
    speed2 = np.einsum("ij,ij->i", closing, closing)
    tcpa = np.divide(np.einsum("ij,ij->i", offset, closing), speed2, out=np.zeros(speed2.size), where=speed2 > 1e-9)
    tcpa = np.maximum(tcpa, 0.0)
    miss = offset - closing * tcpa[:, None]
    return Approach(offset, closing, np.linalg.norm(offset, axis=1), tcpa, miss, np.linalg.norm(miss, axis=1))
