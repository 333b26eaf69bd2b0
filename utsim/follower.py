"""A service that follows the world's frames and answers each after the agent hosts' steps of the tick before:
the medium and the U-space service.

On StateFrame k the follower takes the AgentSteps of tick k-1 (lockstep: it waits for exactly
the agent hosts the frame lists as answered; real time: every step of an earlier tick that
arrived and was not handled yet) and hands them to its service's `answer`, which publishes
the service's answer to tick k. Frames, the run's end and the world's departure come through
one queue in arrival order; agent steps that fail the checks (a host's key, UAVs and sites of
the run) are dropped and counted, never acted on. See docs/protocol.md.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import zenoh

from utsim.arrivals import StepArrivals
from utsim.clock import OVERTAKEN_FRAMES_WAIT_S, TickGuard
from utsim.errors import UtsimError, WireError
from utsim.garbage import DropCounter
from utsim.keys import Keys, participant
from utsim.messages import AgentStep, RunEnd, StateFrame, parse
from utsim.participant import Presence, WorldWatch, declare_alive
from utsim.seal import RunSeal
from utsim.service import EXIT_INTERRUPTED, ended_after_goodbye
from utsim.zconfig import LEASE_S, subscriber

log = logging.getLogger(__name__)

POLL_S = 0.2
"""How often the serving loop looks at its stop event, seconds."""

Answer = Callable[[StateFrame, list[AgentStep], list[str]], None]
"""A service's work on frame k: the AgentSteps of tick k-1 taken, and the agent hosts it answers (sorted)."""


class _WorldGone:
    """Marker queued when the world's liveliness token disappears."""


class _End:
    """Marker queued behind the last frame when RunEnd arrives."""

    def __init__(self, run_end: RunEnd) -> None:
        self.run_end = run_end


@dataclass(frozen=True)
class Membership:
    """Who the follower is and what the run holds: its role and name, the run's UAV count and radio sites."""

    role: str
    name: str
    uav_count: int
    site_ids: np.ndarray


class Follower:
    """The frames, steps and end of one run for a service that answers every tick (`answer`)."""

    def __init__(self, session: zenoh.Session, keys: Keys, seal: RunSeal, me: Membership, guard: TickGuard,
                 answer: Answer, wait_timeout_s: float, lease_s: float = LEASE_S, world_wait_s: float = 60.0) -> None:
        self._session = session
        self._keys = keys
        self._seal = seal
        self.me = me
        self.guard = guard
        self._answer = answer
        self._wait_timeout_s = wait_timeout_s
        self._lease_s = lease_s
        self._world_wait_s = world_wait_s
        self._arrivals = StepArrivals()
        self._frames: queue.Queue[StateFrame | _End | _WorldGone] = queue.Queue()
        self.drops = DropCounter(log)
        self._last_tick: int | None = None
        self._hosts_present: Presence | None = None
        self._world: WorldWatch | None = None
        self._seen_hosts: set[str] = set()
        self.ticks_handled = 0

    @property
    def who(self) -> str:
        return participant(self.me.role, self.me.name)

    # zenoh callbacks: decode, hand over, never raise on garbage ---------------------------

    def _on_frame(self, sample: zenoh.Sample) -> None:
        try:
            frame = StateFrame.decode(self._seal.opened(sample))
        except WireError as exc:
            self.drops.drop(str(sample.key_expr), exc)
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
            if step.ids.size and (int(step.ids.min()) < 1 or int(step.ids.max()) > self.me.uav_count):
                raise WireError(f"AgentStep of {host} names UAVs outside 1..{self.me.uav_count}")
            if step.sites.size and not np.isin(step.sites, self.me.site_ids).all():
                raise WireError(f"AgentStep of {host} runs radio sites the scenario does not have")
            if not np.isin(step.transmissions.sender, np.concatenate([step.ids, step.sites])).all():
                raise WireError(f"AgentStep of {host} transmits for UAVs or sites it does not run")
            if any(intent.uav not in step.ids for intent in step.intents):
                raise WireError(f"AgentStep of {host} submits intents for UAVs it does not fly")
        except (WireError, UtsimError, IndexError) as exc:
            self.drops.drop(key, exc)
            return
        if self._hosts_present is not None:
            self._hosts_present.heard(f"agents/{step.host}")
        self._arrivals.put(step)

    def _on_end(self, sample: zenoh.Sample) -> None:
        try:
            run_end = parse(RunEnd, self._seal.opened(sample))
        except WireError as exc:
            self.drops.drop(str(sample.key_expr), exc)
            return
        refused = self.guard.end(run_end.tick, run_end.sim_time_ns, run_end.reason)
        if refused:  # checked before the lockstep wait is woken for good: an empty sample parses as a RunEnd
            self.drops.drop(str(sample.key_expr), refused)
            return
        self._frames.put(_End(run_end))
        self._arrivals.close()

    # serving --------------------------------------------------------------------------------

    def serve(self, stop: threading.Event | None = None) -> int:
        """Subscribe, declare liveliness, handle frames until RunEnd (0), the world is lost (1) or `stop` (130)."""
        subs: list[zenoh.ext.AdvancedSubscriber[None] | zenoh.Subscriber[None] | Presence] = [
            subscriber(self._session, self._keys.agent_steps(), self._on_step),
            subscriber(self._session, self._keys.state, self._on_frame),
            subscriber(self._session, self._keys.end, self._on_end),
        ]
        self._world = WorldWatch(self._session, self._keys, lambda: self._frames.put(_WorldGone()), self._lease_s,
                                 self._world_wait_s, self.guard.allow_jump)
        subs.append(self._world)
        self._hosts_present = Presence(self._session, self._keys, "agents", self._arrivals.wake, self._lease_s)
        subs.append(self._hosts_present)
        token = declare_alive(self._session, self._keys, self.me.role, self.me.name)
        log.info("%s serving run %s", self.who, self._keys.run_id)
        try:
            return self._loop(stop)
        finally:
            for sub in subs:
                sub.undeclare()
            token.undeclare()

    def _loop(self, stop: threading.Event | None) -> int:
        assert self._world is not None
        while True:
            if stop is not None and stop.is_set():
                return EXIT_INTERRUPTED
            try:
                item = self._frames.get(timeout=POLL_S)
            except queue.Empty:
                if self._world.given_up():
                    log.error("%s: the world stayed cut off after %d ticks", self.who, self.ticks_handled)
                    return 1
                continue
            if isinstance(item, _WorldGone):
                if ended_after_goodbye(self._next, lambda late: isinstance(late, _End)):
                    return 0
                log.error("%s: the world is gone after %d ticks", self.who, self.ticks_handled)
                return 1
            if isinstance(item, _End):
                end = item.run_end
                refused = self.guard.end(end.tick, end.sim_time_ns, end.reason)
                if refused:  # frames handled since it arrived overtook it: the run goes on, and so does the wait
                    self.drops.drop(self._keys.end, refused)
                    self._arrivals.reopen()
                    continue
                self._handle_through(end.tick)
                log.info("%s: run ended at tick %d (%s); %d ticks handled, %d samples dropped", self.who, end.tick,
                         end.reason, self.ticks_handled, self.drops.total)
                return 0
            self.handle(item)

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

    def handle(self, frame: StateFrame) -> bool:
        """Take the agent steps due on `frame` and answer it; False when the frame does not continue the run."""
        if self.who not in frame.answered:
            self.guard.allow_jump()  # the world went on without this service (it was lost): it may skip ticks
        refused = self.guard.frame(frame.tick, frame.sim_time_ns, frame.step_ns, frame.lockstep, frame.ids)
        if refused:
            self.drops.drop(self._keys.state, refused)
            return False
        self._last_tick = frame.tick
        answered = sorted({p.split("/", 1)[1] for p in frame.answered if p.startswith("agents/")})
        if frame.lockstep:
            hosts = answered
            gone = self._hosts_present.gone if self._hosts_present is not None else frozenset
            steps = self._arrivals.lockstep(frame.tick - 1, hosts, self._wait_timeout_s,
                                            gone) if frame.tick else []
            missing = set(hosts) - {s.host for s in steps}
            if missing:
                left = sorted(h for h in missing if f"agents/{h}" in gone())
                log.warning("tick %d: no AgentStep %d from %s %s", frame.tick, frame.tick - 1,
                            ", ".join(sorted(missing)), f"(its liveliness token went: {', '.join(left)})" if left
                            else f"within {self._wait_timeout_s:.1f} s")
        else:
            steps = self._arrivals.realtime(frame.tick)
            hosts = sorted(set(answered) | self._seen_hosts | {s.host for s in steps})
        self._seen_hosts.update(s.host for s in steps)
        self._answer(frame, steps, hosts)
        self.ticks_handled += 1
        return True
