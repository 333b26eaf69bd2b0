"""`mvp`: Modified Voltage Potential conflict resolution (Hoekstra; as in BlueSky's resolution module).

Intruders are everything a UAV knows of: what its non-cooperative sensor reports (other UAVs,
birds) and the cooperative traffic it heard (dead-reckoned messages); a sensed intruder
replaces a heard one with the same id (the sensor is fresher). For each (own, intruder)
pair predicted to come closer than the protected radius R (own radius + intruder radius +
``margin_m``) within ``lookahead_s``, the own UAV changes its velocity by

    dv = (R - miss) / tcpa * (-miss / |miss|)

which moves its position at the closest approach out of the intruder's protected zone
(when the miss vector is ~0, as head-on, the escape is to the right of the line of sight).
Corrections of all intruders add up and are capped at ``max_correction_mps``. By default
the resolution is horizontal (UAVs keep their altitude); ``vertical=true`` allows 3-D.
Every pair in conflict is resolved by both UAVs, so the separation is shared.
"""

from __future__ import annotations

import numpy as np

from agents.avoidance.conflicts import approach
from agents.avoidance.protocol import Advisory, Correction, Situation, heard_traffic

HEAD_ON_MISS_M = 0.05
"""Below this miss distance the escape direction is the right of the line of sight."""


class Mvp:
    """MVP resolution for N UAVs from sensed and heard intruders."""

    def __init__(self, margin_m: float = 3.0, lookahead_s: float = 10.0, max_correction_mps: float = 8.0,
                 vertical: bool = False, use_messages: bool = True, max_age_s: float = 6.0,
                 min_tcpa_s: float = 0.5, rate_hz: float = 10.0) -> None:
        self.margin_m, self.lookahead_s = float(margin_m), float(lookahead_s)
        self.max_correction_mps, self.vertical = float(max_correction_mps), bool(vertical)
        self.use_messages, self.max_age_s = bool(use_messages), float(max_age_s)
        self.min_tcpa_s, self.rate_hz = float(min_tcpa_s), float(rate_hz)
        self.in_conflict: np.ndarray | None = None

    def __call__(self, situation: Situation) -> Correction:
        own = situation.own
        n = own.size
        sensed = situation.sensed
        row, ident = sensed.row, sensed.target
        position, velocity = sensed.position, sensed.velocity
        if self.use_messages:
            heard = heard_traffic(situation.received, own.sim_time_ns, self.max_age_s)
            not_self = heard.sender != own.ids[heard.row].astype(np.int64)
            seen = (row.astype(np.int64) << 32) | ident.astype(np.int64)
            fresh = ~np.isin((heard.row << 32) | heard.sender, seen) & not_self
            row = np.concatenate([row, heard.row[fresh]])
            ident = np.concatenate([ident, heard.sender[fresh]])
            position = np.concatenate([position, heard.position[fresh]])
            velocity = np.concatenate([velocity, heard.velocity[fresh]])
        correction = np.zeros((n, 3))
        if self.in_conflict is None or self.in_conflict.size != n:
            self.in_conflict = np.zeros(n, dtype=bool)
        advisories: list[Advisory] = []
        conflict_rows = np.zeros(n, dtype=bool)
        if row.size:
            a = approach(own.position[row], own.velocity[row], position, velocity, horizontal=not self.vertical)
            protected = own.radius_m[row] + situation.radius_of(ident) + self.margin_m
            conflict = ((a.tcpa_s > 0) & (a.tcpa_s < self.lookahead_s) & (a.miss_m < protected)) | \
                (a.distance_m < protected)
            conflict &= own.active[row]
            if conflict.any():
                r, miss, miss_m = row[conflict], a.miss[conflict], a.miss_m[conflict]
                offset = a.offset[conflict]
                away = -miss / np.maximum(miss_m, 1e-9)[:, None]
                head_on = miss_m < HEAD_ON_MISS_M
                if head_on.any():
                    o = offset[head_on]
                    right = np.stack([o[:, 1], -o[:, 0], np.zeros(o.shape[0])], axis=1)
                    away[head_on] = right / np.maximum(np.linalg.norm(right, axis=1), 1e-9)[:, None]
                intrusion = np.maximum(protected[conflict] - miss_m, 0.0)
                dv = away * (intrusion / np.maximum(a.tcpa_s[conflict], self.min_tcpa_s))[:, None]
                np.add.at(correction, r, dv)
                conflict_rows[r] = True
                started = conflict_rows & ~self.in_conflict
                rows_once, first = np.unique(r, return_index=True)
                for rr, k in zip(rows_once.tolist(), first.tolist()):
                    if started[rr]:
                        advisories.append(Advisory(rr, int(ident[conflict][k]), "resolving conflict"))
        for k in np.flatnonzero(self.in_conflict & ~conflict_rows):
            advisories.append(Advisory(int(k), 0, "clear of conflict"))
        self.in_conflict = conflict_rows
        if not self.vertical:
            correction[:, 2] = 0.0
        speed = np.linalg.norm(correction, axis=1)
        scale = np.minimum(1.0, self.max_correction_mps / np.maximum(speed, 1e-9))
        return Correction(correction * scale[:, None], advisories)
