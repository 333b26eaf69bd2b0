"""How the services build their k-d trees (scipy's cKDTree), rebuilt every tick.

A tree lives for one query, so building it fast matters more than a perfectly balanced
one: sliding-midpoint splits without node compaction build about twice as fast and answer
the same queries (the same pairs; only their order differs, and callers sort).
"""

FAST_TREE = {"balanced_tree": False, "compact_nodes": False}
"""Keyword arguments for cKDTree built for a single tick's queries."""
