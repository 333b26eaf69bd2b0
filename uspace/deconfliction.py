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
    volumes = []
    t = float(start_s)
    for (p, q), v in zip(zip(points[:-1], points[1:]), speeds):
        length = float(np.linalg.norm(q - p))
        if v <= 0:
            raise ValueError(f"{flight}: a leg of {length:g} m at {v:g} m/s")
        duration = length / v
        pieces = max(1, math.ceil(duration / piece_s - 1e-9))
        for k in range(pieces):
            a, b = p + (q - p) * (k / pieces), p + (q - p) * ((k + 1) / pieces)
            t0, t1 = t + duration * k / pieces, t + duration * (k + 1) / pieces
            volumes.append(Volume4D(tuple(a.tolist()), tuple(b.tolist()), float(buffer_m),
                                    min(a[2], b[2]) - vertical_buffer_m, max(a[2], b[2]) + vertical_buffer_m,
                                    t0 - time_buffer_s, t1 + time_buffer_s))
        t += duration
    return Intent(flight, tuple(volumes), priority, latest_start_s, float(start_s))


def _segment_distance(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> float:
    """The least horizontal distance between segments p1 q1 and p2 q2 ((2,) metres)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    if a <= 1e-12 and e <= 1e-12:
        return float(np.hypot(*r))
    if a <= 1e-12:
        s, t = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = float(d1 @ r)
        if e <= 1e-12:
            s, t = min(max(-c / a, 0.0), 1.0), 0.0
        else:
            b = float(d1 @ d2)
            denom = a * e - b * b
            s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > 1e-12 else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                s, t = min(max(-c / a, 0.0), 1.0), 0.0
            elif t > 1.0:
                s, t = min(max((b - c) / a, 0.0), 1.0), 1.0
    return float(np.hypot(*(p1 + d1 * s - (p2 + d2 * t))))


def meet_in_space(u: Volume4D, w: Volume4D) -> bool:
    """Whether two volumes' footprints intersect (strictly) and their bands overlap."""
    if u.ceiling_m <= w.floor_m or w.ceiling_m <= u.floor_m:
        return False
    distance = _segment_distance(np.array(u.a[:2]), np.array(u.b[:2]), np.array(w.a[:2]), np.array(w.b[:2]))
    return distance < u.radius_m + w.radius_m


def forbidden_delays(new: Intent, approved: Sequence[Intent]) -> list[tuple[float, float, str]]:
    """The open intervals of delays of `new` that make one of its volumes overlap, in space and time, one of the
    `approved` intents' (with the flight it would meet)."""
    out = []
    for other in approved:
        for u in new.volumes:
            for w in other.volumes:
                if meet_in_space(u, w):
                    out.append((w.start_s - u.end_s, w.end_s - u.start_s, other.flight))
    return out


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

    def decide(self, intent: Intent) -> Decision:
        """Approve (as asked or delayed) or reject `intent`, first come first served; an emergency as asked."""
        if intent.priority >= EMERGENCY:
            ahead = [a for a in self.approved if a.priority >= EMERGENCY]
            forbidden = forbidden_delays(intent, ahead)
            bumps = tuple(sorted({f for _, _, f in forbidden_delays(intent, self.approved) if
                                  f not in {a.flight for a in ahead}}))
        else:
            forbidden, bumps = forbidden_delays(intent, self.approved), ()
        most = max(intent.latest_start_s - intent.start_s, 0.0)
        delay, pushed = least_delay(forbidden, most)
        if delay is None:
            decision = Decision(intent.flight, False, why=f"no start before {intent.latest_start_s:g} s clears "
                                                         f"the approved flight {pushed or forbidden[-1][2]}")
        else:
            later = replace(intent, volumes=tuple(v.later(delay) for v in intent.volumes),
                            start_s=intent.start_s + delay)
            self.approved.append(later)
            decision = Decision(intent.flight, True, delay, later, f"after {pushed}" if delay > 0 else "", bumps)
        self.decisions.append(decision)
        return decision

    def release(self, flight: str) -> None:
        """The flight ended (landed, cancelled): its volumes free the airspace for the intents that come next."""
        self.approved = [a for a in self.approved if a.flight != flight]
