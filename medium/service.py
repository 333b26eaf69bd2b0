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
import threading
from dataclasses import replace

import numpy as np
import zenoh

from medium.channel import Channel
from medium.config import MediumConfig
from medium.delivery import HostMap, Sites, TickOutput, deliver, gather, tx_ranges_by_id
from medium.latency import Held
from medium.range import ReachModel
from utsim.clock import TickGuard, s_to_ns
from utsim.follower import Follower, Membership
from utsim.keys import Keys
from utsim.messages import AgentStep, StateFrame
from utsim.participant import input_wait_s, world_wait_s
from utsim.scenario import Scenario
from utsim.seal import RunSeal, from_join
from utsim.service import Joined, participate
from utsim.stats import StageTimer
from utsim.zconfig import LEASE_S, ZenohOptions, cached_publisher

log = logging.getLogger(__name__)

ROLE = "medium"


class Medium:
    """The medium's state and zenoh plumbing for one run; `serve` runs it."""

    def __init__(self, session: zenoh.Session, keys: Keys, config: MediumConfig, scenario: Scenario,
                 channel: Channel, seal: RunSeal, lockstep: bool = True, lease_s: float = LEASE_S,
                 world_wait_s: float = 60.0) -> None:
        self._session = session
        self._seal = seal
        self._keys = keys
        self._config = config
        self._channel = channel
        self._held = Held()
        self._tx_range_by_id = tx_ranges_by_id(scenario)
        self._sites = Sites.of(scenario)
        self._hosts = HostMap()
        self._publishers: dict[str, zenoh.ext.AdvancedPublisher] = {}
        self.timer = StageTimer()
        guard = TickGuard(s_to_ns(scenario.control_period_s), len(scenario.uavs), lockstep)
        self.follower = Follower(session, keys, seal, Membership(ROLE, config.name, len(scenario.uavs),
                                                                 self._sites.ids), guard, self._answer,
                                 config.wait_timeout_s, lease_s, world_wait_s)
        self._drops = self.follower.drops

    @property
    def ticks_handled(self) -> int:
        return self.follower.ticks_handled

    def serve(self, stop: threading.Event | None = None) -> int:
        """Handle frames until RunEnd (0), the world is lost (1) or `stop` (130)."""
        try:
            return self.follower.serve(stop)
        finally:
            self.timer.write(self._config.stats_path)
            for pub in self._publishers.values():
                pub.undeclare()
            self._publishers.clear()

    def _answer(self, frame: StateFrame, steps: list[AgentStep], hosts: list[str]) -> None:
        """Deliver the transmissions due on `frame` and publish the tick's answers."""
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
        if out.step.msg_ids.size:
            log.debug("tick %d: %d messages, %d deliveries", frame.tick, out.step.msg_ids.size,
                      int(np.sum(out.step.delivered)))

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
