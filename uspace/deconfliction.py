"""Strategic deconfliction of operational intents, as ASTM F3548 and U-space's flight authorisation frame it.

An operational intent is a set of 4D volumes (`Volume4D`): a horizontal footprint (here the
stadium of a straight leg: every point within `radius_m` of it), an altitude band and a time
window. `intent_of_legs` makes one from a flight plan: each leg, flown at its speed, cut into
pieces of at most `piece_s` seconds, each piece's footprint its stretch of the leg widened by
the horizontal buffer, its band the stretch's heights widened by the vertical buffer, its
window the time it is flown widened by the time buffer on each side.

Two volumes conflict when their footprints intersect (their legs come closer than the two
radii), their bands overlap and their windows overlap; two intents conflict when any two of
their volumes do. The authority (`Authority.decide`) takes the intents in the order they are
submitted (first come, first served) and answers each against those it has approved:

- approved as asked, if it conflicts with none;
- delayed: moved later as a whole by the least delay (within the intent's latest start)
  that clears every conflict. A pair of volumes that meet in space forbids the delays that
  make their windows overlap, the open interval (b.start - a.end, b.end - a.start); the
  least delay is the smallest not in any (a window may touch another's end: that clears it);
- rejected when no delay up to its latest start clears them.

An emergency intent (priority EMERGENCY) is approved as asked: it is deconflicted only against
other emergency intents, and the approved intents it conflicts with are named, for the
service to tell their operators. Everything is in sim time and world-frame metres, with no
randomness: the same submissions give the same answers.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

EMERGENCY = 255
"""The priority of an emergency flight (the highest a UAV reports)."""


@dataclass(frozen=True)
class Volume4D:
    """A leg's stretch `a` -> `b` ((3,) world-frame metres) widened by `radius_m` horizontally, from `floor_m` to
    `ceiling_m`, from `start_s` to `end_s` of sim time."""

    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius_m: float
    floor_m: float
    ceiling_m: float
    start_s: float
    end_s: float

    def later(self, delay_s: float) -> Volume4D:
        return replace(self, start_s=self.start_s + delay_s, end_s=self.end_s + delay_s)


@dataclass(frozen=True)
class Intent:
    """A flight's operational intent: its volumes, its priority, and the latest it may start (delays beyond it
    reject it); `start_s` is when its first volume's flight begins."""

    flight: str
    volumes: tuple[Volume4D, ...]
    priority: int = 0
    latest_start_s: float = math.inf
    start_s: float = 0.0


@dataclass(frozen=True)
class Decision:
    """The authority's answer: `approved` (then `delay_s` >= 0 is how much later than asked it may start, and
    `intent` is the intent as approved) or not (rejected, `why` says what it met); `bumps`: for an emergency,
    the approved flights it conflicts with."""

    flight: str
    approved: bool
    delay_s: float = 0.0
    intent: Intent | None = None
    why: str = ""
    bumps: tuple[str, ...] = ()


def intent_of_legs(flight: str, points: np.ndarray, speeds_mps: np.ndarray | float, start_s: float,
                   buffer_m: float, vertical_buffer_m: float, time_buffer_s: float, piece_s: float = 10.0,
                   priority: int = 0, latest_start_s: float = math.inf) -> Intent:
    """The intent of a flight through (K + 1, 3) `points` (world frame), each of its K legs flown at its speed
    (m/s, one for all or (K,)), starting at `start_s`; every piece at most `piece_s` seconds long."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    speeds = np.broadcast_to(np.asarray(speeds_mps, dtype=float), (max(len(points) - 1, 0),))
    times = [0.0]
    for (p, q), v in zip(zip(points[:-1], points[1:]), speeds):
        length = float(np.linalg.norm(q - p))
        if v <= 0:
            raise ValueError(f"{flight}: a leg of {length:g} m at {v:g} m/s")
        times.append(times[-1] + length / v)
    return intent_of_track(flight, points, np.array(times), start_s, buffer_m, vertical_buffer_m, time_buffer_s,
                           piece_s, priority, latest_start_s)


MAX_POINTS = 10_000
MAX_DURATION_S = 86_400.0
MAX_EXTENT_M = 1e6
MAX_SPEED_MPS = 100.0
"""What an intent may hold: its points, how long it lasts (a day), how far and how fast it goes."""


def intent_of_track(flight: str, points: np.ndarray, times_s: np.ndarray, start_s: float, buffer_m: float,
                    vertical_buffer_m: float, time_buffer_s: float, piece_s: float = 10.0, priority: int = 0,
                    latest_start_s: float = math.inf) -> Intent:
    """The intent of a flight at (K + 1, 3) `points` (world frame) at (K + 1,) `times_s` after `start_s` (rising;
    a leg of no length is a hover), every piece at most `piece_s` seconds long."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    times = np.asarray(times_s, dtype=float).reshape(-1)
    if len(times) != len(points):
        raise ValueError(f"{flight}: {len(points)} points and {len(times)} times")
    if len(points) > MAX_POINTS:
        raise ValueError(f"{flight}: {len(points)} points, more than {MAX_POINTS}")
    if not np.isfinite(points).all() or not np.isfinite([start_s, piece_s]).all() or piece_s <= 0:
        raise ValueError(f"{flight}: a point, its start or its piece that is not a finite number")
    if len(times) and (not np.isfinite(times).all() or (np.diff(times) < 0).any() or times[0] != 0):
        raise ValueError(f"{flight}: its times do not rise from 0")
    if len(times) and times[-1] > MAX_DURATION_S:
        raise ValueError(f"{flight}: it lasts {times[-1]:g} s, more than {MAX_DURATION_S:g} s")
    if len(points) and np.abs(points).max() > MAX_EXTENT_M:
        raise ValueError(f"{flight}: a point farther than {MAX_EXTENT_M:g} m from the origin")
    lengths, durations = np.linalg.norm(np.diff(points, axis=0), axis=1), np.diff(times)
    fast = lengths > MAX_SPEED_MPS * durations + 1e-6
    if fast.any():
        raise ValueError(f"{flight}: leg {int(np.argmax(fast)) + 1} is flown faster than {MAX_SPEED_MPS:g} m/s")
    volumes = []
    for (p, q), (t0, t1) in zip(zip(points[:-1], points[1:]), zip(times[:-1], times[1:])):
        duration = float(t1 - t0)
        pieces = max(1, math.ceil(duration / piece_s - 1e-9))
        for k in range(pieces):
            a, b = p + (q - p) * (k / pieces), p + (q - p) * ((k + 1) / pieces)
            s0, s1 = start_s + t0 + duration * k / pieces, start_s + t0 + duration * (k + 1) / pieces
            volumes.append(Volume4D(tuple(a.tolist()), tuple(b.tolist()), float(buffer_m),
                                    min(a[2], b[2]) - vertical_buffer_m, max(a[2], b[2]) + vertical_buffer_m,
                                    s0 - time_buffer_s, s1 + time_buffer_s))
    return Intent(flight, tuple(volumes), priority, latest_start_s, float(start_s))


def segment_distances(p: np.ndarray, q: np.ndarray, ps: np.ndarray, qs: np.ndarray) -> np.ndarray:
    """(K,) the least horizontal distances between segment p q ((2,) metres) and each of K segments ps qs (K, 2)."""
    d1, d2, r = q - p, qs - ps, p - ps
    a = float(d1 @ d1)
    e, f, c, b = (d2 * d2).sum(axis=1), (d2 * r).sum(axis=1), r @ d1, d2 @ d1
    tiny = 1e-12
    safe_e, safe_a = np.where(e > tiny, e, 1.0), a if a > tiny else 1.0
    denom = a * e - b * b
    s = np.where(denom > tiny, np.clip((b * f - c * e) / np.where(denom > tiny, denom, 1.0), 0.0, 1.0), 0.0)
    t = (b * s + f) / safe_e
    s = np.where(t < 0.0, np.clip(-c / safe_a, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / safe_a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    # a point-like segment (either): its nearest point on the other
    s = np.where(e <= tiny, np.clip(-c / safe_a, 0.0, 1.0), s)
    t = np.where(e <= tiny, 0.0, t)
    t = np.where(a <= tiny, np.clip(f / safe_e, 0.0, 1.0), t)
    s = np.where(a <= tiny, 0.0, s)
    gap = p + np.outer(s, d1) - (ps + d2 * t[:, None])
    return np.asarray(np.hypot(gap[:, 0], gap[:, 1]))


CELL_SIZES_M = (50.0, 500.0)
"""The least and largest side of the index's cells; within them, twice the mean box of the first intent's volumes
(a volume is filed under every cell its footprint's box touches, and tested against those filed near it)."""


class VolumeIndex:
    """Approved volumes as columns, filed in a grid of `cell_m` cells: a new volume is tested (vectorized) against
    those filed near it, never against every one."""

    def __init__(self) -> None:
        self._cols = np.zeros((0, 9))
        """(V, 9) per volume: a x, a y, b x, b y, radius, floor, ceiling, start, end (the first `_size` rows)."""
        self._size = 0
        self._owner = np.zeros(0, np.int64)
        self._cells: dict[tuple[int, int], list[int]] = {}
        self.flights: list[str] = []
        self.emergency: list[bool] = []
        self.live: list[bool] = []
        self._widest = 0.0
        self._owners: dict[str, list[int]] = {}
        """Flight: its intents' indexes in `flights`."""
        self.cell_m = CELL_SIZES_M[1]
        """The side of the cells, set by the first intent filed."""

    def add(self, intent: Intent) -> None:
        owner = len(self.flights)
        self._owners.setdefault(intent.flight, []).append(owner)
        self.flights.append(intent.flight)
        self.emergency.append(intent.priority >= EMERGENCY)
        self.live.append(True)
        rows = np.array([(v.a[0], v.a[1], v.b[0], v.b[1], v.radius_m, v.floor_m, v.ceiling_m, v.start_s, v.end_s)
                         for v in intent.volumes], dtype=float).reshape(-1, 9)
        if self._size + len(rows) > len(self._cols):  # room doubles: appends cost O(1) each on average
            grown = max(2 * len(self._cols), self._size + len(rows), 1024)
            self._cols = np.vstack([self._cols[:self._size], np.zeros((grown - self._size, 9))])
            self._owner = np.concatenate([self._owner[:self._size], np.zeros(grown - self._size, np.int64)])
        first = self._size
        self._cols[first:first + len(rows)] = rows
        self._owner[first:first + len(rows)] = owner
        self._size += len(rows)
        for k, row in enumerate(rows.tolist(), start=first):
            for cell in _cells_of(row[0], row[1], row[2], row[3], row[4], self._cell_of(rows)):
                self._cells.setdefault(cell, []).append(k)
        self._widest = max(self._widest, float(rows[:, 4].max(initial=0.0)))

    def _cell_of(self, rows: np.ndarray) -> float:
        if not self._cells and len(rows):  # the first volumes filed size the grid
            extent = np.maximum(np.abs(rows[:, 2] - rows[:, 0]), np.abs(rows[:, 3] - rows[:, 1])) + 2 * rows[:, 4]
            self.cell_m = float(np.clip(2.0 * extent.mean(), *CELL_SIZES_M))
        return self.cell_m

    def release(self, flight: str) -> None:
        for k in self._owners.pop(flight, ()):
            self.live[k] = False

    def prune(self, before_s: float) -> None:
        """Forget the volumes whose windows end before `before_s` (and those of released flights): no intent
        that starts after it can meet them, and a cell's list stays as short as the traffic of its neighbourhood."""
        if not self._size:
            return
        keep = (self._cols[:self._size, 8] >= before_s) & np.asarray(self.live)[self._owner[:self._size]]
        for cell, rows in list(self._cells.items()):
            kept = [k for k in rows if keep[k]]
            if kept:
                self._cells[cell] = kept
            else:
                del self._cells[cell]

    def forbidden(self, intent: Intent, most_s: float, emergencies_only: bool = False) -> list[tuple[float, float, str]]:
        """The open intervals of delays (up to `most_s`) of `intent` that make one of its volumes meet an approved
        one in space and time, with the flight it would meet."""
        if not self._size:
            return []
        live = np.asarray(self.live)
        if emergencies_only:
            live = live & np.asarray(self.emergency)
        out = []
        for u in intent.volumes:
            filed = [self._cells.get(c, ()) for c in _cells_of(*u.a[:2], *u.b[:2], u.radius_m + self._widest,
                                                                 self.cell_m)]
            if not any(filed):
                continue
            rows = np.unique(np.fromiter(itertools.chain.from_iterable(filed), np.int64))
            cols = self._cols[rows]
            near = live[self._owner[rows]] & (cols[:, 8] > u.start_s) & (cols[:, 7] < u.end_s + most_s)  # d >= 0
            near &= (cols[:, 5] < u.ceiling_m) & (u.floor_m < cols[:, 6])
            rows, cols = rows[near], cols[near]
            if not rows.size:
                continue
            gaps = segment_distances(np.array(u.a[:2]), np.array(u.b[:2]), cols[:, 0:2], cols[:, 2:4])
            meet = gaps < cols[:, 4] + u.radius_m
            for k, low, high in zip(rows[meet].tolist(), (cols[meet, 7] - u.end_s).tolist(),
                                    (cols[meet, 8] - u.start_s).tolist()):
                out.append((low, high, self.flights[int(self._owner[k])]))
        return out


def _cells_of(ax: float, ay: float, bx: float, by: float, reach: float, cell_m: float) -> list[tuple[int, int]]:
    """The index cells the box around segment a b grown by `reach` touches."""
    i0, i1 = math.floor((min(ax, bx) - reach) / cell_m), math.floor((max(ax, bx) + reach) / cell_m)
    j0, j1 = math.floor((min(ay, by) - reach) / cell_m), math.floor((max(ay, by) + reach) / cell_m)
    return [(i, j) for i in range(i0, i1 + 1) for j in range(j0, j1 + 1)]


def least_delay(forbidden: Sequence[tuple[float, float, str]], most_s: float) -> tuple[float | None, str]:
    """The least delay in [0, most_s] in none of the open `forbidden` intervals (None: none), and the last flight
    that pushed it."""
    delay, pushed = 0.0, ""
    ordered = sorted(forbidden)
    moved = True
    while moved:  # each move is to an interval's end; ends are finite and few: it stops
        moved = False
        for low, high, flight in ordered:
            if low < delay < high:
                delay, pushed, moved = high, flight, True
    return (delay if delay <= most_s + 1e-9 else None), pushed


@dataclass
class Authority:
    """The flight authorisation of a U-space service: the approved intents and the decisions, in order."""

    approved: list[Intent] = field(default_factory=list)
    decisions: list[Decision] = field(default_factory=list)
    index: VolumeIndex = field(default_factory=VolumeIndex)

    def decide(self, intent: Intent) -> Decision:
        """Approve (as asked or delayed) or reject `intent`, first come first served; an emergency as asked."""
        most = max(intent.latest_start_s - intent.start_s, 0.0)
        emergency = intent.priority >= EMERGENCY
        forbidden = self.index.forbidden(intent, most, emergencies_only=emergency)
        bumps: tuple[str, ...] = ()
        if emergency:
            bumps = tuple(sorted({f for low, high, f in self.index.forbidden(intent, 0.0) if low < 0.0 < high}
                                 - {f for _, _, f in forbidden}))
        delay, pushed = least_delay(forbidden, most)
        if delay is None:
            decision = Decision(intent.flight, False, why=f"no start before {intent.latest_start_s:g} s clears "
                                                         f"the approved flight {pushed}")
        else:
            later = replace(intent, volumes=tuple(v.later(delay) for v in intent.volumes),
                            start_s=intent.start_s + delay)
            self.approved.append(later)
            self.index.add(later)
            decision = Decision(intent.flight, True, delay, later, f"after {pushed}" if delay > 0 else "", bumps)
        self.decisions.append(decision)
        return decision

    def release(self, flight: str) -> None:
        """The flight ended (landed, cancelled): its volumes free the airspace for the intents that come next."""
        self.approved = [a for a in self.approved if a.flight != flight]
        self.index.release(flight)

    def prune(self, before_s: float) -> None:
        """Forget what ended before `before_s`: the caller takes no intent whose volumes start before it."""
        self.approved = [a for a in self.approved if any(v.end_s >= before_s for v in a.volumes)]
        self.index.prune(before_s)
