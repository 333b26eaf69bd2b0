"""The airspace's zones as the world sees them: which UAV is inside which zone, at every physics step.

A UAV is inside a zone while it counts (airborne, not collided, not lost: as for the safety
metrics), the zone is active (its time window holds at the step's end) and its position at
the step's end lies in the zone's prism: inside the polygon (even-odd rule) or the circle,
between the floor and the ceiling. Each change is an event at the end of the physics step
it happened in: EVENT_ZONE_ENTERED, EVENT_ZONE_LEFT (detail: the zone's kind, and why, when
the zone's window closed or the run ended with the UAV inside). Readers count them
(readers/safety.py: entries into no-fly and restricted zones, exits from keep-in zones, the
time inside).

The test per zone is a few array expressions over the UAVs in its bounding box, at every step
of the period at once: the polygon's edges against every point (a zone has a handful of
corners, a fleet thousands of UAVs).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from utsim.scenario.airspace import active, inside
from utsim.scenario.model import Zone


@dataclass(frozen=True)
class ZoneChange:
    """UAV row `row` entered (or left) zone `zone` (its index) at the end of physics step `step` of the period."""

    row: int
    zone: int
    entered: bool
    step: int
    why: str = ""


@dataclass
class ZoneMonitor:
    """Which of `size` UAVs are inside which of `zones`, one control period at a time."""

    zones: tuple[Zone, ...]
    size: int
    physics_step_ns: int
    now: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), bool))
    """(N, Z) bool: inside at the end of the last step."""

    def __post_init__(self) -> None:
        self.now = np.zeros((self.size, len(self.zones)), bool)

    def along(self, path_m: np.ndarray, counted: np.ndarray, start_ns: int) -> list[ZoneChange]:
        """The entries and exits of one period, in time order (then by UAV and zone).

        path_m: (M + 1, N, 3) metres, the period's positions; counted: (M, N) bool, as for the safety metrics.
        """
        if not self.zones:
            return []
        steps = path_m.shape[0] - 1
        t_s = (start_ns + (np.arange(steps) + 1) * self.physics_step_ns) / 1e9
        changes: list[ZoneChange] = []
        for k, zone in enumerate(self.zones):
            on = active(zone, t_s)
            state = counted & on[:, None]
            if state.any():
                state &= inside(zone, path_m[1:])
            was = np.concatenate([self.now[None, :, k], state])  # (M + 1, N)
            step, row = np.nonzero(was[1:] != was[:-1])
            for s, r in zip(step.tolist(), row.tolist()):
                entered = bool(was[s + 1, r])
                why = "" if entered or on[s] else "the zone closed"
                changes.append(ZoneChange(r, k, entered, s, why))
            self.now[:, k] = state[-1]
        changes.sort(key=lambda c: (c.step, c.row, c.zone, c.entered))
        return changes

    def finish(self) -> list[ZoneChange]:
        """Every UAV still inside a zone leaves it as the run ends."""
        rows, zones = np.nonzero(self.now)
        self.now[:] = False
        return [ZoneChange(int(r), int(k), False, -1, "the run ended") for r, k in zip(rows.tolist(), zones.tolist())]
