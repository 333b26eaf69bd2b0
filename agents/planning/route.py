"""Flying planned routes: a move whose straight line would cross an obstacle becomes waypoints.

Each tick, before guidance, :meth:`Routes.update` looks for UAVs whose move target changed
(a new command: the plan's ``move``, a mission item, a ground station's reposition). If
the straight line from where the UAV is to that target passes through an obstacle
inflated by the UAV's radius plus the planner's margin (or, given the airspace, an active
no-fly zone, or out of a keep-in zone; or the scenario has corridors to prefer), the
planner's waypoints replace it: the UAV flies to each in turn (the next one is taken
within ``PASS_M``) and the last one is the commanded target, so the command ends on arrival
as before. With layers assigned, the leg cruises at its heading's layer
(agents.planning.airspace). A planner whose `__call__` takes the keyword `airspace` is
given the airspace as it is when it plans (an `AirspaceNow`).
"""

from __future__ import annotations

import inspect
import logging
from collections.abc import Sequence

import numpy as np

from agents.avoidance.protocol import Planner
from agents.core.nav import Mode, Nav
from agents.planning.airspace import AirspaceNow, layered, zone_obstacles
from agents.planning.grid import Blocker, inflate, segment_blocked
from utsim import messages
from utsim.scenario.model import Airspace, PassiveObject, Zone

log = logging.getLogger(__name__)

PASS_M = 1.0
"""An intermediate waypoint counts as passed within this distance (more than the arrival distance)."""
DEFAULT_MARGIN_M = 2.0


class Routes:
    """Planned waypoints of N UAVs (rows of `nav`)."""

    def __init__(self, planner: Planner | None, obstacles: Sequence[PassiveObject], radius_m: np.ndarray,
                 names: Sequence[str] = (), name: str = "planner", airspace: Airspace | None = None) -> None:
        self.planner = planner
        """None: no planner, straight legs (in their layers, if assigned)."""
        self.name = name
        self.obstacles = tuple(o for o in obstacles if not o.moving)
        self.airspace = airspace
        self.constraints: tuple[Zone, ...] = ()
        """The U-space service's dynamic constraints in force (the scenario's own dynamic zones are not known)."""
        self.takes_airspace = planner is not None and _takes_airspace(planner)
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
        air = self.airspace
        zones = [*(z for z in air.zones if not z.dynamic), *self.constraints] if air is not None else []
        now = AirspaceNow.at(zones, air.corridors, air.layers, nav.now_ns / 1e9) if air is not None else None
        legs = layered(start, goal, air.layers) if air is not None and air.assign_layers else None
        if legs is None:
            waypoints = self._around(row, nav, start, goal, now)
        else:  # up (or down) to the layer, across it, down to the target
            across = self._around(row, nav, legs[0], legs[1], now)
            waypoints = np.vstack([legs[0][None], legs[1][None] if across is None else across, goal[None]])
        if waypoints is None or waypoints.shape[0] == 0:
            return
        waypoints[-1] = goal
        nav.target[row] = waypoints[0]
        self.pending[row] = [w for w in waypoints[1:]]
        self.has_route[row] = bool(self.pending[row])
        self.planned += 1
        what = "routes around obstacles" if legs is None else "routes in its layer"
        log.info("uav %d: %s %s with %d waypoints", nav.fleet.ids[row], self.name, what, waypoints.shape[0])
        self.events.append(messages.Event(
            kind=messages.EventKind.EVENT_AVOIDANCE, uav=int(nav.fleet.ids[row]),
            uav_name=self.names[row] if row < len(self.names) else "",
            detail=f"{self.name}: route of {waypoints.shape[0]} waypoints to "
                   f"{' '.join(f'{v:.1f}' for v in goal)}", position=messages.vec3(start)))

    def _around(self, row: int, nav: Nav, start: np.ndarray, goal: np.ndarray,
                now: AirspaceNow | None) -> np.ndarray | None:
        """The planner's waypoints from `start` to `goal` (its last), or None where the straight line will do
        (nothing in the way, no corridor to prefer) or the planner fails (it flies straight, logged)."""
        clearance = float(self.clearance_m[row])
        blockers: list[Blocker] = [*inflate(self.obstacles, clearance), *zone_obstacles(now, clearance)]
        corridors = now is not None and bool(now.corridors) and self.takes_airspace
        if self.planner is None or (not corridors and not segment_blocked(blockers, start, goal,
                                                                          max(clearance / 2, 0.1))):
            return None
        try:
            if self.takes_airspace:
                found = self.planner(start, goal, self.obstacles, clearance, airspace=now)  # type: ignore[call-arg]
            else:
                found = self.planner(start, goal, self.obstacles, clearance)
            waypoints = np.asarray(found, dtype=float).reshape(-1, 3)
        except Exception as exc:  # a planner's failure must not stop the host: fly straight
            log.warning("uav %d: %s: %s; flying straight", nav.fleet.ids[row], self.name, exc)
            return None
        if waypoints.shape[0] <= 1:
            return None
        return waypoints


def _takes_airspace(planner: Planner) -> bool:
    """Whether the planner's `__call__` takes the keyword `airspace`."""
    try:
        return "airspace" in inspect.signature(planner).parameters
    except (TypeError, ValueError):
        return False
