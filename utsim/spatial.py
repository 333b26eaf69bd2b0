"""Geometry the services share per tick: how they build k-d trees, and row lengths.

A tree lives for one query, so building it fast matters more than a perfectly balanced
one: sliding-midpoint splits without node compaction build about twice as fast and answer
the same queries (the same pairs; only their order differs, and callers sort).
"""

import numpy as np

FAST_TREE = {"leafsize": 16, "balanced_tree": False, "compact_nodes": False}
"""Keyword arguments for a scipy.spatial.KDTree built for a single tick's queries (leaves of 16
points, as cKDTree's default was: KDTree's own default of 10 builds a different tree)."""


def row_norm(v: np.ndarray) -> np.ndarray:
    """(K,) Euclidean length of each row of a (K, D) array, at a fraction of np.linalg.norm's cost."""
    if v.ndim == 2 and v.shape[1] == 3:
        x, y, z = v[:, 0], v[:, 1], v[:, 2]
        return np.sqrt(x * x + y * y + z * z)
    return np.sqrt(np.einsum("ij,ij->i", v, v))
