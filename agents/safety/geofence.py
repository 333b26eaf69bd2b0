"""The geofence, as PX4's navigator and commander keep it.

Each vehicle's fence is the scenario's airspace until a ground station uploads its own
(the MAVLink fence protocol, agents.mavlink.mission_protocol): the scenario's no-fly zones
are exclusion areas and its keep-in zones inclusion areas, each with its floor, ceiling and
time window; restricted zones are not fenced (entering one needs an authorisation, not a
fence). An uploaded fence is PX4's: polygons and circles, inclusion or exclusion, with no
altitude, and an area that does not contain home (or, in flight with GF_ACTION set, the
vehicle) is dropped after the upload was accepted, with PX4's message.

As PX4 main (navigator/geofence.cpp, navigator_main.cpp, commander's geofenceCheck.cpp and
failsafe): every GEOFENCE_CHECK_S of sim time, when GF_ACTION is not 0, the vehicle's
position (or, with GF_PREDICT, the point its braking would reach along its course) must be
inside every inclusion area, outside every exclusion area, less than GF_MAX_HOR_DIST from
home and less than GF_MAX_VER_DIST above it (0: no limit). Each change of the breach is
a STATUSTEXT at severity CRITICAL ("Geofence: approaching or outside geofence", "...
exceeding maximum distance to Home", "... exceeding maximum altitude above Home"), at most
every REPORT_INTERVAL_S; while breached, arming is refused. A breach of an armed vehicle
acts by GF_ACTION:

=====  ===========  ===============================================================
value  PX4          here
=====  ===========  ===============================================================
0      None         no check
1      Warning      the STATUSTEXT only
2      Hold mode    Hold where it is (with GF_PREDICT, faster than 0.5 m/s: at the
                    point its braking reaches, ahead along its course)
3      Return mode  Hold for COM_FAIL_ACT_T seconds, then return to launch
4      Terminate    motors stopped (force disarm: an airborne UAV falls)
5      Land mode    Hold for COM_FAIL_ACT_T seconds, then land where it is
=====  ===========  ===============================================================

The commands go through the command handler with the note "geofence breach", so the
recording has them as command events; HEARTBEAT says MAV_STATE_CRITICAL while the
failsafe holds (until the operator changes the mode, or the vehicle disarms). PX4 sets no
geofence bit in SYS_STATUS and streams no FENCE_STATUS; neither does this.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from pymavlink.dialects.v20 import common as mav

from agents.core.cmd import MissionItem
from agents.core.commands import CommandHandler
from agents.core.nav import HOLD_MODE, Driver
from agents.safety.failsafe import Action, act
from utsim import geo
from utsim.scenario.airspace import active, inside
from utsim.scenario.model import Zone

log = logging.getLogger(__name__)

GEOFENCE_CHECK_S = 0.2
"""PX4's GEOFENCE_CHECK_INTERVAL_US."""
REPORT_INTERVAL_S = 2.0
"""The commander reports a changed health at most this often."""
NOTE = "geofence breach"
MAX_FENCE_ITEMS = 64
"""PX4's DM_KEY_FENCE_POINTS_MAX: a larger MISSION_COUNT is answered MAV_MISSION_NO_SPACE."""
FENCE_FRAMES = (mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT)
FENCE_INT_FRAMES = (mav.MAV_FRAME_GLOBAL_INT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
"""The frames PX4 takes fence items in (the _INT ones from MISSION_ITEM_INT only)."""
POLYGONS = {mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: "keep-in", mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: "no-fly"}
CIRCLES = {mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: "keep-in", mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: "no-fly"}
ACTIONS = {2: Action.HOLD, 3: Action.RETURN, 4: Action.STOP, 5: Action.LAND}
"""GF_ACTION values that act (1 warns only)."""
OUTSIDE = "Geofence: approaching or outside geofence"
TOO_FAR = "Geofence: exceeding maximum distance to Home"
TOO_HIGH = "Geofence: exceeding maximum altitude above Home"
NO_HOME = "Geofence invalid, doesn't contain Home position\t"
NO_VEHICLE = "Geofence invalid, doesn't contain current vehicle position\t"
"""PX4's texts (those ending in a tab are PX4's too: QGroundControl shows them as events, not as text)."""
FENCE_KINDS = ("no-fly", "keep-in")
"""The zone kinds a fence holds: exclusion and inclusion areas."""
NOWHERE = (-math.inf, math.inf)


@dataclass(frozen=True)
class Fence:
    """A vehicle's fence: its areas (world frame; kind no-fly: exclusion, keep-in: inclusion) and, for one a
    ground station uploaded, the items as they came (for a download)."""

    areas: tuple[Zone, ...] = ()
    items: tuple[MissionItem, ...] = ()

    @classmethod
    def of_airspace(cls, zones: Sequence[Zone], origin: geo.GeoOrigin = geo.GeoOrigin()) -> Fence:
        """The scenario's fence: its no-fly and keep-in zones, each with its floor, ceiling and window; its items
        (what a ground station downloads, to draw it) are their outlines, 2-D as MAVLink's."""
        areas = tuple(z for z in zones if z.kind in FENCE_KINDS)
        items: list[MissionItem] = []
        for area in areas:
            inclusion = area.kind == "keep-in"
            if area.centre is not None:
                corners, command, p1 = [area.centre], mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, area.radius_m
                if inclusion:
                    command = mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
            else:
                corners, command, p1 = list(area.polygon), mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, \
                    float(len(area.polygon))
                if inclusion:
                    command = mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
            for east, north in corners:
                lat, lon, _ = geo.enu_to_geodetic(origin, np.array([east, north, 0.0]))
                items.append(MissionItem(len(items), mav.MAV_FRAME_GLOBAL, command, p1, 0.0, 0.0, 0.0, float(lat),
                                         float(lon), 0.0, 0))
        return cls(areas, tuple(items))

    def breached(self, position_m: np.ndarray, t_s: float) -> np.ndarray:
        """(K,) bool: which (K, 3) points (world frame) are outside an inclusion area or inside an exclusion one
        (PX4 main: every inclusion area must hold the point, not just one)."""
        out = np.zeros(len(position_m), bool)
        now = np.array([t_s])
        for area in self.areas:
            if not active(area, now)[0]:
                continue
            within = inside(area, position_m)
            out |= ~within if area.kind == "keep-in" else within
        return out


def fence_of_items(items: Sequence[MissionItem], origin: geo.GeoOrigin, int_mode: bool) -> tuple[int, Fence | None]:
    """(MAV_MISSION_RESULT, the fence) of uploaded fence items, as PX4's mavlink_mission and geofence read them:
    polygons of param1 consecutive vertices (fewer than 3: MAV_MISSION_ERROR), circles of radius param1, the
    return point kept as an item only; an item of another command is MAV_MISSION_UNSUPPORTED, one of another
    frame MAV_MISSION_UNSUPPORTED_FRAME. Areas are 2-D (PX4 checks no altitude of them)."""
    frames = FENCE_FRAMES + (FENCE_INT_FRAMES if int_mode else ())
    areas: list[Zone] = []
    at = 0
    while at < len(items):
        item = items[at]
        if item.frame not in frames:
            return mav.MAV_MISSION_UNSUPPORTED_FRAME, None
        if item.command in POLYGONS:
            count = int(item.p1 + 0.5)
            corners = items[at:at + count]
            if count < 3 or len(corners) < count or any(c.command != item.command for c in corners):
                return mav.MAV_MISSION_ERROR, None
            if any(c.frame not in frames for c in corners):
                return mav.MAV_MISSION_UNSUPPORTED_FRAME, None
            points = [_local(origin, c) for c in corners]
            areas.append(Zone(f"fence polygon {len(areas) + 1}", POLYGONS[item.command], *NOWHERE, tuple(points)))
            at += count
            continue
        if item.command in CIRCLES:
            areas.append(Zone(f"fence circle {len(areas) + 1}", CIRCLES[item.command], *NOWHERE,
                              centre=_local(origin, item), radius_m=float(item.p1)))
        elif item.command != mav.MAV_CMD_NAV_FENCE_RETURN_POINT:
            return mav.MAV_MISSION_UNSUPPORTED, None
        at += 1
    return mav.MAV_MISSION_ACCEPTED, Fence(tuple(areas), tuple(items))


def _local(origin: geo.GeoOrigin, item: MissionItem) -> tuple[float, float]:
    east, north, _ = geo.geodetic_to_enu(origin, np.float64(item.x), np.float64(item.y), np.float64(origin.alt_m))
    return float(east), float(north)


def braking_distance(speed: np.ndarray, a_start: np.ndarray | float, a_max: np.ndarray | float,
                     jerk: np.ndarray | float) -> np.ndarray:
    """Metres to stop from `speed` (m/s, >= 0) as PX4's VelocitySmoothing plans it: a jerk-limited profile
    (jerk, then constant deceleration up to a_max, then jerk back to zero) from an acceleration of
    `a_start` forward, as GeofenceBreachAvoidance assumes (it starts from max(MPC_ACC_HOR, MPC_ACC_HOR_MAX))."""
    v0 = np.asarray(speed, float)
    a0, a_max, jerk = (np.broadcast_to(np.asarray(x, float), v0.shape) for x in (a_start, a_max, jerk))
    # the direction of the first jerk: toward the target (0), from the speed reached by cancelling a0 at once
    at_zero_acc = v0 + 0.5 * a0 * np.abs(a0) / jerk
    direction = np.sign(-at_zero_acc)
    direction = np.where(direction == 0, np.sign(a0), direction)
    j = direction * jerk
    dv = -v0
    safe_j = np.where(j == 0, 1.0, j)
    delta = 2.0 * a0 * a0 + 4.0 * j * dv
    root = np.sqrt(np.maximum(delta, 0.0))
    t1_plus, t1_minus = (-a0 + 0.5 * root) / safe_j, (-a0 - 0.5 * root) / safe_j
    t1 = np.where((t1_plus >= 0) & (a0 / safe_j + t1_plus >= 0), t1_plus,
                  np.where((t1_minus >= 0) & (a0 / safe_j + t1_minus >= 0), t1_minus, 0.0))
    t1 = np.where(delta < 0, 0.0, t1)
    reached = a0 + j * t1  # saturated at a_max either way
    t1 = np.where(reached > a_max, (a_max - a0) / safe_j, np.where(reached < -a_max, (-a_max - a0) / safe_j, t1))
    t1 = np.maximum(t1, 0.0)
    t3 = np.maximum(a0 / safe_j + t1, 0.0)
    den = a0 + j * t1
    t2 = np.where(np.abs(den) > 1e-7, (-0.5 * t1 * t1 * j - t1 * t3 * j - t1 * a0 + 0.5 * t3 * t3 * j - t3 * a0 + dv)
                  / np.where(den == 0, 1.0, den), 0.0)
    t2 = np.maximum(t2, 0.0)
    none = j == 0
    t1, t2, t3 = (np.where(none, 0.0, t) for t in (t1, t2, t3))
    x, v, a = np.zeros_like(v0), v0.copy(), a0.copy()
    for jt, t in ((j, t1), (np.zeros_like(j), t2), (-j, t3)):
        x = x + v * t + 0.5 * a * t * t + jt * t ** 3 / 6.0
        v = v + a * t + 0.5 * jt * t * t
        a = a + jt * t
    return np.asarray(x)


@dataclass
class Geofence:
    """The geofences of N UAVs, checked every GEOFENCE_CHECK_S; `check` returns the STATUSTEXTs to send."""

    handler: CommandHandler
    shared: Fence = field(default_factory=Fence)
    """The scenario's fence, every vehicle's until a ground station uploads its own."""

    def __post_init__(self) -> None:
        n = self.handler.nav.size
        self.own: dict[int, Fence] = {}
        """Row: the fence a ground station uploaded for it."""
        self.breach = np.zeros((n, 3), bool)
        """(N, 3) at the last check: outside the fence areas, too far from home, too high above it."""
        self.reported = np.zeros((n, 3), bool)
        """(N, 3) what the last report said (a report goes out when the breach differs, REPORT_INTERVAL_S apart)."""
        self.reported_s = np.full(n, -math.inf)
        self.acting = np.zeros(n, bool)
        """(N,) the failsafe holds the vehicle (HEARTBEAT: critical), until the mode changes or it disarms."""
        self.acting_mode = np.zeros(n, np.uint32)
        self.took = np.zeros(n, bool)
        """(N,) the fence's failsafe took the vehicle over once: a scripted UAV it grounded is done."""
        self.delayed: dict[int, tuple[int, Action]] = {}
        """Row: (sim ns, the action) of a Return or Land waiting in Hold for COM_FAIL_ACT_T."""
        self.next_ns = 0

    def fence(self, row: int) -> Fence:
        return self.own.get(row, self.shared)

    def upload(self, row: int, fence: Fence) -> list[str]:
        """A ground station's fence replaces row's; the areas PX4 would drop are dropped, with its messages."""
        nav, params = self.handler.nav, self.handler.params
        kept, notes = [], []
        for area in fence.areas:
            if area.kind in FENCE_KINDS and Fence((area,)).breached(nav.home[row][None], math.inf)[0]:
                notes.append(NO_HOME)
                continue
            if params.get(row, "GF_ACTION") != 0 and nav.airborne[row] and \
                    Fence((area,)).breached(nav.position[row][None], math.inf)[0]:
                notes.append(NO_VEHICLE)
                continue
            kept.append(area)
        self.own[row] = replace(fence, areas=tuple(kept))
        return notes

    def clear(self, row: int) -> None:
        """MISSION_CLEAR_ALL of the fence: no areas at all (the scenario's too)."""
        self.own[row] = Fence()

    def arming_refused(self, row: int) -> str | None:
        """The report of a breach that refuses arming (None: it may arm)."""
        if self.handler.params.get(row, "GF_ACTION") == 0 or not self.breach[row].any():
            return None
        return self._texts(self.breach[row])[0]

    def check(self, now_ns: int) -> list[tuple[int, int, str]]:
        """(row, MAV_SEVERITY, text) of this check's reports, after acting on new breaches; nothing between
        checks."""
        self._release(now_ns)
        if now_ns < self.next_ns:
            return []
        self.next_ns = now_ns + round(GEOFENCE_CHECK_S * 1e9)
        nav, params = self.handler.nav, self.handler.params
        watched = np.flatnonzero((params.column("GF_ACTION") != 0) & ~nav.collided)
        if not watched.size:
            return []
        before = self.breach[watched].copy()
        self.breach[watched] = self._breaches(watched, now_ns / 1e9)
        now_s = now_ns / 1e9
        state = self.breach[watched]
        # per-row Python only where something happens: a new breach, or a report due
        new = state.any(axis=1) & ~before.any(axis=1) & nav.armed[watched]
        due = (state != self.reported[watched]).any(axis=1) & (now_s - self.reported_s[watched] >= REPORT_INTERVAL_S)
        for row in watched[new].tolist():
            self._act(row, now_ns)
        notices = []
        for row in watched[due].tolist():
            self.reported[row], self.reported_s[row] = self.breach[row], now_s
            notices += [(row, mav.MAV_SEVERITY_CRITICAL, text) for text in self._texts(self.breach[row])]
        return notices

    def _breaches(self, rows: np.ndarray, t_s: float) -> np.ndarray:
        """(K, 3) for `rows`: outside the areas, beyond GF_MAX_HOR_DIST, beyond GF_MAX_VER_DIST."""
        nav, params = self.handler.nav, self.handler.params
        point = self.test_point(rows)
        out = np.zeros((rows.size, 3), bool)
        own = np.isin(rows, np.fromiter(self.own, np.int64, len(self.own))) if self.own else np.zeros(rows.size, bool)
        if self.shared.areas and not own.all():  # the scenario's fence, of every row without its own
            out[~own, 0] = self.shared.breached(point[~own], t_s)
        for k in np.flatnonzero(own).tolist():  # a ground station's (a few vehicles at most)
            fence = self.own[int(rows[k])]
            if fence.areas:
                out[k, 0] = fence.breached(point[k:k + 1], t_s)[0]
        home = nav.home[rows]
        far, high = params.column("GF_MAX_HOR_DIST")[rows], params.column("GF_MAX_VER_DIST")[rows]
        out[:, 1] = (far > 0) & (np.hypot(*(point[:, :2] - home[:, :2]).T) >= far)
        out[:, 2] = (high > 0) & (point[:, 2] - home[:, 2] >= high)
        return out

    def test_point(self, rows: np.ndarray) -> np.ndarray:
        """(K, 3) the points checked: where each UAV is, or with GF_PREDICT where its braking reaches along its
        course (and its climb or descent), as PX4's multicopter prediction."""
        nav, params = self.handler.nav, self.handler.params
        point = nav.position[rows].copy()
        predict = params.column("GF_PREDICT")[rows] == 1
        if not predict.any():
            return point
        ahead = rows[predict]
        v = nav.velocity[ahead]
        speed = np.hypot(v[:, 0], v[:, 1])
        a_start = np.maximum(params.column("MPC_ACC_HOR")[ahead], params.column("MPC_ACC_HOR_MAX")[ahead])
        reach = braking_distance(speed, a_start, params.column("MPC_ACC_HOR")[ahead],
                                 params.column("MPC_JERK_AUTO")[ahead]) + GEOFENCE_CHECK_S * speed
        bearing = np.arctan2(v[:, 0], v[:, 1])  # from north, as PX4's atan2(vy, vx) in NED: hovering, north
        point[predict, 0] += reach * np.sin(bearing)
        point[predict, 1] += reach * np.cos(bearing)
        climb = v[:, 2]
        up, down = params.column("MPC_ACC_UP_MAX")[ahead], params.column("MPC_ACC_DOWN_MAX")[ahead]
        rise = braking_distance(np.abs(climb), np.maximum(up, down), np.where(climb > 0, down, up),
                                params.column("MPC_JERK_AUTO")[ahead]) + GEOFENCE_CHECK_S * np.abs(climb)
        point[predict, 2] += np.sign(climb) * rise
        return point

    def _act(self, row: int, now_ns: int) -> None:
        nav, params = self.handler.nav, self.handler.params
        action = ACTIONS.get(int(params.get(row, "GF_ACTION")))
        if action is None:
            return
        log.warning("uav %d: %s, %s", self.handler.uid(row), NOTE, action.value)
        if action in (Action.RETURN, Action.LAND) and params.get(row, "COM_FAIL_ACT_T") > 0.1:
            self.delayed[row] = (now_ns + round(params.get(row, "COM_FAIL_ACT_T") * 1e9), action)
            action = Action.HOLD
        if action is Action.HOLD:
            self._hold(row)
        else:
            act(self.handler, row, action, NOTE)
        self.acting[row], self.acting_mode[row], self.took[row] = True, nav.flight_mode[row], True

    def _hold(self, row: int) -> None:
        """Hold where it is, or (GF_PREDICT, faster than 0.5 m/s) at the point its braking reaches."""
        nav, handler = self.handler.nav, self.handler
        handler.set_mode(row, HOLD_MODE, Driver.OPERATOR, NOTE)
        if handler.params.get(row, "GF_PREDICT") == 1 and np.hypot(*nav.velocity[row, :2]) > 0.5:
            nav.target[row, :2] = self.test_point(np.array([row]))[0, :2]
            nav.target[row, 2] = nav.position[row, 2]

    def _release(self, now_ns: int) -> None:
        """A waiting Return or Land whose time came; the failsafe ends when the operator changed the mode or the
        vehicle disarmed."""
        nav = self.handler.nav
        for row, (at_ns, action) in list(self.delayed.items()):
            if nav.flight_mode[row] != HOLD_MODE or not nav.armed[row]:
                del self.delayed[row]  # the operator took over
            elif now_ns >= at_ns:
                del self.delayed[row]
                act(self.handler, row, action, NOTE)
                self.acting_mode[row] = nav.flight_mode[row]
        ended = self.acting & ((nav.flight_mode != self.acting_mode) | ~nav.armed)
        self.acting &= ~ended

    @staticmethod
    def _texts(state: np.ndarray) -> list[str]:
        return [text for text, on in zip((OUTSIDE, TOO_FAR, TOO_HIGH), state.tolist()) if on]
