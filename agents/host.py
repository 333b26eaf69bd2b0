"""The agent host process: join a run, fly the UAVs the world gives it, answer every tick.

``main`` is what ``utsim agents`` (and the tests) call. Per StateFrame k, in order:

1. in lockstep, wait (up to ``wait_timeout_s``) for this host's DeliveryBatch of
   tick k-1 from every medium listed in frame k's ``answered`` (only when the host
   was itself listed in frame k-1, i.e. the media delivered to it); in real time take
   whatever has arrived;
2. take the host's UAV rows from the frame by id and step the autopilots (:meth:`AgentHost.step`);
3. publish AgentStep k (velocity and heading setpoints, flags, battery, transmissions).

It returns 0 on RunEnd and 130 on SIGINT/SIGTERM, after undeclaring everything.
"""

from __future__ import annotations

import contextlib
import json
import logging
import time
from collections.abc import Callable, Collection
from dataclasses import replace
from pathlib import Path

from agents.attach import attach as attach_algorithms
from agents.autopilot import Autopilots
from agents.comms.deliveries import MEDIUM_ROLE, USPACE_ROLE, Deliveries, T, media_of
from agents.comms.link import ROLE, FrameArrived, HostLink, RunEnded, WorldGone
from agents.comms.rows import FrameRows
from agents.config import AgentHostConfig
from agents.mavlink.endpoints import MavlinkEndpoints
from utsim import messages, participant, seal, zconfig
from utsim.clock import DEFAULT_STEP_NS, OVERTAKEN_FRAMES_WAIT_S, TickGuard
from utsim.errors import WireError
from utsim.service import Joined, ended_after_goodbye, participate
from utsim.stats import StageTimer

log = logging.getLogger(__name__)

EXIT_OK = 0
EXIT_WORLD_GONE = 1
POLL_S = 0.5
"""How often the loop wakes while idle (so interrupts are seen promptly)."""
IDLE_POLL_S = 0.05
"""With MAVLink endpoints: how often ground-station input is read while no frame comes."""


class AgentHost:
    """Serves ticks: frames in, steps out, in order, until the run ends."""

    def __init__(self, config: AgentHostConfig, autopilots: Autopilots, link: HostLink,
                 deliveries: Deliveries[messages.DeliveryBatch], step_ns: int = DEFAULT_STEP_NS,
                 endpoints: MavlinkEndpoints | None = None) -> None:
        self.config = config
        self.endpoints = endpoints
        self.autopilots = autopilots
        self.link = link
        self.deliveries = deliveries
        self.step_ns = step_ns or DEFAULT_STEP_NS
        self.rows = FrameRows(autopilots.ids)
        self.me = participant_name(config.name)
        self.last_tick: int | None = None
        self.was_answered = False
        """Whether the last frame handled listed this host in `answered`."""
        self.ticks_served = 0
        self.timer = StageTimer()

    def serve(self) -> int:
        """Handle frames until RunEnd; returns the exit code. The stats are written however it ends."""
        try:
            return self._serve()
        finally:
            if self.endpoints:
                log.info("mavlink: %s", self.endpoints.counters())
            self.timer.write(self.config.stats_path)

    def _serve(self) -> int:
        while True:
            incoming = self.link.next(IDLE_POLL_S if self.endpoints else POLL_S)
            if incoming is None:
                if self.link.world.given_up():
                    log.error("the world stayed cut off; agent host %s stops after %d ticks", self.config.name,
                              self.ticks_served)
                    return EXIT_WORLD_GONE
                if self.endpoints:
                    self.endpoints.poll()
                continue
            if isinstance(incoming, RunEnded):
                end = incoming.end
                self._answer_through(end.tick)
                log.info("run ended at tick %d (%s); served %d ticks, UAVs received %d messages", end.tick,
                         end.reason or "no reason given", self.ticks_served,
                         int(self.autopilots.received.counts.sum()))
                return EXIT_OK
            if isinstance(incoming, WorldGone):
                if ended_after_goodbye(self.link.next, lambda late: isinstance(late, RunEnded)):
                    return EXIT_OK
                log.error("the world is gone; agent host %s stops after %d ticks", self.config.name,
                          self.ticks_served)
                return EXIT_WORLD_GONE
            assert isinstance(incoming, FrameArrived)
            self.handle(incoming.payload)

    def _answer_through(self, tick: int) -> None:
        """Answer the frames up to `tick`, the run's last, that its RunEnd overtook (waiting a little for them)."""
        deadline = time.monotonic() + OVERTAKEN_FRAMES_WAIT_S
        while self.last_tick is None or self.last_tick < tick:
            left = deadline - time.monotonic()
            incoming = self.link.next(left) if left > 0 else None
            if incoming is None:
                return
            if isinstance(incoming, FrameArrived):
                self.handle(incoming.payload)

    def handle(self, payload: bytes) -> None:
        """One StateFrame: wait for its inputs, step the autopilots, publish the answer."""
        try:
            frame = messages.StateFrame.decode(payload)
        except WireError as exc:
            log.warning("ignoring malformed state frame: %s", exc)
            return
        guard = self.link.guard
        if guard is not None and self.me not in frame.answered:
            guard.allow_jump()  # the world went on without this host (it was lost): the frame may skip ticks
        refused = guard.frame(frame.tick, frame.sim_time_ns, frame.step_ns, frame.lockstep, frame.ids) if guard else (
            f"already at tick {self.last_tick}" if self.last_tick is not None and frame.tick <= self.last_tick
            else None)
        if refused:
            log.warning("ignoring state frame %d: %s", frame.tick, refused)
            return
        if self.last_tick is None:
            self.deliveries.start(frame.tick)
            self.link.uspace.start(frame.tick)
        self.timer.tick()
        with self.timer.stage("wait"):
            batches = self._deliveries(frame)
            for answer in self._uspace(frame):
                self.take_uspace(answer)
        step = self.step(frame, batches)
        if self.endpoints:
            self.endpoints.stream(frame.sim_time_ns)
            for sysid, frames_in, frames_out in self.endpoints.frames():
                if frames_in:
                    self.link.publish_mavlink(sysid, "in", frames_in, frame.sim_time_ns)
                if frames_out:
                    self.link.publish_mavlink(sysid, "out", frames_out, frame.sim_time_ns)
        with self.timer.stage("publish"):
            self.link.publish(step, frame.sim_time_ns, self.autopilots.command_events())
        self.was_answered = self.me in frame.answered
        self.last_tick = frame.tick
        self.ticks_served += 1

    def step(self, frame: messages.StateFrame, batches: list[messages.DeliveryBatch]) -> messages.AgentStep:
        """The tick's work once its inputs are in: `batches` taken in, the autopilots stepped on `frame`."""
        for batch in batches:
            self.autopilots.receive(batch)
        observation = self.rows.observe(frame, self.step_ns)
        if self.endpoints:
            with self.timer.stage("mavlink"):
                self.endpoints.poll()  # commands act on the state of the previous tick
        with self.timer.stage("control"):
            if self.autopilots.avoidance is not None:
                self.autopilots.avoidance.see(frame.ids, frame.position, frame.velocity, frame.status)
            command = self.autopilots.step(observation)
        return messages.AgentStep(frame.tick, self.config.name, self.autopilots.ids, command.velocity, command.flags,
                                  command.battery, command.transmissions, self.autopilots.site_ids, command.yaw,
                                  command.intents)

    def take_uspace(self, answer: messages.UspaceStep) -> None:
        """A U-space service's answer taken in; one that is no answer (a constraint that is no zone) is logged."""
        try:
            self.autopilots.take_uspace(answer)
        except WireError as exc:
            log.warning("ignoring the U-space answer of tick %d: %s", answer.tick, exc)

    def _deliveries(self, frame: messages.StateFrame) -> list[messages.DeliveryBatch]:
        return self._answers_of(frame, self.deliveries, MEDIUM_ROLE, self.link.media.gone)

    def _uspace(self, frame: messages.StateFrame) -> list[messages.UspaceStep]:
        return self._answers_of(frame, self.link.uspace, USPACE_ROLE, self.link.services.gone, for_all=True)

    def _answers_of(self, frame: messages.StateFrame, store: Deliveries[T], role: str,
                    gone: Callable[[], Collection[str]], for_all: bool = False) -> list[T]:
        """The answers of tick k-1 of the services of `role` frame k lists, waited for in lockstep when this host
        handled frame k-1 and they answered it (it was in that frame's `answered`; `for_all`: an answer to every
        host, such as a UspaceStep, is waited for whether it was or not)."""
        if frame.tick == 0:
            return []
        if not frame.lockstep:
            return store.available(frame.tick - 1)
        delivered_to_me = (self.was_answered or for_all) and self.last_tick == frame.tick - 1
        timeout = self.config.wait_timeout_s if delivered_to_me else None
        return store.lockstep(frame.tick - 1, media_of(frame.answered, role), timeout, gone)


def participant_name(name: str) -> str:
    return f"{ROLE}/{name}"


def main(config: AgentHostConfig, zenoh_options: zconfig.ZenohOptions) -> int:
    """Run an agent host until the run ends (0) or it is interrupted (130); a failure raises (utsim.service):
    JoinError when no world admits it within join_timeout_s, ScenarioError when the world's scenario does not
    load, AgentError when it is given a UAV the scenario lacks.
    """
    def serve(joined: Joined) -> int:
        reply, loaded = joined.reply, joined.scenario
        served = replace(config, wait_timeout_s=participant.input_wait_s(reply, config.wait_timeout_s))
        autopilots = Autopilots.for_scenario(loaded, list(reply.owned_ids), seed=int(reply.seed),
                                             site_ids=list(reply.owned_sites))
        attach_algorithms(autopilots, loaded, reply.scenario_dir or None, int(reply.seed), config.avoid)
        with contextlib.ExitStack() as closing:
            endpoints: MavlinkEndpoints | None = None
            if config.mavlink.enabled:
                endpoints = closing.enter_context(
                    contextlib.closing(MavlinkEndpoints(autopilots, config.mavlink, [u.name for u in loaded.uavs])))
                ports = endpoints.ports([u.name for u in loaded.uavs])
                log.info("mavlink endpoints: %s", json.dumps(ports))
                if config.mavlink_ports_file:
                    Path(config.mavlink_ports_file).write_text(json.dumps(ports, indent=2) + "\n")
            deliveries: Deliveries[messages.DeliveryBatch] = Deliveries()
            guard = TickGuard(reply.step_ns, len(loaded.uavs), reply.lockstep)
            link = HostLink(joined.session, joined.keys, config.name, deliveries, seal.from_join(reply.run_key),
                            guard, zenoh_options.link_lease_s, participant.world_wait_s(reply, config.join_timeout_s))
            closing.callback(link.close)  # closed first: its token tells the world at once
            if endpoints is not None:
                link.subscribe_mavlink(endpoints.inject)
            link.declare_alive()
            log.info("agent host %s joined run %s: %d UAVs of %s (%s)", config.name, config.run_id,
                     autopilots.ids.size, loaded.name, "lockstep" if reply.lockstep else "real time")
            return AgentHost(served, autopilots, link, deliveries, reply.step_ns, endpoints).serve()

    return participate(ROLE, config.name, config.run_id, zenoh_options, serve, join_timeout_s=config.join_timeout_s,
                       share_index=config.share_index, share_count=config.share_count)


