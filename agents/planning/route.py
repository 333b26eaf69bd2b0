"""Flying planned routes: a move whose straight line would cross an obstacle becomes waypoints.

Each tick, before guidance, :meth:`Routes.update` looks for UAVs whose move target changed
(a new command: the plan's ``move``, a mission item, a ground station's reposition). If
the straight line from where the UAV is to that target passes through an obstacle
inflated by the UAV's radius plus the planner's margin, the planner's waypoints replace
it: the UAV flies to each in turn (the next one is taken within ``PASS_M``) and the last
one is the commanded target, so the command ends on arrival as before.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np

from agents.avoidance.protocol import Planner
from agents.core.nav import Mode, Nav
from agents.planning.grid import inflate, segment_blocked
from utsim import messages
from utsim.scenario.model import PassiveObject

log = logging.getLogger(__name__)

PASS_M = 1.0
"""An intermediate waypoint counts as passed within this distance (more than the arrival distance)."""
DEFAULT_MARGIN_M = 2.0


class Routes:
    """Planned waypoints of N UAVs (rows of `nav`)."""

    def __init__(self, planner: Planner, obstacles: Sequence[PassiveObject], radius_m: np.ndarray,
                 names: Sequence[str] = (), name: str = "planner") -> None:
        self.planner = planner
        self.name = name
        self.obstacles = tuple(o for o in obstacles if not o.moving)
        self.margin_m = float(getattr(planner, "margin_m", DEFAULT_MARGIN_M))
        self.clearance_m = np.asarray(radius_m, dtype=float) + self.margin_m
        self.names = tuple(names)
        n = self.clearance_m.size
        self.pending: list[list[np.ndarray]] = [[] for _ in range(n)]
        self.last_target = np.full((n, 3), np.nan)
        self.has_route = np.zeros(n, dtype=bool)
        """(N,) rows with waypoints still to fly (kept in step with `pending`)."""
        self.events: list[messages.Event] = []
        self.planned = 0
        """Routes planned so far."""

    def update(self, nav: Nav) -> None:
        """Plan for new move targets, advance along routes (a few rows at most: per-row Python)."""
        moving = nav.mode == Mode.MOVE
        changed = moving & np.any(nav.target != self.last_target, axis=1)
        for row in np.flatnonzero(changed):
            self._plan(int(row), nav)
        routed = self.has_route & moving
        if routed.any():
            near = np.linalg.norm(nav.target - nav.position, axis=1) < PASS_M
            for row in np.flatnonzero(routed & near):
                nav.target[row] = self.pending[int(row)].pop(0)
                self.has_route[row] = bool(self.pending[int(row)])
        for row in np.flatnonzero(self.has_route & ~moving):
            self.pending[int(row)] = []
        self.has_route &= moving
        self.last_target = nav.target.copy()

    def drain_events(self) -> list[messages.Event]:
        events, self.events = self.events, []
        return events

    def _plan(self, row: int, nav: Nav) -> None:
        self.pending[row] = []
        self.has_route[row] = False
        start, goal = nav.position[row].astype(float), nav.target[row].astype(float)
        clearance = float(self.clearance_m[row])
        if not segment_blocked(inflate(self.obstacles, clearance), start, goal, max(clearance / 2, 0.1)):
            return
        try:
            waypoints = np.asarray(self.planner(start, goal, self.obstacles, clearance), dtype=float).reshape(-1, 3)
        except Exception as exc:  # a planner's failure must not stop the host: fly straight
            log.warning("uav %d: %s: %s; flying straight", nav.fleet.ids[row], self.name, exc)
            return
        if waypoints.shape[0] == 0:
            return
        waypoints[-1] = goal
        nav.target[row] = waypoints[0]
        self.pending[row] = [w for w in waypoints[1:]]
        self.has_route[row] = bool(self.pending[row])
        self.planned += 1
        log.info("uav %d: %s routes around obstacles with %d waypoints", nav.fleet.ids[row], self.name,
                 waypoints.shape[0])
        self.events.append(messages.Event(
            kind=messages.EventKind.EVENT_AVOIDANCE, uav=int(nav.fleet.ids[row]),
            uav_name=self.names[row] if row < len(self.names) else "",
            detail=f"{self.name}: route of {waypoints.shape[0]} waypoints to "
                   f"{' '.join(f'{v:.1f}' for v in goal)}", position=messages.vec3(start)))
