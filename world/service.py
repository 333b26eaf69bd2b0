"""The world service: the participants, their answers, the lockstep barrier and the publishing around the
world's simulation (world.core: the scene, the vehicles and their inner loop, collisions, sensing).

``main(config, zenoh_options)`` runs one scenario to its end and returns the exit code.
One tick is one control period: the answers to frame k are collected, the simulation takes
them and flies the period's physics steps, and frame k+1 goes out, then what the UAVs sense
and the tick's events. See docs/protocol.md for the tick protocol.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import zenoh

from utsim import wire
from utsim.clock import Inbox, ns_to_s, s_to_ns
from utsim.errors import JoinError, UtsimError, WireError
from utsim.garbage import DropCounter
from utsim.keys import Keys, participant
from utsim.messages import (
    LOST,
    AgentStep,
    EventKind,
    JoinReply,
    JoinRequest,
    RecorderStep,
    RunEnd,
    parse,
)
from utsim.participant import BEAT_S, TOKEN_GRACE_S, WORLD, Alive, declare_alive, fell_silent
from utsim.scenario import Scenario, dumps, load
from utsim.seal import RunSeal
from utsim.service import EXIT_INTERRUPTED, service_session
from utsim.signals import sigterm_as_interrupt
from utsim.stats import StageTimer
from utsim.zconfig import EVENT_CACHE, ZenohOptions, cached_publisher, lease_for, subscriber
from world.config import WorldConfig
from world.core import Simulation
from world.fleet import Fleet
from world.participants import LAGGED_ROLES, Departures, Member, RecorderWatch, Registry, within
from world.progress import ProgressFile
from world.scene import Scene

log = logging.getLogger(__name__)

END_SILENCE_S = 3 * BEAT_S
"""A participant not heard for this long when the run ends is cut off, not leaving (it beats every BEAT_S)."""
LEAVE_WAIT_S = END_SILENCE_S + BEAT_S
"""After RunEnd, how long the world stays for the participants to leave (each leaves once it has the RunEnd):
long enough to tell one cut off just before the end, not yet silent for END_SILENCE_S."""
PROGRESS_EVERY_S = 1.0
"""Wall seconds between two rewrites of the progress file."""

RECORDER_LOST = "recorder lost"
"""The end reason of a run whose recorder went and did not come back within the answer timeout."""
USPACE_LOST = "U-space service lost"
"""The end reason of a run whose U-space service went: its approvals went with it, and no flight may take off
without one (docs/uspace.md)."""
TOKEN_GONE = "its liveliness token disappeared"
"""Why a participant is lost when its token goes (between ticks, or while the world waits for its answer)."""


@dataclass
class World:
    """Everything the tick loop touches; built by `main`, stepped by `run`."""

    config: WorldConfig
    scenario: Scenario
    scenario_xml: bytes
    keys: Keys
    session: zenoh.Session
    fleet: Fleet
    scene: Scene
    registry: Registry
    answers: Inbox[AgentStep | bytes] = field(default_factory=Inbox)
    """Each participant's answer per tick: an agent host's AgentStep (decoded in the callback), else the payload."""
    garbage: DropCounter = field(default_factory=lambda: DropCounter(log))
    recorder_final: dict[str, bool] = field(default_factory=dict)
    timer: StageTimer = field(default_factory=StageTimer)
    seal: RunSeal = field(default_factory=RunSeal.new)
    """The run's secret: given to each participant admitted, it seals every sample of the run (utsim.seal)."""

    def __post_init__(self) -> None:
        self.seed = self.config.seed if self.config.seed is not None else self.scenario.seed
        self.sim = Simulation(self.scenario, self.fleet, self.scene, self.seed, self.timer)
        """The vehicles, scene, collisions, sensing and their events: what a tick steps (world.core)."""
        self._state = cached_publisher(self.session, self.keys.state, "utsim.v1.StateFrame")
        self._events = cached_publisher(self.session, self.keys.events, "utsim.v1.EventBatch", EVENT_CACHE)
        self._end = cached_publisher(self.session, self.keys.end, "utsim.v1.RunEnd")
        self._heard: dict[str, float] = {}
        """Wall time (monotonic) each participant last answered, or joined."""
        self._link_heard: dict[str, float] = {}
        """Wall time (monotonic) each participant's link last carried its beat (utsim.participant.Beat)."""
        self._leaving: dict[str, threading.Timer] = {}
        """Participants whose token went while they were talking, given TOKEN_GRACE_S to come back."""
        self._ended = False
        """The RunEnd is out: from now on a token that goes is a participant that left."""
        self.recorders = RecorderWatch(self.registry, sum(n for role, n in self.config.expect if role == "recorder"),
                                       self.config.answer_timeout_s, self.config.realtime, self.apply_membership)
        """Whether the run still has the recorders it must have (`--expect recorder:N`)."""
        self.progress = ProgressFile(self.config.progress_path)

    # --- zenoh callbacks: record, never raise -------------------------------------------

    def on_join(self, query: zenoh.Query) -> None:
        try:
            request = parse(JoinRequest, query.payload.to_bytes() if query.payload else b"")
            asked_as = self.keys.joining(str(query.key_expr))
            if asked_as != participant(request.role, request.name):
                raise JoinError(f"a join request for {participant(request.role, request.name)} asked on "
                                f"{query.key_expr}: each participant asks on {self.keys.join_as('<role>', '<name>')}")
            member = self.registry.admit(request.role, request.name, request.share_index, request.share_count)
            reply = JoinReply(accepted=True, run_id=self.keys.run_id, scenario_name=Path(self.scenario.path).name,
                              scenario_xml=self.scenario_xml, seed=self.seed, step_ns=self.sim.step_ns,
                              physics_step_ns=self.sim.physics_step_ns,
                              lockstep=not self.config.realtime, owned_ids=member.owned.tolist(),
                              owned_sites=member.sites.tolist(),
                              scenario_dir=str(Path(self.scenario.path).resolve().parent),
                              run_key=self.seal.secret, answer_timeout_ns=s_to_ns(self.config.answer_timeout_s))
            log.info("admitted %s (%d UAV%s)", member.key, member.owned.size, "" if member.owned.size == 1 else "s")
        except (WireError, JoinError, UtsimError) as exc:
            log.warning("refused a join: %s", exc)
            reply = JoinReply(accepted=False, error=str(exc))
        query.reply(query.key_expr, reply.SerializeToString())

    def on_alive(self, sample: zenoh.Sample) -> None:
        try:
            who = self.keys.participant_of(str(sample.key_expr))
        except UtsimError:
            return
        if not who:
            return
        if sample.kind == zenoh.SampleKind.PUT:
            leaving = self._leaving.pop(who, None)
            if leaving is not None:
                leaving.cancel()
            self.registry.liveliness(who, True)
        elif self._ended:
            if not self._fell_silent_at_end(who):  # one cut off is waited for (`wait_for_leaving`)
                self._left(who)
        elif fell_silent(heard := self._last_heard(who), self.config.link_lease_s):
            if self.registry.is_alive(who) and heard is not None:  # its answer, or the timeout, decides
                log.warning("%s's link closed after %.1f s of silence: waiting for it up to the answer timeout "
                            "(%g s)", who, time.monotonic() - heard, self.config.answer_timeout_s)
        elif who not in self._leaving:
            timer = self._leaving[who] = threading.Timer(TOKEN_GRACE_S, self._grace_over, (who,))
            timer.daemon = True
            timer.start()

    def on_beat(self, sample: zenoh.Sample) -> None:
        who = self.keys.beat_of(str(sample.key_expr))
        if who is not None:
            self._link_heard[who] = time.monotonic()

    def _grace_over(self, who: str) -> None:
        if self._leaving.pop(who, None) is not None:  # (not back in the meantime)
            self._left(who)

    def _left(self, who: str) -> None:
        """`who`'s token went while it was talking (it crashed or ended) and did not come back."""
        self._leaving.pop(who, None)
        self.registry.liveliness(who, False)
        self.answers.wake()  # the tick loop may be waiting for its answer

    def on_step(self, sample: zenoh.Sample) -> None:
        try:
            who = self.keys.participant_of(str(sample.key_expr))
            payload = self.seal.opened(sample)
            tick = wire.first_tick(payload)
            step: AgentStep | bytes = payload
            if who and who.startswith("recorder/"):
                ack = parse(RecorderStep, payload)
                if ack.final:
                    self.recorder_final[who] = True
            elif who and who.startswith("agents/"):
                step = AgentStep.decode(payload, transmissions=False)
                if step.host != who.split("/", 1)[1]:
                    raise WireError(f"AgentStep of host {step.host!r} on {who}'s key")
        except (UtsimError, WireError) as exc:
            self.garbage.drop(str(sample.key_expr), exc)
            return
        if who is None:
            self.garbage.drop(str(sample.key_expr), "not a participant's step key")
            return
        self.answers.put(who, tick, step)
        self._heard[who] = time.monotonic()
        if self.registry.was_lost(who):  # its link came back before its lease ran out (its token never went):
            self.registry.liveliness(who, True)  # it is re-attached with the next membership change

    # --- the tick loop -------------------------------------------------------------------

    def sim_time_ns(self, tick: int) -> int:
        return self.sim.sim_time_ns(tick)

    def publish_events(self, tick: int) -> None:
        batch = self.sim.take_events(tick)
        if batch is not None:
            self.seal.put(self._events, batch.sim_time_ns, batch.SerializeToString())

    def publish_frame(self, tick: int, answered: list[str]) -> None:
        """The tick's state frame (`publish_tick` publishes its events after it)."""
        frame = self.sim.frame(tick, answered, lockstep=not self.config.realtime)
        self.seal.put(self._state, frame.sim_time_ns, frame.encode())

    def wait_for_start(self) -> None:
        deadline = time.monotonic() + self.config.start_timeout_s
        while True:
            self.apply_membership()
            missing = [(role, n - self.registry.count_alive(role)) for role, n in self.config.expect
                       if self.registry.count_alive(role) < n]
            if not missing:
                now = time.monotonic()  # silence counts from the start of the run, not from each join
                self._heard = dict.fromkeys(self._heard, now)
                return
            if time.monotonic() > deadline:
                wanted = ", ".join(f"{n} more {role}" for role, n in missing)
                raise UtsimError(f"participants did not join within {self.config.start_timeout_s:.0f} s: {wanted}")
            time.sleep(0.05)

    def apply_membership(self) -> None:
        appeared, vanished = self.registry.changes()
        for member in appeared:
            self._heard[member.key] = time.monotonic()
            self.sim.emit(EventKind.EVENT_PARTICIPANT_JOINED, other=member.key)
            log.info("%s joined", member.key)
            rows = self.registry.owned_rows(member.key)
            if rows.size and (self.fleet.status[rows] & LOST).any():
                self.fleet.status[rows] &= ~np.uint32(LOST)  # re-attached: they fly on from where they are
                log.info("%s re-attached %d UAVs", member.key, rows.size)
        for member in vanished:
            self.lose(member, TOKEN_GONE)

    def lose(self, member: Member, why: str) -> None:
        self.registry.lose(member.key)
        self.sim.emit(EventKind.EVENT_PARTICIPANT_LOST, other=member.key, detail=why)
        log.warning("%s lost: %s", member.key, why)
        self.sim.mark_lost(self.registry.owned_rows(member.key))

    def collect(self, tick: int) -> dict[str, AgentStep | bytes]:
        """The answers to `tick` of every live participant; silent ones and those whose token went are lost."""
        members = self.registry.alive()
        prompt = [m.key for m in members if m.role not in LAGGED_ROLES]
        if self.config.realtime:
            now = time.monotonic()
            for member in members:  # nobody is waited for, but a participant silent too long is lost
                if now - self._heard.get(member.key, now) > self.config.answer_timeout_s:
                    self.lose(member, f"no answer for {self.config.answer_timeout_s} s")
            latest = {k: self.answers.latest(k) for k in prompt if k in self._heard}
            self.answers.forget_through(tick - 2)
            return {k: v for k, v in latest.items() if v is not None}
        timeout_s, gone = self.config.answer_timeout_s, self.registry.token_gone
        have = self.answers.wait(tick, prompt, timeout_s, gone)
        for member in members:
            if member.role in LAGGED_ROLES:
                wanted = tick - self.config.recorder_lag_ticks
                missing = wanted >= 0 and not self.answers.wait_progress(member.key, wanted, timeout_s, gone)
            else:
                wanted, missing = tick, member.key not in have
            if missing:
                self.lose(member, TOKEN_GONE if member.key in gone() else
                          f"no answer to tick {wanted} within {timeout_s} s")
        self.answers.forget_through(tick - 1)  # lagged roles are tracked by their newest tick alone
        return have

    def take_answers(self, answers: dict[str, AgentStep | bytes]) -> None:
        """The tick's commands applied, and the status changes they make as events."""
        self.sim.take_answers(answers, self.registry.owned_rows)

    def publish_tick(self, tick: int, answered: list[str], sense: bool = True) -> None:
        """StateFrame `tick`, then (`sense`: after a physics step) what the UAVs sense, then the events."""
        with self.timer.stage("publish"):
            self.publish_frame(tick, answered)
        if sense:
            self.sim.sense()
        with self.timer.stage("publish"):
            self.publish_events(tick)

    def end_reason(self, tick: int) -> str | None:
        if self.config.until_s is not None and self.sim_time_ns(tick) >= s_to_ns(self.config.until_s):
            return "until"
        if self.sim.all_done():
            return self.sim.how_done()
        return None

    def run(self) -> RunEnd:
        self.wait_for_start()
        self.sim.sort_pending()
        self.sim.emit(EventKind.EVENT_RUN_STARTED, detail=f"seed={self.seed}")
        tick = 0
        started = next_progress = time.monotonic()
        self.publish_tick(tick, [], sense=False)
        while True:
            with self.timer.stage("wait"):
                answers = self.collect(tick)
            self.timer.tick()
            self.take_answers(answers)
            reason = self.end_reason(tick)
            if reason:
                break
            self.apply_membership()
            if self.recorders.lost():  # after the membership: its participant_lost event is for the one coming back
                reason = RECORDER_LOST
                break
            if self.registry.missing("uspace"):
                reason = USPACE_LOST
                break
            self.sim.physics(tick + 1)
            tick += 1
            if (speed := self.config.paced_speed) is not None:
                due = started + ns_to_s(self.sim_time_ns(tick)) / speed
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            self.publish_tick(tick, sorted(answers))
            if time.monotonic() >= next_progress:
                next_progress = time.monotonic() + PROGRESS_EVERY_S
                self.write_progress(tick, started)
        self.write_progress(tick, started)
        end = RunEnd(tick=tick, sim_time_ns=self.sim_time_ns(tick), reason=reason, answered=sorted(answers))
        self.sim.finish(tick)  # the safety metrics still open end with the run
        self.publish_events(tick)
        self._ended = True  # from now on participants leave: a token that goes is gone
        for who, timer in list(self._leaving.items()):
            timer.cancel()
            self._left(who)
        self.seal.put(self._end, end.sim_time_ns, end.SerializeToString())
        log.info("run ended at t=%.2f s (%s)", ns_to_s(end.sim_time_ns), reason)
        return end

    def write_progress(self, tick: int, started: float) -> None:
        self.progress.write({"tick": tick, "sim_time_s": round(ns_to_s(self.sim_time_ns(tick)), 3),
                             "wall_s": round(time.monotonic() - started, 3), "uavs": self.fleet.size,
                             "done": int(self.fleet.done.sum())})

    def _last_heard(self, who: str) -> float | None:
        """When `who` was last heard (its beat, its answer, or its join), None if never."""
        times = [t for t in (self._link_heard.get(who), self._heard.get(who)) if t is not None]
        return max(times) if times else None

    def _fell_silent_at_end(self, who: str) -> bool:
        """Whether `who` has been silent (no beat, no answer) for longer than its beats allow: cut off."""
        heard = self._last_heard(who)
        return heard is not None and time.monotonic() - heard > END_SILENCE_S

    def wait_for_leaving(self) -> None:
        """Stay until every participant has left, or been waited for long enough (`Departures`): closing at once
        could drop the RunEnd, and one cut off when the run ended fetches it from the cache once its link is back.
        """
        staying = sorted(m.key for m in self.registry.alive())
        departures = Departures(since=time.monotonic(), leave_s=LEAVE_WAIT_S, silence_s=END_SILENCE_S,
                                answer_timeout_s=self.config.answer_timeout_s)

        def waited_for(who: str) -> bool:
            known = who in departures.cut
            waiting = departures.waiting_for(who, time.monotonic(), self._last_heard(who),
                                             who in self.registry.token_gone())
            if who in departures.cut and not known:
                log.warning("waiting up to the answer timeout (%g s) for %s, cut off at the end of the run",
                            self.config.answer_timeout_s, who)
            return waiting

        within(self.config.answer_timeout_s + END_SILENCE_S + 2 * LEAVE_WAIT_S,
                lambda: not any([waited_for(w) for w in staying]))


def main(config: WorldConfig, zenoh_options: ZenohOptions) -> int:
    """Run the world for one scenario; returns 0 when the run reached its end."""
    config = replace(config, link_lease_s=zenoh_options.link_lease_s)
    if config.link_lease_s <= config.answer_timeout_s:
        log.warning("the link lease (%g s) is not longer than --timeout (%g s): a link cut for longer than the lease "
                    "is closed and may lose what it held; give every service of the run --lease %g (utsim run does)",
                    config.link_lease_s, config.answer_timeout_s, lease_for(config.answer_timeout_s))
    scenario = load(config.scenario_path).with_control_period(config.control_period_s)
    if scenario.airspace.uspace is not None and not any(role == "uspace" for role, _ in config.expect):
        config = replace(config, expect=(*config.expect, ("uspace", 1)))  # no flight may go without it
    xml = dumps(scenario)  # self-contained: catalogue types inline, so other machines need no files
    keys = Keys(config.run_id)
    fleet = Fleet.from_scenario(scenario)
    radius = float(fleet.radius_m.max()) if fleet.size else 0.0
    scene = Scene(scenario.objects, inflate_m=radius)
    try:
        with sigterm_as_interrupt(), service_session("world", zenoh_options) as session:
            registry = Registry(fleet.size, len(scenario.radio_sites))
            world = World(config, scenario, xml, keys, session, fleet, scene, registry)
            world.sim.start_inside_objects()
            handles: list[zenoh.ext.AdvancedSubscriber[None] | zenoh.Subscriber[None] | zenoh.Queryable[None]
                          | Alive] = [
                subscriber(session, keys.any_step, world.on_step),
                session.declare_subscriber(keys.any_beat(), world.on_beat),
                session.liveliness().declare_subscriber(keys.any_alive, world.on_alive, history=True),
                session.declare_queryable(keys.join, world.on_join),
                declare_alive(session, keys, *WORLD),
            ]
            log.info("world of %s: %d UAVs, %d objects, run %s", scenario.name, fleet.size, len(scenario.objects),
                     config.run_id)
            try:
                end = world.run()
                world.recorders.wait_final(world.recorder_final, config.end_timeout_s)
                world.wait_for_leaving()
            finally:
                world.timer.write(config.stats_path)
            for handle in handles:
                handle.undeclare()
        if end.reason == RECORDER_LOST:
            log.error("the run ended unrecorded from where %s went", ", ".join(registry.missing("recorder")))
            return 1
        if end.reason == USPACE_LOST:
            log.error("the run ended when %s went: its flights cannot be authorised", ", ".join(
                registry.missing("uspace")))
            return 1
        if world.sim.none_finished_lost:  # (all collided is an outcome, not a failure)
            log.error("no UAV finished its plan: %s", end.reason)
            return 1
        return 0
    except KeyboardInterrupt:
        log.info("interrupted")
        return EXIT_INTERRUPTED
    finally:
        scene.close()
