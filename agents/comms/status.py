"""Status-change messages: a UAV tells the others when what it last reported no longer holds.

Every ``status_check_s`` each powered, airborne UAV compares its altitude, direction of
flight and speed with the values of its last status message, and the UAVs within its
sensing range with those it saw at the last check. It broadcasts a MESSAGE_STATUS when
the altitude moved more than ``altitude_change_m``, the direction turned more than
``direction_change_deg`` (both moving faster than a hover), the speed changed more than
``speed_change_mps``, or another UAV came into sensing range; at most one message per
``status_min_interval_s``. The text lists the reasons, e.g. ``altitude,detected:7``.
The thresholds keep a controller's wobble from counting as a change.
"""

from __future__ import annotations

import numpy as np

from agents.comms.broadcast import HOVER_SPEED_MPS, period_in_ticks
from agents.comms.rows import Observation
from agents.core.airframes import Airframes
from utsim.clock import s_to_ns
from utsim.messages import AIRBORNE, COLLIDED, LOST, POWERED
from utsim.neighbours import NeighbourList
from utsim.scenario.model import MessageRules
from utsim.spatial import row_norm

_SHIFT = np.uint64(32)
_REASONS = ("altitude", "direction", "speed")
"""What a status message can list besides detections, in the order its text lists them."""
_REASON_TEXTS = np.array([",".join(name for bit, name in enumerate(_REASONS) if code >> bit & 1)
                          for code in range(1 << len(_REASONS))], dtype=object)
"""The text of each combination of reasons, by code (bit k: reason k)."""


class StatusChanges:
    """Decides, for N UAVs, which send a status message this tick and why."""

    def __init__(self, fleet: Airframes, rules: MessageRules, sensing_range_m: np.ndarray) -> None:
        self.fleet = fleet
        self.rules = rules
        self.sensing_range_m = np.asarray(sensing_range_m, float)
        """(N,) metres: how far each UAV sees other UAVs."""
        n = fleet.size
        self.altitude_m = np.full(n, np.nan)
        """(N,) altitude of the last status message (NaN: none yet, the first check sets it)."""
        self.direction = np.zeros((n, 3))
        """(N, 3) unit direction of flight at the last status message (zero: hovering)."""
        self.speed_mps = np.zeros(n)
        self.last_sent_ns = np.full(n, -(1 << 62), np.int64)
        self.seen = np.zeros(0, np.uint64)
        """Sorted keys row << 32 | other id of the UAVs in sensing range at the last check."""
        self._next_check_ns = 0
        self._frame_ids: np.ndarray | None = None
        self._rows_in_frame = np.zeros(0, np.int64)
        reach = float(self.sensing_range_m.max()) if self.sensing_range_m.size else 0.0
        top_speed = float(fleet.max_speed_mps.max()) if fleet.size else 0.0
        self._near = NeighbourList(reach, max(2.0 * rules.status_check_s * top_speed, 1.0))
        """The frame's pairs within the farthest sensing range, kept across checks: a k-d tree of every
        UAV at every check took 6.7 ms at 10,000 UAVs; the list measures its candidates, and is built
        again only when some UAV has moved half its skin (two checks' flight at the top speed)."""

    def check(self, obs: Observation) -> tuple[np.ndarray, list[str]]:
        """Rows (ascending) that send a status message now, and each one's reasons."""
        step_ns = obs.step_ns
        if obs.sim_time_ns < self._next_check_ns:
            return np.zeros(0, np.int64), []
        self._next_check_ns = obs.sim_time_ns + period_in_ticks(s_to_ns(self.rules.status_check_s), step_ns) * step_ns
        rules = self.rules
        live = ((obs.status & POWERED) != 0) & ((obs.status & AIRBORNE) != 0) & ((obs.status & (COLLIDED | LOST)) == 0)
        speed = row_norm(obs.velocity)
        moving = speed >= HOVER_SPEED_MPS
        direction = np.divide(obs.velocity, speed[:, None], out=np.zeros_like(obs.velocity), where=moving[:, None])
        first = np.isnan(self.altitude_m)
        if first.any():
            self.altitude_m[first] = obs.position[first, 2]
            self.direction[first] = direction[first]
            self.speed_mps[first] = speed[first]
        was_moving = row_norm(self.direction) > 0
        cos_turn = np.einsum("ij,ij->i", direction, self.direction)
        reasons = {
            "altitude": np.abs(obs.position[:, 2] - self.altitude_m) > rules.altitude_change_m,
            "direction": moving & was_moving & (cos_turn < np.cos(np.radians(rules.direction_change_deg))),
            "speed": np.abs(speed - self.speed_mps) > rules.speed_change_mps,
        }
        detected = self._detections(obs, live)
        ready = live & (obs.sim_time_ns - self.last_sent_ns >= s_to_ns(rules.status_min_interval_s))
        changed = np.zeros(self.fleet.size, bool)
        for mask in reasons.values():
            changed |= mask
        new_rows = np.unique((detected >> _SHIFT).astype(np.int64))
        changed[new_rows] = True
        rows = np.flatnonzero(changed & ready)
        unsent = ~np.isin((detected >> _SHIFT).astype(np.int64), rows)
        if unsent.any():  # seen again at the next check, when the UAV may send
            self.seen = self.seen[~np.isin(self.seen, detected[unsent])]
        if rows.size == 0:
            return rows, []
        # The reasons as text, one string per sender: the changes by a table of their 8 combinations, then
        # the new neighbours of the rows that have some (one slice each).
        code = sum(reasons[name][rows].astype(np.int64) << bit for bit, name in enumerate(_REASONS))
        texts = _REASON_TEXTS[code].tolist()
        lo, hi = np.searchsorted(detected, np.stack([rows, rows + 1]).astype(np.uint64) << _SHIFT)
        others = (detected & np.uint64(0xFFFFFFFF)).tolist()
        for k, start, end in zip(np.flatnonzero(hi > lo).tolist(), lo[hi > lo].tolist(), hi[hi > lo].tolist()):
            texts[k] = ",".join(([texts[k]] if texts[k] else []) + [f"detected:{o}" for o in others[start:end]])
        self.altitude_m[rows] = obs.position[rows, 2]
        self.direction[rows] = direction[rows]
        self.speed_mps[rows] = speed[rows]
        self.last_sent_ns[rows] = obs.sim_time_ns
        return rows, texts

    def _detections(self, obs: Observation, live: np.ndarray) -> np.ndarray:
        """Sorted keys of (row, other UAV) pairs in sensing range now that were not at the last check."""
        frame = obs.frame
        own = np.flatnonzero(live)
        if frame is None or frame.ids.size == 0 or own.size == 0:
            self.seen = np.zeros(0, np.uint64)
            return self.seen
        others = ((frame.status & POWERED) != 0) & ((frame.status & (COLLIDED | LOST)) == 0)
        other_rows = np.flatnonzero(others)
        if other_rows.size == 0:
            self.seen = np.zeros(0, np.uint64)
            return self.seen
        # Every close pair of the frame's active UAVs once, then both ways round (frame rows).
        close = self._near.pairs(np.asarray(frame.position, float), other_rows)
        a, b = np.concatenate([close.a, close.b]), np.concatenate([close.b, close.a])
        distance = np.concatenate([close.distance_m, close.distance_m])
        # frame rows of the looking UAVs -> this host's rows (-1: another host's UAV)
        own_of = np.full(int(frame.ids.size), -1, np.int64)
        frame_row = self._frame_rows(frame.ids)
        own_of[frame_row[own]] = own
        row = own_of[a]
        mine = row >= 0
        row, other, distance = row[mine], b[mine], distance[mine]
        near = distance <= self.sensing_range_m[row]
        keys = np.sort((row[near].astype(np.uint64) << _SHIFT) | frame.ids[other[near]].astype(np.uint64))
        at = np.searchsorted(self.seen, keys)
        known = at < self.seen.size
        known[known] = self.seen[at[known]] == keys[known]
        self.seen = keys
        return keys[~known]

    def _frame_rows(self, frame_ids: np.ndarray) -> np.ndarray:
        """(N,) the frame row of each of this host's UAVs (the frame holds them all)."""
        if self._frame_ids is None or not np.array_equal(self._frame_ids, frame_ids):
            order = np.argsort(frame_ids, kind="stable")
            self._rows_in_frame = order[np.searchsorted(frame_ids[order], self.fleet.ids)]
            self._frame_ids = frame_ids.copy()
        return self._rows_in_frame
