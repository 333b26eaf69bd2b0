"""The zenoh side of an agent host: what it subscribes to, and what it publishes.

Zenoh callbacks run on zenoh's threads; they only decode what must be routed and
hand it over: state frames and the run end go, in arrival order, into one queue the
host's loop reads; delivery batches go into the Deliveries store.
"""

from __future__ import annotations

import contextlib
import logging
import queue
from collections.abc import Callable
from dataclasses import dataclass

import zenoh
from google.protobuf.message import DecodeError

from agents.comms.deliveries import MEDIUM_ROLE, USPACE_ROLE, Deliveries
from utsim import messages, participant, zconfig
from utsim.clock import TickGuard
from utsim.errors import UtsimError
from utsim.garbage import DropCounter
from utsim.keys import Keys
from utsim.proto.utsim_pb2 import MavlinkFrames
from utsim.seal import RunSeal

log = logging.getLogger(__name__)

ROLE = "agents"


@dataclass(frozen=True)
class FrameArrived:
    """A StateFrame sample, still encoded (the host's loop decodes it)."""

    payload: bytes


@dataclass(frozen=True)
class RunEnded:
    end: messages.RunEnd


class WorldGone:
    """The world's liveliness token disappeared: no frame will come."""


Incoming = FrameArrived | RunEnded | WorldGone


class HostLink:
    """Subscriptions, the in-order event queue and the step publisher of one agent host.

    Declare it before the liveliness token (:meth:`declare_alive`), so nothing the
    world sends after admitting the host is missed. What it takes in must carry the run's
    seal (utsim.seal); what it publishes carries it.
    """

    def __init__(self, session: zenoh.Session, keys: Keys, name: str, deliveries: Deliveries[messages.DeliveryBatch], seal: RunSeal,
                 guard: TickGuard | None = None, lease_s: float = zconfig.LEASE_S,
                 world_wait_s: float = 60.0) -> None:
        self.session = session
        self.seal = seal
        self.refused = DropCounter(log)
        """Samples without the run's seal, by key."""
        self.guard = guard
        self.keys = keys
        self.name = name
        self.deliveries = deliveries
        self.incoming: queue.Queue[Incoming] = queue.Queue()
        self._token: participant.Alive | None = None
        self._subscribers = contextlib.ExitStack()
        """What close() undeclares, after the token."""
        self.uspace: Deliveries[messages.UspaceStep] = Deliveries("U-space answer")
        """The U-space service's UspaceSteps (its decisions, the constraints in force), held as deliveries are."""
        for key, callback in ((keys.state, self._on_state), (keys.end, self._on_end),
                              (keys.deliveries_for(name), self._on_delivery), (keys.uspace_steps(), self._on_uspace)):
            self._subscribers.enter_context(zconfig.subscriber(session, key, callback))
        self.world = participant.WorldWatch(session, keys, self._on_world_gone, lease_s, world_wait_s,
                                            guard.allow_jump if guard is not None else None)
        self.media = participant.Presence(session, keys, MEDIUM_ROLE, deliveries.wake, lease_s)
        """Which media left: the host does not wait for their deliveries."""
        self.services = participant.Presence(session, keys, USPACE_ROLE, self.uspace.wake, lease_s)
        """Which U-space services left: the host does not wait for their answers."""
        step_key = keys.step(ROLE, name)
        self._publisher = zconfig.cached_publisher(session, step_key, keys.message_type(step_key))
        self._mavlink: dict[str, zenoh.Publisher] = {}
        self._events: zenoh.ext.AdvancedPublisher | None = None

    def declare_alive(self) -> None:
        self._token = participant.declare_alive(self.session, self.keys, ROLE, self.name)

    def next(self, timeout_s: float) -> Incoming | None:
        """The next frame or run end, or None after `timeout_s` seconds without one."""
        try:
            return self.incoming.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def publish(self, step: messages.AgentStep, sim_time_ns: int,
                events: list[messages.Event] | None = None) -> None:
        """The tick's command events (if any), then its answer."""
        if events:
            if self._events is None:
                key = self.keys.agent_events(self.name)
                self._events = zconfig.cached_publisher(self.session, key, self.keys.message_type(key),
                                                        zconfig.EVENT_CACHE)
            batch = messages.EventBatch(tick=step.tick, sim_time_ns=sim_time_ns, events=events)
            self.seal.put(self._events, sim_time_ns, batch.SerializeToString())
        self.seal.put(self._publisher, sim_time_ns, step.encode())

    def publish_mavlink(self, sysid: int, direction: str, frames: list[bytes], sim_time_ns: int) -> None:
        """Mirror one tick of a vehicle's raw MAVLink frames on utsim/<run>/mavlink/<sysid>/<direction>."""
        key = self.keys.mavlink(sysid, direction)
        publisher = self._mavlink.get(key)
        if publisher is None:
            publisher = self._mavlink[key] = zconfig.publisher(self.session, key, self.keys.message_type(key))
        payload = MavlinkFrames(sim_time_ns=sim_time_ns, sysid=sysid, frames=frames).SerializeToString()
        publisher.put(payload, attachment=zconfig.sim_time_attachment(sim_time_ns))

    def subscribe_mavlink(self, inject: Callable[[int, list[bytes]], None]) -> None:
        """Hand frames other processes (`utsim mavlink-bridge`) publish on .../mavlink/<sysid>/in to `inject`."""
        def on_frames(sample: zenoh.Sample) -> None:
            try:
                parts = self.keys.relative(str(sample.key_expr))
                frames = MavlinkFrames.FromString(sample.payload.to_bytes())
                sysid = int(parts[1])
            except (UtsimError, DecodeError, ValueError, IndexError) as exc:
                log.warning("ignoring mavlink frames on %s: %s", sample.key_expr, exc)
                return
            inject(sysid, list(frames.frames))

        self._subscribers.enter_context(self.session.declare_subscriber(self.keys.any_mavlink("in"), on_frames,
                                                                        allowed_origin=zenoh.Locality.REMOTE))

    def close(self) -> None:
        """Undeclare the token first (the world stops waiting at once), then everything else."""
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        self._subscribers.close()
        self.world.undeclare()
        self.media.undeclare()
        self.services.undeclare()
        self._publisher.undeclare()
        if self._events is not None:
            self._events.undeclare()
            self._events = None
        for publisher in self._mavlink.values():
            publisher.undeclare()
        self._mavlink = {}

    def _opened(self, sample: zenoh.Sample) -> bytes | None:
        """The payload of a sample sealed for the run; None (logged) for any other."""
        try:
            return self.seal.opened(sample)
        except UtsimError as exc:
            self.refused.drop(str(sample.key_expr), exc)
            return None

    def _on_state(self, sample: zenoh.Sample) -> None:
        payload = self._opened(sample)
        if payload is not None:
            self.world.heard_world()
            self.incoming.put(FrameArrived(payload))

    def _on_world_gone(self) -> None:
        self.incoming.put(WorldGone())
        self.deliveries.close()
        self.uspace.close()

    def _on_end(self, sample: zenoh.Sample) -> None:
        payload = self._opened(sample)
        if payload is None:
            return
        try:
            end = messages.parse(messages.RunEnd, payload)
        except UtsimError as exc:
            log.warning("ignoring malformed RunEnd: %s", exc)
            return
        refused = self.guard.end(end.tick, end.sim_time_ns, end.reason) if self.guard else None
        if refused:
            log.warning("ignoring a RunEnd that does not fit the run: %s", refused)
            return
        self.incoming.put(RunEnded(end))
        self.deliveries.close()
        self.uspace.close()

    def _on_delivery(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        payload = self._opened(sample)
        if payload is None:
            return
        try:
            parts = self.keys.relative(key)
            batch = messages.DeliveryBatch.decode(payload)
        except UtsimError as exc:
            log.warning("ignoring delivery on %s: %s", key, exc)
            return
        medium = f"{MEDIUM_ROLE}/{parts[1]}"
        self.media.heard(medium)
        self.deliveries.put(medium, batch)

    def _on_uspace(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        payload = self._opened(sample)
        if payload is None:
            return
        try:
            name = self.keys.relative(key)[1]
            step = messages.parse(messages.UspaceStep, payload)
            if step.name != name:
                raise UtsimError(f"the UspaceStep of {step.name!r} published on {key}")
        except UtsimError as exc:
            log.warning("ignoring U-space answer on %s: %s", key, exc)
            return
        service = f"{USPACE_ROLE}/{name}"
        self.services.heard(service)
        self.uspace.put(service, step)
