"""Flight authorisation on the vehicle's side, and the U-space service's dynamic constraints taken in.

When the scenario's airspace has a U-space service with authorisation (`<uspace>`, docs/uspace.md),
a UAV whose plan is about to arm it for flight (a takeoff, a move, ... from the ground) stops
there and submits its operational intent instead: the track its plan will fly from where it is
(`planned_track`), timed as guidance flies it, to start now. Until the service answers it stays
on the ground, disarmed, "awaiting authorisation" (the AWAITING status bit the view shows, a
STATUSTEXT to its ground stations). Approved, it takes off at the start the service gave (later
than asked when delayed); rejected, its plan is given up (the UAV is done, on the ground). When
its plan is over it tells the service, which releases its volumes.

The track, per action from the held one: setSpeed changes the speed of what follows; move,
takeoff and setAltitude fly to their point (a leg's time is that of guidance's approach: at
cruise speed, then closing the last gap exponentially at the approach gain); land descends at
the landing speed; wait hovers; gotoStation flies above the station and lands on it; setHeading
ends the track (where the UAV goes after it is not known beforehand); the others take no time.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence

import numpy as np
from pymavlink.dialects.v20 import common as mav

from agents.core.guidance import GuidanceGains
from agents.core.nav import ARRIVE_DISTANCE_M, Driver
from agents.core.plan import STATION_CLEARANCE_M, Plan
from agents.planning.airspace import layered
from agents.planning.route import PASS_M
from utsim import messages
from utsim.constraints import from_wire
from utsim.proto.utsim_pb2 import OperationalIntent, UspaceStep
from utsim.scenario import GotoStation, Land, Move, SetAltitude, SetHeading, SetSpeed, TakeOff, Wait
from utsim.scenario.model import Layer, Uspace, Zone

NONE, AWAITING, APPROVED, FLYING, REJECTED = range(5)
"""A row's authorisation: none asked yet, asked, approved (waiting for its start), flying, rejected."""
AWAITING_TEXT = "Awaiting flight authorisation"
ASK_AGAIN_S = 10.0
"""A flight not answered this long after asking asks again (its intent or the answer was lost)."""

log = logging.getLogger(__name__)


def leg_s(distance_m: float, speed_mps: float, gain_per_s: float, until_m: float = ARRIVE_DISTANCE_M) -> float:
    """How long guidance takes to fly `distance_m` toward a point: at `speed_mps` while farther than speed / gain,
    then closing the gap at `gain_per_s` until it is `until_m` (ARRIVE_DISTANCE_M: it arrives; a route's
    PASS_M: it passes a waypoint on to the next)."""
    if distance_m <= until_m:
        return 0.0
    knee = speed_mps / gain_per_s
    cruise = max(distance_m - knee, 0.0) / speed_mps
    return cruise + math.log(min(distance_m, knee) / until_m) / gain_per_s


def landing_s(height_m: float, gains: GuidanceGains) -> float:
    """How long a landing from `height_m` takes: at the landing speed, slowing near the ground (guidance.landing)."""
    knee = gains.land_speed_mps / gains.land_slowdown_per_s
    touch = gains.touchdown_speed_mps / gains.land_slowdown_per_s
    h = max(height_m, 0.0)
    t = max(h - knee, 0.0) / gains.land_speed_mps
    if h > touch:
        t += math.log(min(h, knee) / touch) / gains.land_slowdown_per_s
    return t + min(h, touch) / gains.touchdown_speed_mps


def planned_track(plan: Plan, row: int, gains: GuidanceGains = GuidanceGains(),
                  layers: Sequence[Layer] = ()) -> tuple[np.ndarray, np.ndarray]:
    """(K + 1, 3) points and (K + 1,) seconds from now of row's plan from its next action, flown from where it is;
    with `layers` (the scenario assigns them) each move cruises in its heading's layer, as the routes fly it."""
    nav = plan.nav
    here = nav.position[row].astype(float).copy()
    top, fastest = float(nav.fleet.max_elevation_m[row]), float(nav.fleet.max_speed_mps[row])
    speed = float(nav.cruise_mps[row])
    points, times = [here.copy()], [0.0]

    def straight(to: np.ndarray, until_m: float = ARRIVE_DISTANCE_M) -> None:
        nonlocal here
        to = to.astype(float).copy()
        to[2] = min(max(to[2], 0.0), top)
        times.append(times[-1] + leg_s(float(np.linalg.norm(to - here)), speed, gains.approach_gain_per_s, until_m))
        points.append(to)
        here = to

    def go(to: np.ndarray) -> None:
        legs = (layered(here, to, layers) if layers else None) or [to]
        for k, point in enumerate(legs):  # a route's waypoints are passed, its end arrived at
            straight(point, ARRIVE_DISTANCE_M if k == len(legs) - 1 else PASS_M)

    for action in plan.actions[row][int(plan.next_index[row]):]:
        match action:
            case SetSpeed(speed_mps=v):
                speed = min(max(v, 0.1), fastest)
            case Move(target=target):
                go(np.asarray(target, float))
            case TakeOff(altitude_m=altitude):
                straight(np.array([here[0], here[1], max(here[2], altitude)]))
            case SetAltitude(altitude_m=altitude):
                straight(np.array([here[0], here[1], altitude]))
            case Land():
                times.append(times[-1] + landing_s(here[2], gains))
                here = np.array([here[0], here[1], 0.0])
                points.append(here)
            case Wait(seconds=seconds):
                times.append(times[-1] + max(seconds, 0.0))
                points.append(here.copy())
            case GotoStation(station=name):
                station = next((s for s in plan.handler.power.stations if s.name == name), None)
                if station is not None:
                    sx, sy, sz = station.position
                    go(np.array([sx, sy, max(here[2], sz + STATION_CLEARANCE_M)]))
                    times.append(times[-1] + landing_s(here[2] - sz, gains))
                    here = np.array([sx, sy, sz], float)
                    points.append(here)
            case SetHeading():
                break
    return np.array(points), np.array(times)


class FlightAuthorisation:
    """The authorisation state of N UAVs, and the intents they submit (`outbox`, emptied by the host each tick)."""

    def __init__(self, plan: Plan, rules: Uspace, gains: GuidanceGains = GuidanceGains(),
                 layers: Sequence[Layer] = ()) -> None:
        n = plan.size
        self.plan = plan
        self.rules = rules
        self.gains = gains
        self.layers = tuple(layers)
        """The altitude layers each move cruises in (the scenario assigns them), for the tracks."""
        self.state = np.zeros(n, np.uint8)
        self.start_s = np.full(n, math.nan)
        self.asked_s = np.full(n, math.nan)
        """When each row last submitted its intent (sim s)."""
        self.outbox: list[OperationalIntent] = []
        self.notices: list[tuple[int, int, str]] = []
        """(row, MAV_SEVERITY, text) for the vehicle's STATUSTEXT."""
        if rules.authorisation:
            plan.gate = self.may_arm

    def may_arm(self, row: int) -> bool:
        """Whether row's plan may arm it now (the plan's gate); a row not asked yet submits its intent."""
        if self.state[row] == FLYING:
            return True
        if self.state[row] == NONE:
            self._submit(row)
        return False

    def _submit(self, row: int) -> None:
        nav = self.plan.nav
        points, times = planned_track(self.plan, row, self.gains, self.layers)
        now_s = nav.now_ns / 1e9
        self.outbox.append(OperationalIntent(
            uav=int(nav.fleet.ids[row]), points=points.astype(np.float32).ravel().tolist(),
            times_s=times.tolist(), start_s=now_s, latest_start_s=now_s + self.rules.max_delay_s,
            priority=int(nav.fleet.priority[row])))
        if self.state[row] != AWAITING:
            self.notices.append((row, mav.MAV_SEVERITY_INFO, AWAITING_TEXT))
        self.state[row], self.asked_s[row] = AWAITING, now_s

    def take(self, step: UspaceStep) -> None:
        """The service's decisions for this host's UAVs."""
        ids = self.plan.nav.fleet.ids
        for decision in step.decisions:
            at = int(np.searchsorted(ids, decision.uav))
            if at >= len(ids) or ids[at] != decision.uav:
                continue
            if self.state[at] != AWAITING:
                if decision.approved and self.state[at] != FLYING:  # no longer wanted (a ground station took it)
                    self.outbox.append(OperationalIntent(uav=int(decision.uav), ended=True))
                continue
            if decision.approved and not math.isfinite(decision.start_s):
                log.warning("uav %d: an approval without a start (%r): not taken", decision.uav, decision.start_s)
                continue
            if decision.approved:
                self.state[at], self.start_s[at] = APPROVED, decision.start_s
                text = f"Flight authorised: take-off at {decision.start_s:.1f} s"
                if decision.delay_s > 0:
                    text += f" ({decision.delay_s:.1f} s later, {decision.why})"
                self.notices.append((at, mav.MAV_SEVERITY_INFO, text))
            else:
                self.state[at] = REJECTED
                self.plan.give_up(at)
                self.notices.append((at, mav.MAV_SEVERITY_WARNING, f"Flight not authorised: {decision.why}"[:50]))

    def step(self, now_s: float) -> None:
        """Approved flights whose start has come take off; flights whose plan is over, or that the plan no longer
        flies (a ground station took the vehicle), end their intent; a request not answered is asked again."""
        nav = self.plan.nav
        due = np.flatnonzero((self.state == APPROVED) & (self.start_s <= now_s + 1e-9))
        for row in due.tolist():
            self.state[row] = FLYING
            self.plan.advance(row)
        held = (self.state == AWAITING) | (self.state == APPROVED)
        taken = (nav.driver != Driver.PLAN) & (held | (self.state == FLYING))
        over = ((self.state == FLYING) & self.plan.done) | taken
        for row in np.flatnonzero(over).tolist():
            self.outbox.append(OperationalIntent(uav=int(nav.fleet.ids[row]), ended=True))
            self.state[row] = NONE
        for row in np.flatnonzero((self.state == AWAITING) & (now_s - self.asked_s >= ASK_AGAIN_S)).tolist():
            self._submit(row)  # the intent, or its answer, was lost on the way

    @property
    def awaiting(self) -> np.ndarray:
        """(N,) bool: on the ground, disarmed, waiting for the service (asked, or approved before its start)."""
        return ((self.state == AWAITING) | (self.state == APPROVED)) & ~self.plan.nav.armed

    def drain(self) -> list[OperationalIntent]:
        out, self.outbox = self.outbox, []
        return out


def constraints_of(step: UspaceStep) -> tuple[Zone, ...]:
    """The zones of the constraints a UspaceStep says are in force (WireError: one is no zone)."""
    return tuple(from_wire(c) for c in step.constraints)


def flags(authorisation: FlightAuthorisation | None, n: int) -> np.ndarray:
    """(N,) uint32 the AWAITING bit of each row."""
    if authorisation is None:
        return np.zeros(n, np.uint32)
    return np.where(authorisation.awaiting, messages.AWAITING, 0).astype(np.uint32)
