"""Events read off status changes between two ticks, vectorized: only changed rows reach Python."""

from __future__ import annotations

import numpy as np

from utsim.messages import AIRBORNE, PLAN_DONE, POWERED, EventKind

_TRANSITIONS = (
    (AIRBORNE, True, EventKind.EVENT_TOOK_OFF),
    (AIRBORNE, False, EventKind.EVENT_LANDED),
    (POWERED, True, EventKind.EVENT_POWERED_ON),
    (POWERED, False, EventKind.EVENT_POWERED_OFF),
    (PLAN_DONE, True, EventKind.EVENT_PLAN_DONE),
)


def status_events(before: np.ndarray, after: np.ndarray) -> list[tuple[int, int]]:
    """(event kind, row) for every status bit that changed from `before` to `after` ((N,) uint32)."""
    out: list[tuple[int, int]] = []
    changed = before ^ after
    if not changed.any():
        return out
    for bit, rising, kind in _TRANSITIONS:
        rows = np.flatnonzero((changed & bit) != 0)
        rows = rows[((after[rows] & bit) != 0) == rising]
        out.extend((kind, int(r)) for r in rows)
    return sorted(out, key=lambda e: (e[1], e[0]))
