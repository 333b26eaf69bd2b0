"""Congestion: each receiver decodes at most `capacity` messages per time slot (tick).

When more arrive, the receiver keeps them in priority order: emergencies first, then
higher priority levels, then nearer senders, then the order of transmission; the rest
are dropped and counted as congested.
"""

from __future__ import annotations

import numpy as np


def admit(receiver: np.ndarray, emergency: np.ndarray, priority: np.ndarray, distance_m: np.ndarray,
          order: np.ndarray, capacity: int) -> np.ndarray:
    """(L,) bool: which links each receiver decodes this slot; capacity 0 means unlimited.

    All arguments are per link: receiving row, emergency flag, sender priority level,
    distance, and the message's transmission order (ties).
    """
    n = receiver.size
    if capacity <= 0 or n == 0:
        return np.ones(n, bool)
    rank_order = np.lexsort((order, distance_m, -priority.astype(np.int64), ~emergency.astype(bool), receiver))
    sorted_rx = receiver[rank_order]
    starts = np.flatnonzero(np.r_[True, sorted_rx[1:] != sorted_rx[:-1]])
    group = np.repeat(starts, np.diff(np.r_[starts, n]))
    rank = np.arange(n) - group
    keep = np.zeros(n, bool)
    keep[rank_order] = rank < capacity
    return keep
