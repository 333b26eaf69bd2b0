"""The safety metrics, where the truth is: losses of separation, near mid-air collisions and conflicts.

Along every physics step of a control period (the world's path, as for collisions):

- a pair of airborne UAVs has **lost separation** (LoS) while its horizontal distance is
  below the scenario's horizontal minimum and its vertical distance below the vertical one,
  centre to centre; a LoS starts at the first step that ends inside and ends at the first
  that ends outside, and its severity is 1 - d_min / R_horizontal, d_min the least
  horizontal distance while it lasted (within a step the motion is linear, so a pair that
  passes through each other between two step ends is measured at its true closest point);
- a **near mid-air collision** (NMAC) is the same inside the smaller NMAC volume;
- each UAV's **least separation** is its least centre-to-centre distance to another
  airborne UAV, among the pairs that came within the separation reach (sqrt(R_h^2 + R_v^2)).

Every conflict period (1 s by default, as BlueSky's asas_dt), at the frame's positions and
velocities, a pair is **in conflict** while it would lose separation within the look-ahead
if both flew straight on: BlueSky's state-based detection (tin <= tout, tout > 0, tin <
look-ahead, from the horizontal closest approach and the vertical crossing times). A pair
that has lost separation and is not leaving it is in conflict too, as in BlueSky.

A UAV is counted while it is airborne (above the ground), not collided and not lost; one
that collides in a step counts up to that step. Candidates come from a neighbour list (the
pairs within the separation reach plus a skin) and, for conflicts, from one k-d tree query
of the midpoints of the look-ahead's straight paths, never N x N.

The per-pair, per-step work runs in one compiled loop (numba) and the bookkeeping is
vectorized: what is open is a sorted array of pair keys, and the starts and ends come out
as columns (`Transitions`), which the world puts in its EventBatch as they are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.spatial import KDTree

from utsim.messages import EventKind
from utsim.neighbours import NeighbourList
from utsim.scenario.model import Separation
from utsim.spatial import FAST_TREE

LOS_START, LOS_END = int(EventKind.EVENT_LOS_START), int(EventKind.EVENT_LOS_END)
NMAC_START, NMAC_END = int(EventKind.EVENT_NMAC_START), int(EventKind.EVENT_NMAC_END)
CONFLICT_START, CONFLICT_END = int(EventKind.EVENT_CONFLICT_START), int(EventKind.EVENT_CONFLICT_END)
STARTS = frozenset({LOS_START, NMAC_START, CONFLICT_START})
_TRANSITIONS_ROOM = 1024
"""Transitions a period's compiled loop has room for at first (it counts them all, and says when more came)."""
_NO_PAIRS = np.zeros(0, np.int64)


@dataclass
class Transitions:
    """Starts and ends of pairs' LoS, NMAC and conflicts, one column per field; row i is about rows a[i] < b[i]."""

    kind: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """(K,) EventKind values (LOS_START ... CONFLICT_END)."""
    a: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    b: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    at_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    step: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """(K,) the physics step of the period it happened in (-1: at the period's end, where the frame is)."""
    distance_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(K,) ends: the least horizontal distance while it lasted; a conflict's start: the predicted closest approach."""
    severity: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(K,) LoS ends: 1 - distance_m / the horizontal minimum."""
    time_to_los_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(K,) a conflict's start: in how long separation would be lost (0: already lost)."""
    open_at_end: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    """(K,) an end made by the end of the run."""

    def __len__(self) -> int:
        return int(self.kind.size)

    @classmethod
    def of(cls, kind: np.ndarray | int, a: np.ndarray, b: np.ndarray, at_ns: np.ndarray | int,
           step: np.ndarray | int = -1, distance_m: np.ndarray | float = 0.0, severity: np.ndarray | float = 0.0,
           time_to_los_s: np.ndarray | float = 0.0, open_at_end: bool = False) -> Transitions:
        """Columns of len(a) rows; scalars are repeated."""
        n = a.size

        def col(value: np.ndarray | float, dtype: type) -> np.ndarray:
            return np.broadcast_to(np.asarray(value, dtype), (n,)).copy()

        return cls(col(kind, np.int64), a.astype(np.int64), b.astype(np.int64), col(at_ns, np.int64),
                   col(step, np.int64), col(distance_m, float), col(severity, float), col(time_to_los_s, float),
                   col(open_at_end, bool))

    @classmethod
    def joined(cls, parts: list[Transitions]) -> Transitions:
        """One table of `parts`, in time order (at one time ends before starts, then by pair and kind)."""
        parts = [p for p in parts if len(p)]
        if not parts:
            return cls()
        names = ("kind", "a", "b", "at_ns", "step", "distance_m", "severity", "time_to_los_s", "open_at_end")
        out = cls(*(np.concatenate([getattr(p, n) for p in parts]) for n in names))
        is_start = np.isin(out.kind, list(STARTS))
        order = np.lexsort((out.kind, out.b, out.a, is_start, out.at_ns))
        return cls(*(getattr(out, n)[order] for n in names))


@dataclass
class _OpenSet:
    """Pairs in a LoS (or an NMAC, or a conflict) now: sorted keys (a * N + b) and each one's least distance so far."""

    keys: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    least_m: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _present(sorted_keys: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """(K,) bool: which of `keys` are in `sorted_keys` (a sorted array without repeats)."""
    if not sorted_keys.size:
        return np.zeros(keys.size, bool)
    return sorted_keys[np.minimum(np.searchsorted(sorted_keys, keys), sorted_keys.size - 1)] == keys


def reach_m(minima: Separation) -> float:
    """How close a pair must come to lose separation (and so to count for the least separation): the
    diagonal of the minima's cylinder's half-section, sqrt(R_h^2 + R_v^2), metres."""
    return math.hypot(minima.horizontal_m, minima.vertical_m)


@dataclass
class SeparationMonitor:
    """The safety metrics of a fleet of `size` UAVs under `minima`, one control period at a time.

    `skin_m`: the candidate list's skin (what the fastest UAV flies in a few periods, as the
    world's own list); `physics_step_ns`: the path's step.
    """

    minima: Separation
    size: int
    physics_step_ns: int
    skin_m: float = 1.0
    candidates: NeighbourList | None = None
    """The neighbour list the candidates come from, with the separation reach as a band (the world's own,
    shared with its collisions and sensing); None: one of its own."""
    los: _OpenSet = field(default_factory=_OpenSet)
    nmac: _OpenSet = field(default_factory=_OpenSet)
    conflicts: _OpenSet = field(default_factory=_OpenSet)
    least_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(N,) metres: each UAV's least separation so far (inf: none came within reach)."""
    nearest: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """(N,) the row of the UAV it was nearest to then (-1: none)."""

    def __post_init__(self) -> None:
        m = self.minima
        self.reach_m = reach_m(m)
        if self.candidates is None:
            self.candidates = NeighbourList(self.reach_m, max(self.skin_m, 1e-3), bands_m=(self.reach_m,))
        self.least_m = np.full(self.size, np.inf)
        self.nearest = np.full(self.size, -1, np.int64)
        self.conflict_period_ns = max(1, round(m.conflict_period_s * 1e9))
        self.next_conflict_ns = self.conflict_period_ns  # the first look at the end of the first conflict period

    def pair_keys(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return a * self.size + b

    # --- along the path ------------------------------------------------------------------------

    def along(self, path_m: np.ndarray, counted: np.ndarray, start_ns: int) -> Transitions:
        """The LoS and NMAC starts and ends of one control period, in time order.

        path_m: (M + 1, N, 3) metres, the period's positions (its start, then after each step);
        counted: (M, N) bool, whether each UAV counts at the end of each step (airborne, flying).
        """
        rows = np.flatnonzero(counted.any(axis=0))
        assert self.candidates is not None
        a, b = self.candidates.band_candidates(path_m, rows, self.reach_m)
        keys = self.pair_keys(a, b)  # sorted: the candidates come in (a, b) order
        m = self.minima
        room = _TRANSITIONS_ROOM
        while True:  # room for the usual transitions; in the rare period with more, once more with room for all
            out = np.zeros((4, room), np.int64)  # kind, a, b, step
            out_least = np.zeros(room)
            open_keys = np.zeros((2, keys.size), np.int64)
            open_least = np.zeros((2, keys.size))
            found, n_los, n_nmac = _advance(
                path_m, counted, a, b, keys, self.size, m.horizontal_m, m.vertical_m, m.nmac_horizontal_m,
                m.nmac_vertical_m, self.los.keys, self.los.least_m, self.nmac.keys, self.nmac.least_m,
                out, out_least, open_keys, open_least, self.least_m, self.nearest)
            if found <= room:
                break
            room = found
        self.los = _OpenSet(open_keys[0, :n_los].copy(), open_least[0, :n_los].copy())
        self.nmac = _OpenSet(open_keys[1, :n_nmac].copy(), open_least[1, :n_nmac].copy())
        kind, step, least = out[0, :found], out[3, :found], out_least[:found]
        severity = np.where(kind == LOS_END, np.clip(1.0 - least / m.horizontal_m, 0.0, 1.0), 0.0)
        return Transitions.joined([Transitions.of(kind, out[1, :found], out[2, :found],
                                                  start_ns + (step + 1) * self.physics_step_ns, step, least,
                                                  severity)])

    def _ends(self, what: str, keys: np.ndarray, least_m: np.ndarray, at_ns: int, step: int,
              open_at_end: bool = False) -> Transitions:
        kind = {"los": LOS_END, "nmac": NMAC_END}[what]
        severity = np.clip(1.0 - least_m / self.minima.horizontal_m, 0.0, 1.0) if what == "los" else 0.0
        return Transitions.of(kind, keys // self.size, keys % self.size, at_ns, step, least_m, severity,
                              open_at_end=open_at_end)

    # --- conflicts -----------------------------------------------------------------------------

    def conflicts_due(self, now_ns: int) -> bool:
        """Whether the conflicts are looked for at sim time `now_ns` (at each whole conflict period)."""
        return self.minima.lookahead_s > 0 and now_ns >= self.next_conflict_ns

    def detect_conflicts(self, position_m: np.ndarray, velocity_mps: np.ndarray, counted: np.ndarray,
                         now_ns: int) -> Transitions:
        """The conflicts that start and end at `now_ns`, from the fleet's (N, 3) positions and velocities."""
        self.next_conflict_ns = (now_ns // self.conflict_period_ns + 1) * self.conflict_period_ns
        a, b, distance_m, t_in = self._in_conflict(position_m, velocity_mps, np.flatnonzero(counted))
        keys = self.pair_keys(a, b)
        old = self.conflicts.keys
        ended = old[~_present(keys, old)]
        new = ~_present(old, keys)
        self.conflicts = _OpenSet(keys, np.zeros(keys.size))
        return Transitions.joined([
            Transitions.of(CONFLICT_END, ended // self.size, ended % self.size, now_ns),
            Transitions.of(CONFLICT_START, a[new], b[new], now_ns, -1, distance_m[new], 0.0,
                           np.maximum(t_in[new], 0.0))])

    def _in_conflict(self, p: np.ndarray, v: np.ndarray,
                     rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(a, b, predicted horizontal closest approach m, time to LoS s) of the pairs of `rows` in conflict,
        in (a, b) order."""
        m = self.minima
        none = np.zeros(0)
        if rows.size < 2:
            return _NO_PAIRS, _NO_PAIRS, none, none
        t = m.lookahead_s
        speed = np.hypot(v[rows, 0], v[rows, 1])
        # over the look-ahead each UAV stays within |v| t / 2 of its path's midpoint: a pair whose midpoints are
        # farther apart than the two half-lengths and the minimum cannot lose separation within it
        middle = p[rows, :2] + 0.5 * t * v[rows, :2]
        found = KDTree(middle, **FAST_TREE).query_pairs(m.horizontal_m + t * float(speed.max()),
                                                          output_type="ndarray")
        if not found.size:
            return _NO_PAIRS, _NO_PAIRS, none, none
        a, b = rows[found[:, 0]], rows[found[:, 1]]
        a, b = np.minimum(a, b), np.maximum(a, b)
        t_in, t_out, dcpa = np.empty(a.size), np.empty(a.size), np.empty(a.size)
        _state_based(p, v, a, b, m.horizontal_m, m.vertical_m, t_in, t_out, dcpa)
        hit = np.flatnonzero((t_in <= t_out) & (t_out > 0.0) & (t_in < t))
        a, b, dcpa, t_in = a[hit], b[hit], dcpa[hit], t_in[hit]
        order = np.argsort(a * self.size + b)
        return a[order], b[order], dcpa[order], t_in[order]

    # --- the end of the run --------------------------------------------------------------------

    def finish(self, now_ns: int) -> Transitions:
        """What is still open ends at `now_ns`, marked open at the end."""
        parts = [self._ends(what, table.keys, table.least_m, now_ns, -1, open_at_end=True)
                 for what, table in (("los", self.los), ("nmac", self.nmac))]
        keys = self.conflicts.keys
        parts.append(Transitions.of(CONFLICT_END, keys // self.size, keys % self.size, now_ns, open_at_end=True))
        self.los, self.nmac, self.conflicts = _OpenSet(), _OpenSet(), _OpenSet()
        return Transitions.joined(parts)


def state_based(dp: np.ndarray, dv: np.ndarray, r_h: float, r_v: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """BlueSky's state-based detection for (K, 3) relative positions and velocities (a - b), straight flight.

    Returns (t_in, t_out, dcpa): the times (s, from now; negative: already inside) the pair enters and
    leaves the separation volume, and the horizontal distance at its closest approach (m). A pair
    that never meets horizontally has t_in = inf, t_out = -inf.
    """
    k = dp.shape[0]
    t_in, t_out, dcpa = np.empty(k), np.empty(k), np.empty(k)
    none = np.zeros((k, 3))
    pairs = np.arange(k)
    _state_based(np.concatenate([dp, none]), np.concatenate([dv, none]), pairs, pairs + k, r_h, r_v,
                 t_in, t_out, dcpa)
    return t_in, t_out, dcpa


@njit(cache=True)
def _state_based(p: np.ndarray, v: np.ndarray, a: np.ndarray, b: np.ndarray, r_h: float, r_v: float,
                 t_in: np.ndarray, t_out: np.ndarray, dcpa: np.ndarray) -> None:  # pragma: no cover - compiled
    """`state_based` of the pairs (a[k], b[k]) of (N, 3) positions p and velocities v, into t_in, t_out, dcpa (K,).

    Horizontally: the time of the closest approach t_cpa = -(d . w) / |w|^2 of the relative position d
    and velocity w, its distance dcpa, and the pair is inside while |t - t_cpa| < sqrt(R^2 - dcpa^2) / |w|;
    vertically inside while |dz + w_z t| < H. Inside the volume: both at once.
    """
    for k in range(a.shape[0]):
        i, j = a[k], b[k]
        dx, dy, dz = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1], p[i, 2] - p[j, 2]
        du, dw, dvz = v[i, 0] - v[j, 0], v[i, 1] - v[j, 1], v[i, 2] - v[j, 2]
        v2 = du * du + dw * dw
        if v2 > 1e-12:
            t_cpa = -(dx * du + dy * dw) / v2
            d2 = max(dx * dx + dy * dy - t_cpa * t_cpa * v2, 0.0)
            if d2 < r_h * r_h:
                half = math.sqrt((r_h * r_h - d2) / v2)
                h_in, h_out = t_cpa - half, t_cpa + half
            else:
                h_in, h_out = np.inf, -np.inf
        else:
            d2 = dx * dx + dy * dy
            h_in, h_out = (-np.inf, np.inf) if d2 < r_h * r_h else (np.inf, -np.inf)
        if abs(dvz) > 1e-9:
            c1, c2 = (-dz - r_v) / dvz, (-dz + r_v) / dvz
            v_in, v_out = min(c1, c2), max(c1, c2)
        else:
            v_in, v_out = (-np.inf, np.inf) if abs(dz) < r_v else (np.inf, -np.inf)
        t_in[k], t_out[k], dcpa[k] = max(h_in, v_in), min(h_out, v_out), math.sqrt(d2)


def warm_up() -> None:
    """Compile (or load from numba's cache) the compiled loops now, not in the first tick."""
    none, nowhere = np.zeros(0, np.int64), np.zeros(0)
    _state_based(np.zeros((0, 3)), np.zeros((0, 3)), none, none, 1.0, 1.0, nowhere, nowhere.copy(), nowhere.copy())
    _advance(np.zeros((2, 0, 3)), np.zeros((1, 0), np.bool_), none, none, none, 0, 1.0, 1.0, 1.0, 1.0, none,
             nowhere, none, nowhere, np.zeros((4, 0), np.int64), nowhere, np.zeros((2, 0), np.int64),
             np.zeros((2, 0)), nowhere, none)


@njit(cache=True)
def _walk_open(table_keys: np.ndarray, table_least: np.ndarray, at: int, key: int, end_kind: int, size: int,
               out: np.ndarray, out_least: np.ndarray, found: int) -> tuple[int, int, bool, float]:
    """The open set's keys below `key` (open, no longer candidates) ended at step 0; whether `key` is open and
    its least so far. Returns (its new position in the set, transitions found, open, least)."""
    while at < table_keys.shape[0] and table_keys[at] < key:
        gone = table_keys[at]
        if found < out.shape[1]:
            out[0, found], out[1, found], out[2, found], out[3, found] = end_kind, gone // size, gone % size, 0
            out_least[found] = table_least[at]
        found += 1
        at += 1
    if at < table_keys.shape[0] and table_keys[at] == key:
        return at + 1, found, True, table_least[at]
    return at, found, False, np.inf


@njit(cache=True)
def _transition(out: np.ndarray, out_least: np.ndarray, found: int, kind: int, i: int, j: int, s: int,
                least: float) -> int:
    """One transition into the out arrays, if they have room; the count of transitions so far."""
    if found < out.shape[1]:
        out[0, found], out[1, found], out[2, found], out[3, found] = kind, i, j, s
        out_least[found] = least
    return found + 1


@njit(cache=True)
def _advance(path: np.ndarray, counted: np.ndarray, a: np.ndarray, b: np.ndarray, keys: np.ndarray, size: int,
             r_h: float, r_v: float, n_h: float, n_v: float, los_keys: np.ndarray, los_least: np.ndarray,
             nmac_keys: np.ndarray, nmac_least: np.ndarray, out: np.ndarray, out_least: np.ndarray,
             open_keys: np.ndarray, open_least: np.ndarray, least_m: np.ndarray,
             nearest: np.ndarray) -> tuple[int, int, int]:  # pragma: no cover - compiled
    """One period of the LoS and NMAC bookkeeping, every candidate pair at every step end.

    In: the period's path (M + 1, N, 3) and counted (M, N); the candidates a < b and their sorted keys
    (a * size + b); the open LoS and NMAC sets (sorted keys, least horizontal distance so far). Out: the
    transitions (out rows kind, a, b, step; out_least the least horizontal distance of each end, 0 for a
    start; as many as they hold, and the count of all is returned), the open sets at the period's end
    (open_keys / open_least rows 0 LoS, 1 NMAC, and their sizes), and each UAV's least separation
    (least_m, nearest, lowered in place: a strictly closer pair only, so the lower row wins a tie).
    An open pair that is no longer a candidate (one of the two stopped counting) ends at step 0.

    The sets are walked beside the candidates (both sorted by key), so the work is one pass over each.
    """
    steps = path.shape[0] - 1
    found = 0
    n_los = n_nmac = 0
    at_los = at_nmac = 0
    last = np.iinfo(np.int64).max
    for p in range(a.shape[0] + 1):
        key = keys[p] if p < a.shape[0] else last
        los = nmac = False
        carried_los = carried_nmac = np.inf
        # (the calls only when the set has a key at or below this one: an array passed to a call costs a
        # reference count each way, which at every pair would be most of the loop's time)
        if at_los < los_keys.shape[0] and los_keys[at_los] <= key:
            at_los, found, los, carried_los = _walk_open(los_keys, los_least, at_los, key, LOS_END, size, out,
                                                         out_least, found)
        if at_nmac < nmac_keys.shape[0] and nmac_keys[at_nmac] <= key:
            at_nmac, found, nmac, carried_nmac = _walk_open(nmac_keys, nmac_least, at_nmac, key, NMAC_END, size,
                                                            out, out_least, found)
        if p == a.shape[0]:
            break
        i, j = a[p], b[p]
        cur_los = cur_nmac = best3 = np.inf
        for s in range(steps):
            ok = counted[s, i] and counted[s, j]
            x0 = path[s, i, 0] - path[s, j, 0]
            y0 = path[s, i, 1] - path[s, j, 1]
            z0 = path[s, i, 2] - path[s, j, 2]
            x1 = path[s + 1, i, 0] - path[s + 1, j, 0]
            y1 = path[s + 1, i, 1] - path[s + 1, j, 1]
            z1 = path[s + 1, i, 2] - path[s + 1, j, 2]
            dh = math.sqrt(x1 * x1 + y1 * y1)
            dz = abs(z1)
            if not (ok or los or nmac):
                continue  # neither counts nor is inside: nothing changes in this step
            # the least horizontal and 3-D distances within the step (linear relative motion)
            mx, my, mz = x1 - x0, y1 - y0, z1 - z0
            mh = mx * mx + my * my
            th = 0.0 if mh <= 0.0 else min(1.0, max(0.0, -(x0 * mx + y0 * my) / mh))
            within_h = math.sqrt((x0 + th * mx) ** 2 + (y0 + th * my) ** 2)
            if ok:
                if s == 0 or (counted[s - 1, i] and counted[s - 1, j]):
                    m3 = mh + mz * mz
                    t3 = 0.0 if m3 <= 0.0 else min(1.0, max(0.0, -(x0 * mx + y0 * my + z0 * mz) / m3))
                    best3 = min(best3, math.sqrt((x0 + t3 * mx) ** 2 + (y0 + t3 * my) ** 2 + (z0 + t3 * mz) ** 2))
                else:
                    best3 = min(best3, math.sqrt(dh * dh + dz * dz))
            # the LoS volume, then the NMAC one, written out twice: a helper taking the out arrays costs a reference
            # count each way at every pair and step (it made the loop six times slower), and scalar locals keep
            # each kind's state in registers
            now = ok and dh < r_h and dz < r_v
            if now:
                cur_los = min(cur_los, within_h if los else dh)
            if now != los:
                found = _transition(out, out_least, found, LOS_START if now else LOS_END, i, j, s,
                                    0.0 if now else min(cur_los, carried_los))
                carried_los = np.inf
                if not now:
                    cur_los = np.inf
                los = now
            now = ok and dh < n_h and dz < n_v
            if now:
                cur_nmac = min(cur_nmac, within_h if nmac else dh)
            if now != nmac:
                found = _transition(out, out_least, found, NMAC_START if now else NMAC_END, i, j, s,
                                    0.0 if now else min(cur_nmac, carried_nmac))
                carried_nmac = np.inf
                if not now:
                    cur_nmac = np.inf
                nmac = now
        if los:
            open_keys[0, n_los], open_least[0, n_los] = key, min(cur_los, carried_los)
            n_los += 1
        if nmac:
            open_keys[1, n_nmac], open_least[1, n_nmac] = key, min(cur_nmac, carried_nmac)
            n_nmac += 1
        if best3 < least_m[i]:
            least_m[i], nearest[i] = best3, j
        if best3 < least_m[j]:
            least_m[j], nearest[j] = best3, i
    return found, n_los, n_nmac
