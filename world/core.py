"""The world without zenoh: the vehicles and their inner loop, the scene, collisions, sensing and the events
they make, stepped one control period at a time.

The world service (world.service) wraps a Simulation with what a run needs around it: the
participants, their answers, the lockstep barrier and the publishing. A test or a benchmark
steps a Simulation alone:

    sim = Simulation(scenario, fleet, scene, seed)
    sim.take_answers({"agents/h": step}, owned)   # the AgentSteps of one tick
    sim.physics(tick + 1)                         # one control period; collisions along it
    frame = sim.frame(tick + 1, ["agents/h"])     # the StateFrame
    sim.sense()                                   # what each UAV senses now, the period's safety metrics (events)
    batch = sim.take_events(tick + 1)             # the tick's EventBatch, if any
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from functools import partial

import numpy as np

from utsim.clock import ns_to_s, s_to_ns
from utsim.messages import AIRBORNE, COLLIDED, LOST, POWERED, AgentStep, EventBatch, EventKind, StateFrame, Vec3
from utsim.neighbours import NeighbourList
from utsim.scenario import Scenario
from utsim.stats import StageTimer
from world import collisions, separation
from world.airspace import ZoneChange, ZoneMonitor
from world.events import status_events
from world.fleet import Fleet
from world.flight import VehicleDynamics, dynamics_of
from world.moving import Movers
from world.scene import Scene
from world.sensing import Sensing
from world.separation import SeparationMonitor, Transitions
from world.weather import Wind

log = logging.getLogger(__name__)

ALL_DONE = "all UAVs done"
"""The end reason of a run whose every UAV finished its plan (with counts, when some collided or were lost)."""
ALL_GONE = "all UAVs collided or lost"
"""The end reason of a run in which no UAV finished its plan: each collided, or its host was lost."""

DETECTED, OUT_OF_RANGE = EventKind.EVENT_DETECTED, EventKind.EVENT_OUT_OF_RANGE
"""Plain ints: a protobuf enum's attributes are looked up through Python code, and sensing emits hundreds a tick."""

NEIGHBOUR_SKIN_S = 0.2
"""The neighbour list's least skin, in seconds of flight at the fastest UAV type's top speed."""
NEIGHBOUR_SKIN_PERIODS = 4
"""The skin is at least this many control periods of flight at top speed: the list then holds over a
whole period's path and lasts a few periods before it is built again."""

Owned = Callable[[str], np.ndarray]
"""The rows (UAV id - 1) a participant flies, by its key ("agents/<name>")."""


class Simulation:
    """The vehicles of `fleet` in `scene`, as `scenario` describes them, with the run's `seed`."""

    def __init__(self, scenario: Scenario, fleet: Fleet, scene: Scene, seed: int,
                 timer: StageTimer | None = None) -> None:
        self.scenario = scenario
        self.fleet = fleet
        self.scene = scene
        self.seed = seed
        self.timer = timer or StageTimer()
        self.physics_step_ns = s_to_ns(scenario.step_s)
        self.substeps = scenario.substeps
        self.step_ns = self.substeps * self.physics_step_ns
        """The control period: sim time between two frames (one tick), ns."""
        self.wind = Wind(scenario.weather, seed, scenario.step_s)
        self.flight: VehicleDynamics = dynamics_of(scenario, fleet, self.wind)
        """The vehicles' model: the built-in point mass, or the scenario's <dynamics> plug-in."""
        self.movers = Movers(scenario.objects)
        self.sensing = Sensing(fleet.names, np.array([u.type.sensing_range_m for u in scenario.uavs]), scene)
        contact = 2.0 * float(fleet.radius_m.max()) if fleet.size else 0.0
        top_speed = max((u.type.max_speed_mps for u in scenario.uavs), default=0.0)
        skin_s = max(NEIGHBOUR_SKIN_S, NEIGHBOUR_SKIN_PERIODS * scenario.control_period_s)
        separation_m = separation.reach_m(scenario.separation)
        self.neighbours = NeighbourList(max(self.sensing.reach_m, contact, separation_m), max(skin_s * top_speed, 1.0),
                                        contact, (separation_m,))
        """Pairs for collisions (contacts along the period, before the frame), the safety metrics (the pairs
        that can come within the separation reach along it) and sensing (after it); the skin is what the
        fastest type flies in `skin_s`."""
        self.separation = SeparationMonitor(scenario.separation, fleet.size, self.physics_step_ns,
                                            candidates=self.neighbours)
        """Losses of separation, NMACs and conflicts (the safety metrics), along the same path."""
        self.zones = ZoneMonitor(scenario.airspace.zones, fleet.size, self.physics_step_ns)
        """Which UAV is inside which zone of the airspace, along the same path."""
        self._period: tuple[np.ndarray, np.ndarray, int, int] | None = None
        """The last period's path, who counted at each step, its start and end (ns), until `sense` has looked."""
        separation.warm_up()
        self.foreign_commands = 0
        """Commands refused because the sender does not fly that UAV."""
        self.lost_unshown = False
        """UAVs were marked lost after the last frame (the run does not end before a frame shows them)."""
        self.none_finished_lost = False
        """The run ended with no UAV done but by collision or loss, and some lost with their hosts (`how_done`)."""
        self._pending = EventBatch()
        """The events of the next batch, built in place (a list of Events copied in costs twice as much)."""
        self._owned_checks: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        """Per agent host: (its rows, the rows its last AgentStep named, which of those it owns)."""

    def sim_time_ns(self, tick: int) -> int:
        return tick * self.step_ns

    # --- events ------------------------------------------------------------------------------

    def emit(self, kind: int, uav_row: int | None = None, other: str = "", detail: str = "", at_ns: int = 0) -> None:
        """An event for the next batch; `at_ns`: when it happened, if before the batch's time."""
        if uav_row is None:
            self._pending.events.add(kind=kind, other=other, detail=detail)
        else:
            self.emit_rows([kind], [uav_row], [other], [detail])
            self._pending.events[-1].sim_time_ns = at_ns

    def emit_rows(self, kinds: list[int], rows: list[int], others: list[str], details: list[str]) -> None:
        """One event per row, about that UAV where it is now (the fleet's columns read once for all)."""
        f = self.fleet
        add = self._pending.events.add
        for kind, row, uav, (x, y, z), other, detail in zip(kinds, rows, f.ids[rows].tolist(),
                                                             f.position[rows].tolist(), others, details):
            add(kind=kind, uav=uav, uav_name=f.names[row], other=other, detail=detail, position=Vec3(x=x, y=y, z=z))

    def sort_pending(self) -> None:
        """Put the events so far in (kind, other) order: joins arrive in any order, a run records them in one."""
        self._pending.events.sort(key=lambda e: (e.kind, e.other))

    def take_events(self, tick: int) -> EventBatch | None:
        """The events since the last batch, as tick `tick`'s batch; None if there were none."""
        batch = self._pending
        if not batch.events and not batch.pairs.kind:
            return None
        batch.tick = tick
        batch.sim_time_ns = self.sim_time_ns(tick)
        self._pending = EventBatch()
        return batch

    # --- one tick ----------------------------------------------------------------------------

    def take_answers(self, answers: dict[str, AgentStep | bytes], owned: Owned) -> None:
        """The tick's commands applied (each host's for the UAVs it flies only), and the status changes they make
        as events. `answers`: each participant's answer; only AgentSteps carry commands."""
        before = self.fleet.status.copy()
        with self.timer.stage("commands"):
            for who, step in sorted(answers.items()):
                if not isinstance(step, AgentStep):
                    continue
                rows = step.ids.astype(np.int64) - 1
                mine = self._owned_mask(who, rows, owned(who))
                if not mine.all():
                    self.foreign_commands += int((~mine).sum())
                    log.warning("%s sent commands for %d UAVs it does not fly", who, int((~mine).sum()))
                self.fleet.apply_commands(rows[mine], step.velocity[mine], step.yaw[mine], step.flags[mine],
                                          step.battery[mine])
        for kind, row in status_events(before, self.fleet.status):
            self.emit(kind, row)

    def _owned_mask(self, who: str, rows: np.ndarray, owned: np.ndarray) -> np.ndarray:
        """(K,) bool: which of `rows` `who` flies (the last answer's, while its rows stay the same)."""
        last = self._owned_checks.get(who)
        if last is not None and np.array_equal(last[0], owned) and np.array_equal(last[1], rows):
            return last[2]
        mine = np.isin(rows, owned)
        self._owned_checks[who] = (owned, rows, mine)
        return mine

    def physics(self, next_tick: int) -> None:
        """One control period to `next_tick`: the vehicles fly its physics steps, collisions along all of them.

        What each UAV senses at the new positions is left to `sense`: it changes nothing in
        the frame, so the service runs it once the frame is out, while the agents work on it.
        """
        f = self.fleet
        start_ns = self.sim_time_ns(next_tick - 1)
        before = f.status.copy()
        with self.timer.stage("physics"):
            path = self.flight.fly(self.substeps)
        with self.timer.stage("neighbours"):
            pairs = self.neighbours.contact_candidates(path.position, np.flatnonzero(path.moving))
        with self.timer.stage("collisions"):
            place = partial(self._place_movers, start_ns) if len(self.movers) else None
            hits = collisions.detect(self.scene, f.names, f.radius_m, path, pairs, place)
        counted = path.moving[None, :] & (path.position[1:, :, 2] > 0.0)  # (M, N): airborne and flying
        for hit in hits:
            counted[hit.step + 1:, hit.row] = False  # a collided UAV counts up to the step that hit
            row = hit.row
            if f.status[row] & COLLIDED:
                continue
            f.status[row] |= COLLIDED
            f.position[row] = path.position[hit.step + 1, row]  # it stops where the step that hit ended
            f.stop(np.array([row]))
            if f.position[row, 2] > 0.0:
                f.status[row] |= AIRBORNE
            else:
                f.status[row] &= ~np.uint32(AIRBORNE)
            self.emit(EventKind.EVENT_COLLIDED, row, other=hit.other,
                      at_ns=start_ns + (hit.step + 1) * self.physics_step_ns)
        for kind, row in status_events(before, f.status):
            self.emit(kind, row)
        self._period = (path.position, counted, start_ns, self.sim_time_ns(next_tick))

    def _observe_period(self) -> None:
        """The last period's safety metrics and zone crossings (nothing in the frame depends on them: `sense`
        runs them once the frame is out, off the lockstep's critical path)."""
        if self._period is None:
            return
        (position, counted, start_ns, end_ns), self._period = self._period, None
        f = self.fleet
        with self.timer.stage("separation"):
            safety = self.separation.along(position, counted, start_ns)
            if self.separation.conflicts_due(end_ns):
                now = f.flying & (f.position[:, 2] > 0.0)
                safety = Transitions.joined([safety, self.separation.detect_conflicts(f.position, f.velocity, now,
                                                                                      end_ns)])
            self.emit_pairs(safety)
        with self.timer.stage("airspace"):
            for change in self.zones.along(position, counted, start_ns):
                self.emit_zone(change, start_ns + (change.step + 1) * self.physics_step_ns)

    def emit_zone(self, change: ZoneChange, at_ns: int) -> None:
        """A UAV's entry into (or exit from) a zone of the airspace, at `at_ns`."""
        zone = self.zones.zones[change.zone]
        kind = EventKind.EVENT_ZONE_ENTERED if change.entered else EventKind.EVENT_ZONE_LEFT
        self.emit(kind, change.row, other=zone.name, detail=zone.kind + (f", {change.why}" if change.why else ""),
                  at_ns=at_ns)

    def emit_pairs(self, t: Transitions) -> None:
        """The safety metrics' starts and ends, as columns of the next batch's PairEvents."""
        if not len(t):
            return
        pairs, ids = self._pending.pairs, self.fleet.ids
        pairs.kind.extend(t.kind.tolist())
        pairs.uav.extend(ids[t.a].tolist())
        pairs.other_uav.extend(ids[t.b].tolist())
        pairs.sim_time_ns.extend(t.at_ns.tolist())
        pairs.distance_m.extend(t.distance_m.tolist())
        pairs.severity.extend(t.severity.tolist())
        pairs.time_to_los_s.extend(t.time_to_los_s.tolist())
        pairs.open_at_end.extend(t.open_at_end.tolist())

    def finish(self, tick: int) -> None:
        """At the run's end: what is still open (losses of separation, NMACs, conflicts, UAVs inside zones) ends
        now, and each UAV that came within reach of another gets its least separation of the run
        (EVENT_MIN_SEPARATION, the nearest UAV then as `other`)."""
        self._observe_period()
        f, end_ns = self.fleet, self.sim_time_ns(tick)
        self.emit_pairs(self.separation.finish(end_ns))
        for change in self.zones.finish():
            self.emit_zone(change, end_ns)
        rows = np.flatnonzero(np.isfinite(self.separation.least_m))
        nearest = self.separation.nearest[rows]
        self.emit_rows([EventKind.EVENT_MIN_SEPARATION] * rows.size, rows.tolist(), [f.names[n] for n in nearest.tolist()],
                       [""] * rows.size)
        events = self._pending.events[len(self._pending.events) - rows.size:]
        for event, least_m, other in zip(events, self.separation.least_m[rows].tolist(), f.ids[nearest].tolist()):
            event.distance_m, event.other_uav, event.sim_time_ns = least_m, other, end_ns

    def _place_movers(self, start_ns: int, step: int) -> None:
        """The moving objects where they are at the end of physics step `step` of the period from `start_ns`."""
        when_s = ns_to_s(start_ns + (step + 1) * self.physics_step_ns)
        self.scene.move_to(self.movers.indexes, self.movers.positions(when_s))

    def frame(self, tick: int, answered: list[str], lockstep: bool = True) -> StateFrame:
        """The state frame of `tick`; `answered`: the participants whose answers it follows."""
        f = self.fleet
        self.lost_unshown = False
        return StateFrame(tick=tick, sim_time_ns=self.sim_time_ns(tick), step_ns=self.step_ns, lockstep=lockstep,
                          answered=tuple(answered), ids=f.ids, position=f.position, velocity=f.velocity,
                          status=f.status, battery=f.battery, yaw=f.yaw_rad, thrust=f.thrust_mean_n,
                          physics_step_ns=self.physics_step_ns)

    def sense(self) -> None:
        """Detections and losses of sight among the UAVs flying now (as events), then the last period's safety
        metrics and zone crossings."""
        f = self.fleet
        with self.timer.stage("sensing"):
            flying = f.flying
            # the UAVs that collided this tick have left the sky: only those still flying sense or are sensed,
            # and a powered-off UAV's sensors are off (it is sensed, it senses nothing)
            near = self.neighbours.pairs(f.position, np.flatnonzero(flying))
            changes = self.sensing.update(f.position, flying, near, (f.status & POWERED) != 0)
        entered = changes.entered.tolist()
        self.emit_rows(np.where(changes.entered, DETECTED, OUT_OF_RANGE).tolist(), changes.rows.tolist(), changes.others,
                       [f"{d:.2f} m" if e else "" for d, e in zip(changes.distance_m.tolist(), entered)])
        self._observe_period()

    # --- the run around it -------------------------------------------------------------------

    def mark_lost(self, rows: np.ndarray) -> None:
        """Rows whose host was lost: LOST from the next frame on."""
        if rows.size:
            self.fleet.mark_lost(rows)
            self.lost_unshown = True

    def all_done(self) -> bool:
        """Every UAV done, and shown so (a host lost now: its UAVs' next frame shows them LOST)."""
        return bool(self.fleet.done.all()) and not self.lost_unshown

    def how_done(self) -> str:
        """What the UAVs' ends were, for the run's end reason: ALL_DONE when every one finished its plan; else the
        counts of those that finished, collided and were lost (ALL_GONE when none finished)."""
        status = self.fleet.status
        lost = (status & LOST) != 0
        collided = ((status & COLLIDED) != 0) & ~lost
        finished = int((~lost & ~collided).sum())
        counts = ", ".join(f"{n} {what}" for n, what in ((finished, "finished"), (int(collided.sum()), "collided"),
                                                          (int(lost.sum()), "lost")) if n)
        self.none_finished_lost = finished == 0 and bool(lost.any())
        if not collided.any() and not lost.any():
            return ALL_DONE
        return f"{ALL_GONE} ({counts})" if finished == 0 else f"{ALL_DONE} ({counts})"

    def start_inside_objects(self) -> None:
        """A UAV placed inside an object starts collided (the scenario author is told in the log)."""
        f = self.fleet
        inside = self.scene.inside(f.position, float(f.radius_m.max()) if f.size else 0.0)
        for row in np.flatnonzero(inside >= 0):
            name = self.scenario.objects[int(inside[row])].name
            log.warning("%s starts inside %s", f.names[row], name)
            f.status[row] |= COLLIDED
            self.emit(EventKind.EVENT_COLLIDED, int(row), other=name, detail="placed inside the object")
