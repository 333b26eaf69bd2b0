"""`tcas`: cooperative collision avoidance in the spirit of TCAS II / ADS-B, from received messages only.

Traffic is what each UAV heard (periodic messages: position, direction, speed, priority),
dead-reckoned to now. For every (own, intruder) pair, the time to the closest point of
approach (tau) and the miss distance there decide the state of the own UAV:

* traffic advisory (TA): tau <= ``ta_tau_s`` and miss < ``ta_miss_m`` (or closer than ``ta_miss_m`` now);
* resolution advisory (RA): tau <= ``ra_tau_s`` and miss < ``ra_miss_m`` (or closer than ``ra_miss_m`` now).

Only the UAV that gives way manoeuvres: the one of lower priority; on equal priority the one
of higher id. Its escape is vertical by default (climb when at or above the intruder, within
``LEVEL_M``, or lower than ``min_altitude_m``, else descend, at ``escape_mps``), or horizontal with
``escape="horizontal"`` (turn right of its track at ``escape_mps``). The sense chosen at
the start of an RA holds until the RA ends ("clear of conflict": no intruder within
``HOLD_FACTOR`` times the RA thresholds), as TCAS does not reverse lightly. State changes
are advisories (recorded as EVENT_AVOIDANCE events).
"""

from __future__ import annotations

import numpy as np

from agents.avoidance.conflicts import approach
from agents.avoidance.protocol import Advisory, Correction, Situation, heard_traffic

CLEAR, TA, RA = 0, 1, 2
HOLD_FACTOR = 3.0
LEVEL_M = 0.5
"""An intruder less than this above the own UAV counts as level with it (the own UAV climbs)."""
"""A running RA ends only when no intruder is within HOLD_FACTOR times the RA thresholds."""


class Tcas:
    """TCAS-like advisories and vertical (or horizontal) escapes for N UAVs."""

    def __init__(self, ta_tau_s: float = 15.0, ra_tau_s: float = 8.0, ta_miss_m: float = 15.0,
                 ra_miss_m: float = 5.0, escape_mps: float = 3.0, escape: str = "vertical",
                 min_altitude_m: float = 10.0, max_age_s: float = 6.0, rate_hz: float = 10.0) -> None:
        if escape not in ("vertical", "horizontal"):
            raise TypeError(f"escape must be 'vertical' or 'horizontal', got {escape!r}")
        self.ta_tau_s, self.ra_tau_s = float(ta_tau_s), float(ra_tau_s)
        self.ta_miss_m, self.ra_miss_m = float(ta_miss_m), float(ra_miss_m)
        self.escape_mps, self.escape = float(escape_mps), escape
        self.min_altitude_m, self.max_age_s = float(min_altitude_m), float(max_age_s)
        self.rate_hz = float(rate_hz)
        self.state: np.ndarray | None = None
        """(N,) CLEAR, TA or RA."""
        self.sense: np.ndarray | None = None
        """(N, 3) unit escape direction of the running RA."""

    def __call__(self, situation: Situation) -> Correction:
        own = situation.own
        n = own.size
        if self.state is None or self.state.size != n:
            self.state = np.zeros(n, dtype=np.int8)
            self.sense = np.zeros((n, 3))
        assert self.sense is not None
        traffic = heard_traffic(situation.received, own.sim_time_ns, self.max_age_s)
        keep = traffic.sender != own.ids[traffic.row].astype(np.int64)
        row, sender = traffic.row[keep], traffic.sender[keep]
        a = approach(own.position[row], own.velocity[row], traffic.position[keep], traffic.velocity[keep])
        closing = np.einsum("ij,ij->i", a.offset, a.closing) > 0
        ta = (closing & (a.tcpa_s <= self.ta_tau_s) & (a.miss_m < self.ta_miss_m)) | (a.distance_m < self.ta_miss_m)
        # A running RA holds with wider thresholds, so its own escape (which widens the miss) does not end it.
        holding = self.state[row] == RA
        ra_tau = np.where(holding, self.ra_tau_s * HOLD_FACTOR, self.ra_tau_s)
        ra_miss = np.where(holding, self.ra_miss_m * HOLD_FACTOR, self.ra_miss_m)
        ra = (closing & (a.tcpa_s <= ra_tau) & (a.miss_m < ra_miss)) | (a.distance_m < ra_miss)
        mine, theirs = own.priority[row].astype(np.int64), traffic.priority[keep].astype(np.int64)
        give_way = (mine < theirs) | ((mine == theirs) & (own.ids[row].astype(np.int64) > sender))
        ra &= give_way
        # Per row, the most urgent pair of each level (smallest tau) names the intruder.
        new_state = np.zeros(n, dtype=np.int8)
        intruder = np.zeros(n, dtype=np.int64)
        ra_offset = np.zeros((n, 3))
        for level, mask in ((TA, ta & ~ra), (RA, ra)):
            if not mask.any():
                continue
            order = np.lexsort((-a.tcpa_s[mask], row[mask]))  # per row, the smallest tau last
            rows_m, senders_m, offsets_m = row[mask][order], sender[mask][order], a.offset[mask][order]
            last = np.r_[rows_m[1:] != rows_m[:-1], True]
            rows_m = rows_m[last]
            new_state[rows_m] = np.maximum(new_state[rows_m], level)
            upgrade = new_state[rows_m] == level
            intruder[rows_m[upgrade]] = senders_m[last][upgrade]
            if level == RA:
                ra_offset[rows_m] = offsets_m[last]
        new_state[~own.active] = CLEAR
        advisories = self._changes(new_state, intruder, ra_offset, own.position, own.velocity, own.ids)
        self.state = new_state
        velocity = np.where((new_state == RA)[:, None], self.sense * self.escape_mps, 0.0)
        return Correction(velocity, advisories)

    def _changes(self, new_state: np.ndarray, intruder: np.ndarray, ra_offset: np.ndarray, position: np.ndarray,
                 velocity: np.ndarray, ids: np.ndarray) -> list[Advisory]:
        assert self.state is not None and self.sense is not None
        out: list[Advisory] = []
        for row in np.flatnonzero(new_state != self.state).tolist():
            before, after = int(self.state[row]), int(new_state[row])
            if after == RA:
                self.sense[row] = self._escape(position[row], velocity[row], ra_offset[row])
                out.append(Advisory(row, int(intruder[row]), f"RA {self._sense_name(self.sense[row])}"))
            elif after == TA and before == CLEAR:
                out.append(Advisory(row, int(intruder[row]), "TA"))
            elif after == CLEAR or (after == TA and before == RA):
                self.sense[row] = 0.0
                out.append(Advisory(row, int(intruder[row]), "clear of conflict"))
        return out

    def _escape(self, position: np.ndarray, velocity: np.ndarray, offset: np.ndarray) -> np.ndarray:
        if self.escape == "vertical":
            climb = offset[2] <= LEVEL_M or position[2] < self.min_altitude_m
            return np.array([0.0, 0.0, 1.0 if climb else -1.0])
        track = velocity[:2] if np.hypot(*velocity[:2]) > 0.1 else offset[:2]
        norm = float(np.hypot(*track))
        if norm < 1e-9:
            return np.array([1.0, 0.0, 0.0])
        return np.array([track[1] / norm, -track[0] / norm, 0.0])  # right of the track

    @staticmethod
    def _sense_name(sense: np.ndarray) -> str:
        if sense[2] > 0:
            return "climb"
        if sense[2] < 0:
            return "descend"
        return "turn right"
