"""Conformance monitoring: is each authorised flight inside its operational intent, now?

ASTM F3548 has the USS compare each flight's telemetry with its operational intent. Here the
service does it every tick, from the world's frame: an airborne UAV with an approved intent
conforms while some volume of the intent whose time window holds the present holds it too
(within the footprint's radius plus `margin_m` horizontally, within the band plus the margin
vertically). A flight that leaves every volume, or is still flying after its intent's last
window, does not conform: the service records when it stopped conforming and how far out it
was, and when it came back and how long it was out. Every flight's volumes are columns, so a
tick is a few numpy operations over the volumes in force, whatever the number of flights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uspace.deconfliction import Intent


@dataclass(frozen=True)
class Change:
    """A flight stopped conforming (`out`) or came back; `distance_m`: how far outside its volumes it was then;
    `seconds`: on coming back, how long it was out."""

    uav: int
    out: bool
    distance_m: float
    seconds: float


class ConformanceMonitor:
    """The approved intents of the flights in progress, and which of them left their volumes."""

    def __init__(self, margin_m: float = 0.0) -> None:
        self.margin_m = margin_m
        self._intents: dict[int, Intent] = {}
        self._cols = np.zeros((0, 9))
        """(capacity, 9) per volume: a x, a y, b x, b y, radius, floor, ceiling, start, end (the first `_size`)."""
        self._owner = np.zeros(0, np.int64)
        self._live = np.zeros(0, bool)
        self._size = 0
        self.out_since: dict[int, float] = {}
        """UAV id: since when (sim s) it has not conformed."""

    def add(self, uav: int, intent: Intent) -> None:
        """Watch `uav` against `intent` (its volumes appended: a flight costs its own volumes, once)."""
        self._intents[uav] = intent
        rows = np.array([(v.a[0], v.a[1], v.b[0], v.b[1], v.radius_m, v.floor_m, v.ceiling_m, v.start_s, v.end_s)
                         for v in intent.volumes], float).reshape(-1, 9)
        if self._size + len(rows) > len(self._cols):
            self._compact()
        if self._size + len(rows) > len(self._cols):  # still: room for twice the volumes in progress
            grown = max(2 * (self._size + len(rows)), 1024)
            self._cols = np.vstack([self._cols[:self._size], np.zeros((grown - self._size, 9))])
            self._owner = np.concatenate([self._owner[:self._size], np.zeros(grown - self._size, np.int64)])
            self._live = np.concatenate([self._live[:self._size], np.zeros(grown - self._size, bool)])
        end = self._size + len(rows)
        self._cols[self._size:end], self._owner[self._size:end], self._live[self._size:end] = rows, uav, True
        self._size = end

    def release(self, uav: int) -> Change | None:
        """The flight ended: it is no longer watched (a flight out of its intent when it ended comes back)."""
        if self._intents.pop(uav, None) is None:
            return None
        self._live[:self._size][self._owner[:self._size] == uav] = False
        since = self.out_since.pop(uav, None)
        return None if since is None else Change(uav, False, 0.0, 0.0)

    def _compact(self) -> None:
        keep = np.flatnonzero(self._live[:self._size])
        self._cols[:keep.size], self._owner[:keep.size] = self._cols[keep], self._owner[keep]
        self._live[:keep.size], self._live[keep.size:] = True, False
        self._size = keep.size

    def check(self, ids: np.ndarray, position: np.ndarray, airborne: np.ndarray, t_s: float) -> list[Change]:
        """The changes at `t_s` of the flights among (N,) `ids` at (N, 3) `position` (world frame), (N,) `airborne`."""
        if not self._intents:
            return []
        watched = np.array(sorted(self._intents), np.int64)
        order = np.argsort(ids)
        at = np.searchsorted(ids, watched, sorter=order)
        found = (at < len(ids)) & (ids[order[np.minimum(at, len(ids) - 1)]] == watched) if len(ids) else \
            np.zeros(len(watched), bool)
        row_of = np.full(len(watched), -1)
        row_of[found] = order[at[found]]
        flying = found.copy()
        flying[found] = airborne[row_of[found]]
        gap = np.full(len(watched), np.inf)
        cols = self._cols[:self._size]
        now = self._live[:self._size] & (cols[:, 7] <= t_s) & (t_s <= cols[:, 8])
        if now.any():
            slot = np.searchsorted(watched, self._owner[:self._size][now])
            live = flying[slot]
            slot, c = slot[live], cols[now][live]
            p = position[row_of[slot]].astype(float)
            outside = np.maximum(_segment_gap(p[:, :2], c[:, 0:2], c[:, 2:4]) - c[:, 4], 0.0)
            vertical = np.maximum(np.maximum(c[:, 5] - p[:, 2], p[:, 2] - c[:, 6]), 0.0)
            np.minimum.at(gap, slot, np.hypot(outside, vertical))
        out = flying & (gap > self.margin_m)
        was = np.isin(watched, np.fromiter(self.out_since, np.int64, len(self.out_since)))
        changes = []
        for k in np.flatnonzero(flying & (out != was)).tolist():  # per-flight Python only where one changed
            uav = int(watched[k])
            if out[k]:
                self.out_since[uav] = t_s
                changes.append(Change(uav, True, float(gap[k]) if np.isfinite(gap[k]) else -1.0, 0.0))
            else:
                changes.append(Change(uav, False, 0.0, t_s - self.out_since.pop(uav)))
        return changes


def _segment_gap(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K,) horizontal distances from (K, 2) points `p` to the (K, 2) -> (K, 2) segments a b."""
    d = b - a
    length2 = (d * d).sum(axis=1)
    t = np.clip(((p - a) * d).sum(axis=1) / np.where(length2 > 1e-12, length2, 1.0), 0.0, 1.0)
    nearest = a + d * t[:, None]
    return np.asarray(np.hypot(*(p - nearest).T))
