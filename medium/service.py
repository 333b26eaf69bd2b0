"""The Space Communication Medium service: who hears what, tick by tick.

On StateFrame k the medium takes the AgentSteps of tick k-1 (lockstep: waits for
exactly the agent hosts the frame lists as answered; real time: every step of an
earlier tick that arrived and was not handled yet), delivers their transmissions with
frame k positions, publishes one DeliveryBatch per answered agent host (possibly
empty; in real time also to every host it has heard from) and then its MediumStep k.
See docs/protocol.md.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import replace

import numpy as np
import zenoh

from medium.arrivals import StepArrivals
from medium.channel import Channel
from medium.config import MediumConfig
from medium.delivery import HostMap, Sites, TickOutput, deliver, gather, tx_ranges_by_id
from medium.latency import Held
from medium.range import ReachModel
from utsim.clock import OVERTAKEN_FRAMES_WAIT_S, TickGuard, s_to_ns
from utsim.errors import UtsimError, WireError
from utsim.garbage import DropCounter
from utsim.keys import Keys
from utsim.messages import AgentStep, RunEnd, StateFrame, parse
from utsim.participant import Presence, WorldWatch, declare_alive, input_wait_s, world_wait_s
from utsim.scenario import Scenario
from utsim.seal import RunSeal, from_join
from utsim.service import EXIT_INTERRUPTED, Joined, ended_after_goodbye, participate
from utsim.stats import StageTimer
from utsim.zconfig import LEASE_S, ZenohOptions, cached_publisher, subscriber

log = logging.getLogger(__name__)

ROLE = "medium"
POLL_S = 0.2
"""How often the serving loop looks at its stop event, seconds."""


class _WorldGone:
    """Marker queued when the world's liveliness token disappears."""


class _End:
    """Marker queued behind the last frame when RunEnd arrives."""

    def __init__(self, run_end: RunEnd) -> None:
        self.run_end = run_end


class Medium:
    """The medium's state and zenoh plumbing for one run; `serve` runs it."""

    def __init__(self, session: zenoh.Session, keys: Keys, config: MediumConfig, scenario: Scenario,
                 channel: Channel, seal: RunSeal, lockstep: bool = True, lease_s: float = LEASE_S,
                 world_wait_s: float = 60.0) -> None:
        self._lease_s = lease_s
        self._world_wait_s = world_wait_s
        self._session = session
        self._seal = seal
        self._keys = keys
        self._config = config
        self._channel = channel
        self._held = Held()
        self._tx_range_by_id = tx_ranges_by_id(scenario)
        self._sites = Sites.of(scenario)
        self._hosts = HostMap()
        self._seen_hosts: set[str] = set()
        self._arrivals = StepArrivals()
        self._frames: queue.Queue[StateFrame | _End | _WorldGone] = queue.Queue()
        self._drops = DropCounter(log)
        self._publishers: dict[str, zenoh.ext.AdvancedPublisher] = {}
        self._last_tick: int | None = None
        self._hosts_present: Presence | None = None
        self._world: WorldWatch | None = None
        self.ticks_handled = 0
        self.timer = StageTimer()
        self._guard = TickGuard(s_to_ns(scenario.control_period_s), len(scenario.uavs), lockstep)
        self._uav_count = len(scenario.uavs)

    # zenoh callbacks: decode, hand over, never raise on garbage ---------------------------

    def _on_frame(self, sample: zenoh.Sample) -> None:
        try:
            frame = StateFrame.decode(self._seal.opened(sample))
        except WireError as exc:
            self._drops.drop(str(sample.key_expr), exc)
            return
        if self._world is not None:
            self._world.heard_world()
        self._frames.put(frame)

    def _on_step(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            host = self._keys.relative(key)[1]
            step = AgentStep.decode(self._seal.opened(sample))
            if step.host != host:
                raise WireError(f"AgentStep of host {step.host!r} published on {key}")
            if step.ids.size and (int(step.ids.min()) < 1 or int(step.ids.max()) > self._uav_count):
                raise WireError(f"AgentStep of {host} names UAVs outside 1..{self._uav_count}")
            if step.sites.size and not np.isin(step.sites, self._sites.ids).all():
                raise WireError(f"AgentStep of {host} runs radio sites the scenario does not have")
            if not np.isin(step.transmissions.sender, np.concatenate([step.ids, step.sites])).all():
                raise WireError(f"AgentStep of {host} transmits for UAVs or sites it does not run")
        except (WireError, UtsimError, IndexError) as exc:
            self._drops.drop(key, exc)
            return
        if self._hosts_present is not None:
            self._hosts_present.heard(f"agents/{step.host}")
        self._arrivals.put(step)

    def _on_end(self, sample: zenoh.Sample) -> None:
        try:
            run_end = parse(RunEnd, self._seal.opened(sample))
        except WireError as exc:
            self._drops.drop(str(sample.key_expr), exc)
            return
        refused = self._guard.end(run_end.tick, run_end.sim_time_ns, run_end.reason)
        if refused:  # checked before the lockstep wait is woken for good: an empty sample parses as a RunEnd
            self._drops.drop(str(sample.key_expr), refused)
            return
        self._frames.put(_End(run_end))
        self._arrivals.close()

    # serving --------------------------------------------------------------------------------

    def serve(self, stop: threading.Event | None = None) -> int:
        """Subscribe, declare liveliness, handle frames until RunEnd (0) or `stop` (130)."""
        subs: list[zenoh.ext.AdvancedSubscriber[None] | zenoh.Subscriber[None] | Presence] = [
            subscriber(self._session, self._keys.agent_steps(), self._on_step),
            subscriber(self._session, self._keys.state, self._on_frame),
            subscriber(self._session, self._keys.end, self._on_end),
        ]
        self._world = WorldWatch(self._session, self._keys, lambda: self._frames.put(_WorldGone()), self._lease_s,
                                 self._world_wait_s, self._guard.allow_jump)
        subs.append(self._world)
        self._hosts_present = Presence(self._session, self._keys, "agents", self._arrivals.wake, self._lease_s)
        subs.append(self._hosts_present)
        token = declare_alive(self._session, self._keys, ROLE, self._config.name)
        log.info("medium %s serving run %s", self._config.name, self._keys.run_id)
        try:
            while True:
                if stop is not None and stop.is_set():
                    return EXIT_INTERRUPTED
                try:
                    item = self._frames.get(timeout=POLL_S)
                except queue.Empty:
                    if self._world.given_up():
                        log.error("medium %s: the world stayed cut off after %d ticks", self._config.name,
                                  self.ticks_handled)
                        return 1
                    continue
                if isinstance(item, _WorldGone):
                    if ended_after_goodbye(self._next, lambda late: isinstance(late, _End)):
                        return 0
                    log.error("medium %s: the world is gone after %d ticks", self._config.name, self.ticks_handled)
                    return 1
                if isinstance(item, _End):
                    end = item.run_end
                    refused = self._guard.end(end.tick, end.sim_time_ns, end.reason)
                    if refused:  # frames handled since it arrived overtook it: the run goes on, and so does the wait
                        self._drops.drop(self._keys.end, refused)
                        self._arrivals.reopen()
                        continue
                    self._handle_through(end.tick)
                    log.info("medium %s: run ended at tick %d (%s); %d ticks handled, %d samples dropped",
                             self._config.name, item.run_end.tick, item.run_end.reason, self.ticks_handled,
                             self._drops.total)
                    return 0
                self.handle(item)
        finally:
            self.timer.write(self._config.stats_path)
            for sub in subs:
                sub.undeclare()
            token.undeclare()
            for pub in self._publishers.values():
                pub.undeclare()
            self._publishers.clear()

    def _handle_through(self, tick: int) -> None:
        """Answer the frames up to `tick`, the run's last, that its RunEnd overtook (waiting a little for them)."""
        deadline = time.monotonic() + OVERTAKEN_FRAMES_WAIT_S
        while self._last_tick is None or self._last_tick < tick:
            left = deadline - time.monotonic()
            try:
                item = self._frames.get(timeout=left) if left > 0 else None
            except queue.Empty:
                item = None
            if item is None:
                return
            if isinstance(item, StateFrame):
                self.handle(item)

    def _next(self, timeout_s: float) -> object | None:
        """The next frame, end or goodbye within `timeout_s`; None if none came."""
        try:
            return self._frames.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def handle(self, frame: StateFrame) -> TickOutput | None:
        """Deliver the transmissions due on `frame` and publish the tick's answers."""
        if f"{ROLE}/{self._config.name}" not in frame.answered:
            self._guard.allow_jump()  # the world went on without this medium (it was lost): it may skip ticks
        refused = self._guard.frame(frame.tick, frame.sim_time_ns, frame.step_ns, frame.lockstep, frame.ids)
        if refused:
            self._drops.drop(self._keys.state, refused)
            return None
        self._last_tick = frame.tick
        answered = sorted({p.split("/", 1)[1] for p in frame.answered if p.startswith("agents/")})
        if frame.lockstep:
            hosts = answered
            gone = self._hosts_present.gone if self._hosts_present is not None else frozenset
            steps = self._arrivals.lockstep(frame.tick - 1, hosts, self._config.wait_timeout_s,
                                            gone) if frame.tick else []
            missing = set(hosts) - {s.host for s in steps}
            if missing:
                left = sorted(h for h in missing if f"agents/{h}" in gone())
                log.warning("tick %d: no AgentStep %d from %s %s", frame.tick, frame.tick - 1,
                            ", ".join(sorted(missing)), f"(its liveliness token went: {', '.join(left)})" if left
                            else f"within {self._config.wait_timeout_s:.1f} s")
        else:
            steps = self._arrivals.realtime(frame.tick)
            hosts = sorted(set(answered) | self._seen_hosts | {s.host for s in steps})
        self.timer.tick()
        out = self.deliver_tick(frame, steps, hosts)
        if out.unroutable:
            log.debug("tick %d: %d deliveries to UAVs of hosts not answered", frame.tick, out.unroutable)
        with self.timer.stage("publish"):
            for host, batch in out.batches.items():
                self._seal.put(self._publisher(self._keys.deliveries(self._config.name, host)), frame.sim_time_ns,
                               batch.encode())
            self._seal.put(self._publisher(self._keys.step(ROLE, self._config.name)), frame.sim_time_ns,
                           out.step.encode())
        self.ticks_handled += 1
        if out.step.msg_ids.size:
            log.debug("tick %d: %d messages, %d deliveries", frame.tick, out.step.msg_ids.size,
                      int(np.sum(out.step.delivered)))
        return out

    def deliver_tick(self, frame: StateFrame, steps: list[AgentStep], hosts: list[str]) -> TickOutput:
        """The tick's work once its inputs are in: the transmissions of `steps` delivered on `frame`, to `hosts`."""
        steps = list(steps)
        for i, step in enumerate(steps):
            refused = self._hosts.update(step)
            if refused:  # its transmissions for what it does not run are not passed on
                self._drops.drop(self._keys.step("agents", step.host),
                                 f"{step.host} names {refused} UAVs or sites another host runs")
                own = self._hosts.code(step.host)
                mine = self._hosts.codes_of(step.transmissions.sender) == own
                steps[i] = replace(step, transmissions=step.transmissions.take(mine))
            self._seen_hosts.add(step.host)
        with self.timer.stage("deliveries"):
            return deliver(frame, self._config.name, gather(steps), hosts, self._tx_range_by_id, self._hosts,
                           self._channel, self._held, self._sites)

    def _publisher(self, key: str) -> zenoh.ext.AdvancedPublisher:
        pub = self._publishers.get(key)
        if pub is None:
            pub = cached_publisher(self._session, key, self._keys.message_type(key))
            self._publishers[key] = pub
        return pub


def main(config: MediumConfig, zenoh_options: ZenohOptions, *, stop: threading.Event | None = None,
         model: ReachModel | None = None) -> int:
    """Run the medium until RunEnd (0), an interrupt or `stop` (130); a failure raises (utsim.service).

    `stop` lets an embedding program (or a test) end the service from another thread;
    `model` replaces the range stage of the scenario's channel.
    """
    def serve(joined: Joined) -> int:
        reply, scenario = joined.reply, joined.scenario
        served = replace(config, wait_timeout_s=input_wait_s(reply, config.wait_timeout_s))
        if reply.step_ns:  # the run's tick, as the world says (it may override the file's control period)
            scenario = replace(scenario, control_period_s=reply.step_ns / 1e9)
        log.info("medium %s joined run %s: scenario %s, %d UAVs", config.name, config.run_id, scenario.name,
                 len(scenario.uavs))
        channel = Channel.for_scenario(scenario, seed=int(reply.seed))
        if model is not None:
            channel = replace(channel, reach_model=model)
        return Medium(joined.session, joined.keys, served, scenario, channel, from_join(reply.run_key),
                      reply.lockstep, zenoh_options.link_lease_s, world_wait_s(reply, config.join_timeout_s)).serve(stop)

    return participate(ROLE, config.name, config.run_id, zenoh_options, serve, join_timeout_s=config.join_timeout_s)
