"""The U-space service: flight authorisation by strategic deconfliction, conformance monitoring, dynamic
constraints and network Remote ID, tick by tick in the run's lockstep (docs/uspace.md).

On StateFrame k the service takes the AgentSteps of tick k-1 (as the medium does,
utsim.follower) and, in order:

1. the operational intents they submit, by UAV id (first come, first served; the same
   submissions give the same answers): each made 4D volumes with the scenario's buffers
   (uspace.deconfliction.intent_of_track) and approved as asked, delayed or rejected; an
   intent marked ended releases its flight's volumes;
2. the flights with an approved intent checked against it at frame k's positions
   (uspace.conformance);
3. the dynamic constraints in force at frame k's time (uspace.constraints);
4. the Remote ID messages the steps carry, kept for queries (uspace.remote_id).

It then publishes the tick's events (authorisations, rejections, conformance, constraints) on
``uspace/<name>/events`` and UspaceStep k (the decisions and the constraints in force) on
``uspace/<name>/step``: the world waits for it as for the medium's step, and each agent host
takes it on frame k+1. The service keeps its approvals in memory only: one lost is not
replaced, and the world ends the run (docs/uspace.md).
"""

from __future__ import annotations

import logging
import math
import threading
from dataclasses import replace

import numpy as np
import zenoh

from uspace.config import UspaceConfig
from uspace.conformance import ConformanceMonitor
from uspace.constraints import Constraints, request
from uspace.deconfliction import Authority, Decision, intent_of_track
from uspace.remote_id import NetworkRemoteId
from utsim.clock import TickGuard, s_to_ns
from utsim.errors import UtsimError
from utsim.follower import Follower, Membership
from utsim.keys import Keys
from utsim.messages import AIRBORNE, AgentStep, EventKind, StateFrame, UspaceStep
from utsim.participant import input_wait_s, world_wait_s
from utsim.proto.utsim_pb2 import Authorisation, Event, EventBatch, OperationalIntent
from utsim.scenario import Scenario
from utsim.scenario.model import Uspace as Rules
from utsim.scenario.model import Zone
from utsim.seal import RunSeal, from_join
from utsim.service import Joined, participate
from utsim.stats import StageTimer
from utsim.zconfig import LEASE_S, ZenohOptions, cached_publisher

log = logging.getLogger(__name__)

ROLE = "uspace"
PRUNE_EVERY_S = 10.0
"""How often (sim seconds) the authority forgets the volumes that ended."""


class Airspace:
    """What the service holds of one run, without zenoh: `tick` takes a frame and its steps, gives the answer."""

    def __init__(self, scenario: Scenario, name: str = "uspace") -> None:
        rules = scenario.airspace.uspace
        if rules is None:
            raise UtsimError(f"scenario {scenario.name!r} has no <uspace> in its <airspace>: no U-space service runs")
        self.rules: Rules = rules
        self.name = name
        self.names = {u.id: u.name for u in scenario.uavs}
        self.authority = Authority()
        self.conformance = ConformanceMonitor(rules.conformance_margin_m)
        self.constraints = Constraints(scenario.airspace.zones, [z.name for z in scenario.airspace.zones])
        self.remote_id = NetworkRemoteId(len(scenario.uavs))
        self.flights: dict[int, str] = {}
        """UAV id: the flight name of its intent (a UAV that flies again gets a new one)."""
        self._flown: dict[int, int] = {}
        self._earliest_s = 0.0
        self._pruned_s = 0.0
        self._requests: list[tuple[str, Zone | str, float | None]] = []
        """Constraints pushed or withdrawn since the last tick (by a query), in the order they came."""
        self._hosts: dict[int, str] = {}
        """UAV id: the agent host whose intents for it are taken (the first that sent one)."""
        self.area = scenario.area

    def ask(self, payload: bytes) -> str:
        """A request to push or withdraw a constraint (uspace.constraints.request), taken at the next tick; what
        it will do (UtsimError: what is wrong with it)."""
        what, subject, until = request(payload)
        if what == "withdraw":
            self._requests.append((what, subject, None))
            return f"constraint {subject!r} withdrawn from the next tick"
        assert isinstance(subject, Zone)
        taken = self.constraints.taken(subject.name) or any(r[0] == "push" and isinstance(r[1], Zone) and
                                                             r[1].name == subject.name for r in self._requests)
        if taken:
            raise UtsimError(f"{subject.name!r} is already the name of a zone or constraint of this run")
        self._requests.append((what, subject, until))
        return f"constraint {subject.name!r} in force from the next tick" + (
            f" until {until:g} s" if until is not None else " until withdrawn")

    def tick(self, frame: StateFrame, steps: list[AgentStep]) -> tuple[UspaceStep, list[Event]]:
        t_s = frame.sim_time_ns / 1e9
        requests, self._requests = self._requests, []
        for what, subject, until in requests:  # in the order they came
            why = self.constraints.push(subject, until, t_s) if isinstance(subject, Zone) else \
                self.constraints.withdraw(subject, t_s)
            log.info("tick %d: %s %s%s", frame.tick, what, subject.name if isinstance(subject, Zone) else subject,
                     f": refused, {why}" if why else "")
        self._earliest_s = (frame.sim_time_ns - frame.step_ns) / 1e9  # asked at the tick before: no earlier
        if t_s >= self._pruned_s + PRUNE_EVERY_S:
            self._pruned_s = t_s
            self.authority.prune(self._earliest_s - self.rules.time_buffer_s - 1.0)
        events: list[Event] = []
        decisions = []
        # by UAV, an end before a new intent of the same UAV (one host's intents, for the UAVs it flies)
        intents = sorted(((step.host, i) for step in steps for i in step.intents),
                         key=lambda hi: (hi[1].uav, not hi[1].ended))
        for host, intent in intents:
            owner = self._hosts.setdefault(int(intent.uav), host)
            if owner != host:
                log.warning("tick %d: %s submitted an intent for uav %d, which %s flies: ignored", frame.tick, host,
                            intent.uav, owner)
                continue
            if intent.ended:
                events += self._end(intent.uav, frame)
                continue
            if intent.uav in self.flights:  # asked again (its host started again, or missed the answer)
                log.info("uav %d asks again while %s is authorised: released and decided afresh", intent.uav,
                         self.flights[intent.uav])
                events += self._end(intent.uav, frame)
            authorisation, event = self._decide(intent)
            decisions.append(authorisation)
            events.append(event)
        airborne = (frame.status & AIRBORNE) != 0
        for change in self.conformance.check(frame.ids.astype(np.int64), frame.position, airborne, t_s):
            events.append(self._conformance_event(change.uav, change.out, change.distance_m, change.seconds, frame))
        constraints, changed = self.constraints.at(t_s)
        events += changed
        self.remote_id.take(steps)
        step = UspaceStep(tick=frame.tick, name=self.name, decisions=decisions, constraints=constraints)
        return step, events

    def _decide(self, wire: OperationalIntent) -> tuple[Authorisation, Event]:
        uav = int(wire.uav)
        flown = self._flown.get(uav, 0) + 1
        self._flown[uav] = flown
        name = self.names.get(uav, str(uav)) + ("" if flown == 1 else f"#{flown}")
        rules = self.rules
        start = max(wire.start_s, self._earliest_s)  # none starts in the past: what ended there is forgotten
        latest = wire.latest_start_s if wire.latest_start_s > 0 else start + rules.max_delay_s
        try:
            points = np.asarray(wire.points, float).reshape(-1, 3)
            outside = self._outside(points)
            if outside:
                raise ValueError(outside)
            intent = intent_of_track(name, points, np.asarray(wire.times_s, float), start, rules.buffer_m,
                                     rules.vertical_buffer_m, rules.time_buffer_s, rules.piece_s, int(wire.priority),
                                     min(latest, start + rules.max_delay_s))
            decision = self.authority.decide(intent) if intent.volumes else \
                Decision(name, False, why="its plan's track is not known beforehand (no volume)")
        except ValueError as exc:  # what the vehicle sent is no intent: refused, never a fault of the service
            decision = Decision(name, False, why=f"its intent cannot be flown: {exc}")
        if decision.approved and decision.intent is not None:
            self.flights[uav] = name
            self.conformance.add(uav, decision.intent)
            start = decision.intent.start_s
            detail = "as asked" if decision.delay_s <= 0 else f"delayed {decision.delay_s:.1f} s {decision.why}"
            if decision.bumps:
                detail += f" (emergency; meets {', '.join(decision.bumps)})"
            event = Event(kind=EventKind.EVENT_AUTHORISED, uav=uav, uav_name=self.names.get(uav, ""), other=name,
                          detail=detail, seconds=decision.delay_s)
        else:
            start = math.nan
            event = Event(kind=EventKind.EVENT_REJECTED, uav=uav, uav_name=self.names.get(uav, ""), other=name,
                          detail=decision.why)
        log.info("uav %d: %s", uav, event.detail if decision.approved else f"rejected: {decision.why}")
        return Authorisation(uav=uav, approved=decision.approved, start_s=start, delay_s=decision.delay_s,
                             why=decision.why), event

    def _outside(self, points: np.ndarray) -> str | None:
        """Why (K, 3) points are not in the scenario's area (None: they are, or it has none)."""
        area = self.area
        if area is None or not len(points):
            return None
        low, high = np.asarray(area.low, float), np.asarray(area.high, float)
        out = ~((points >= low - 1.0) & (points <= high + 1.0)).all(axis=1)
        return f"point {int(np.argmax(out)) + 1} of its track is outside the area" if out.any() else None

    def _end(self, uav: int, frame: StateFrame) -> list[Event]:
        name = self.flights.pop(uav, None)
        if name is None:
            return []
        self.authority.release(name)
        back = self.conformance.release(uav)
        if back is None:
            return []
        return [self._conformance_event(uav, False, 0.0, 0.0, frame, "its flight ended")]

    def _conformance_event(self, uav: int, out: bool, distance_m: float, seconds: float, frame: StateFrame,
                           why: str = "") -> Event:
        if out:
            detail = "outside its intent's time" if distance_m < 0 else f"{distance_m:.1f} m outside its intent"
        else:
            detail = why or f"back inside its intent after {seconds:.1f} s"
        return Event(kind=EventKind.EVENT_NONCONFORMING if out else EventKind.EVENT_CONFORMING, uav=uav,
                     uav_name=self.names.get(uav, ""), other=self.flights.get(uav, ""), detail=detail,
                     seconds=seconds, distance_m=max(distance_m, 0.0))


class UspaceService:
    """The service's zenoh side for one run: `serve` runs it."""

    def __init__(self, session: zenoh.Session, keys: Keys, config: UspaceConfig, scenario: Scenario, seal: RunSeal,
                 lockstep: bool = True, lease_s: float = LEASE_S, world_wait_s: float = 60.0) -> None:
        self._session = session
        self._keys = keys
        self._config = config
        self._seal = seal
        self.airspace = Airspace(scenario, config.name)
        self.timer = StageTimer()
        guard = TickGuard(s_to_ns(scenario.control_period_s), len(scenario.uavs), lockstep)
        self.follower = Follower(session, keys, seal, Membership(ROLE, config.name, len(scenario.uavs),
                                                                 np.array([s.id for s in scenario.radio_sites],
                                                                          np.uint32)),
                                 guard, self._answer, config.wait_timeout_s, lease_s, world_wait_s)
        self._step = cached_publisher(session, keys.step(ROLE, config.name), keys.message_type(keys.step(ROLE, config.name)))
        self._events = cached_publisher(session, keys.uspace_events(config.name), "utsim.v1.EventBatch")
        self._lock = threading.Lock()
        """Between the tick (which takes Remote ID in) and a query (which reads it)."""

    def serve(self, stop: threading.Event | None = None) -> int:
        queryables = [
            self._session.declare_queryable(self._keys.uspace_remote_id(self._config.name), self._on_query),
            self._session.declare_queryable(self._keys.uspace_constrain(self._config.name), self._on_constrain)]
        try:
            return self.follower.serve(stop)
        finally:
            for queryable in queryables:
                queryable.undeclare()
            self.timer.write(self._config.stats_path)
            self._step.undeclare()
            self._events.undeclare()

    def _answer(self, frame: StateFrame, steps: list[AgentStep], hosts: list[str]) -> None:
        self.timer.tick()
        with self.timer.stage("authority"), self._lock:
            step, events = self.airspace.tick(frame, steps)
        with self.timer.stage("publish"):
            if events:
                batch = EventBatch(tick=frame.tick, sim_time_ns=frame.sim_time_ns, events=events)
                self._seal.put(self._events, frame.sim_time_ns, batch.SerializeToString())
            self._seal.put(self._step, frame.sim_time_ns, step.SerializeToString())

    def _on_constrain(self, query: zenoh.Query) -> None:
        try:
            with self._lock:
                said = self.airspace.ask(query.payload.to_bytes() if query.payload else b"")
        except UtsimError as exc:
            log.warning("refused a constraint request: %s", exc)
            query.reply_err(str(exc).encode())
            return
        log.info("%s", said)
        query.reply(query.key_expr, said.encode())

    def _on_query(self, query: zenoh.Query) -> None:
        try:
            with self._lock:
                answer = self.airspace.remote_id.answer(str(query.parameters))
        except UtsimError as exc:
            query.reply_err(str(exc).encode())
            return
        query.reply(query.key_expr, answer)


def main(config: UspaceConfig, zenoh_options: ZenohOptions, *, stop: threading.Event | None = None) -> int:
    """Run the U-space service until RunEnd (0), the world's loss (1), an interrupt or `stop` (130); a failure
    raises (utsim.service)."""
    def serve(joined: Joined) -> int:
        reply, scenario = joined.reply, joined.scenario
        served = replace(config, wait_timeout_s=input_wait_s(reply, config.wait_timeout_s))
        if reply.step_ns:
            scenario = replace(scenario, control_period_s=reply.step_ns / 1e9)
        log.info("uspace %s joined run %s: scenario %s, %d UAVs", config.name, config.run_id, scenario.name,
                 len(scenario.uavs))
        return UspaceService(joined.session, joined.keys, served, scenario, from_join(reply.run_key), reply.lockstep,
                             zenoh_options.link_lease_s, world_wait_s(reply, config.join_timeout_s)).serve(stop)

    return participate(ROLE, config.name, config.run_id, zenoh_options, serve, join_timeout_s=config.join_timeout_s)
