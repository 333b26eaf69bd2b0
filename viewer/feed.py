"""The run as the viewer hears it over zenoh: newest state, recent events, deliveries and message counts.

Zenoh callbacks only copy bytes into bounded buffers (the newest StateFrame replaces the
previous one), so a slow page never pushes back on the run's publishers; everything is
decoded later, at the view's own rate, by :meth:`RunFeed.collect`.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import zenoh

from utsim.errors import UtsimError, WireError
from utsim.garbage import DropCounter
from utsim.keys import Keys
from utsim.messages import KIND_NAMES, DeliveryBatch, EventBatch, EventKind, MediumStep, RunEnd, StateFrame, parse
from utsim.zconfig import read_sim_time

log = logging.getLogger(__name__)

NS = 1_000_000_000
ARC_WINDOW_NS = NS
"""Message arcs show the deliveries of the last second of sim time."""
MAX_ARCS = 2000
"""Arcs per frame at most (the newest)."""
RATE_WINDOW_NS = NS
MAX_PENDING_BATCHES = 256
"""Raw delivery batches kept between two updates; older ones are dropped (and counted)."""
EVENTS_PER_UAV = 30
MESSAGES_KEPT = 20_000
"""Recent deliveries remembered for the UAV panels (sender, receiver, kind, sim time)."""


@dataclass
class Raw:
    key: str
    sim_ns: int | None
    data: bytes
    wall_ns: int


@dataclass
class Update:
    """What :meth:`RunFeed.collect` found since the previous call."""

    frame: StateFrame | None
    arcs: np.ndarray
    """(A, 2) uint32 sender, receiver ids of the deliveries in the last sim second."""
    messages_per_s: float
    realtime_factor: float
    ended: RunEnd | None
    new_events: list[dict[str, object]] = field(default_factory=list)
    restarted: bool = False
    """The frames went back in sim time (a replay's next loop): what was shown starts over."""


def event_name(kind: int) -> str:
    try:
        return EventKind.Name(kind).removeprefix("EVENT_").lower()
    except ValueError:
        return f"kind_{kind}"


class RunFeed:
    """Bounded buffers filled by zenoh callbacks, read by the view's update loop. Thread-safe."""

    def __init__(self, keys: Keys) -> None:
        self.keys = keys
        self._lock = threading.Lock()
        self._state: Raw | None = None
        self._pending: collections.deque[Raw] = collections.deque(maxlen=MAX_PENDING_BATCHES)
        self._dropped_batches = 0
        self._end: bytes | None = None
        self._drops = DropCounter(log)
        self._expect: tuple[int, int] | None = None
        # decoded, owned by the update loop
        self._arcs: collections.deque[tuple[int, np.ndarray]] = collections.deque()
        self._sent: collections.deque[tuple[int, int]] = collections.deque()
        self._pace: collections.deque[tuple[int, int]] = collections.deque()
        self._last_frame_ns = -1
        self.events: dict[int, collections.deque[dict[str, object]]] = {}
        self.messages: collections.deque[tuple[int, int, int, str, int]] = collections.deque(maxlen=MESSAGES_KEPT)
        self._messages_added = 0
        """Deliveries ever added to `messages` (its length stops at MESSAGES_KEPT)."""
        """(sim ns, sender, receiver, kind name, msg id) of recent deliveries."""
        self.ended: RunEnd | None = None
        self.frames_seen = 0

    def expect(self, step_ns: int, uavs: int) -> None:
        """Believe only StateFrames of this step (ns) carrying this many UAVs (from the join reply and scenario).

        Frames are sampled, not followed one by one, and a replay may start again, so ticks
        are not required to follow each other (unlike :class:`utsim.clock.TickGuard`).
        """
        self._expect = (step_ns, uavs)

    def _refusal(self, frame: StateFrame) -> str | None:
        if self._expect is None:
            return None
        step_ns, uavs = self._expect
        if frame.step_ns != step_ns or frame.sim_time_ns != frame.tick * step_ns:
            return f"frame {frame.tick}: step {frame.step_ns} ns, sim time {frame.sim_time_ns} ns; the run's step is {step_ns} ns"
        if frame.ids.size != uavs:
            return f"frame {frame.tick}: {frame.ids.size} UAV rows, the run has {uavs}"
        return None

    # --- zenoh callbacks: copy and return -----------------------------------------------------

    def on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        raw = Raw(str(sample.key_expr), read_sim_time(sample), sample.payload.to_bytes(), time.time_ns())
        with self._lock:
            if raw.key == self.keys.state:
                self._state = raw
                self._pace.append((raw.sim_ns or 0, raw.wall_ns))
            elif raw.key == self.keys.end:
                self._end = raw.data
            else:
                if len(self._pending) == self._pending.maxlen:
                    self._dropped_batches += 1
                self._pending.append(raw)

    def backlog(self) -> tuple[int | None, int]:
        """What arrived and `collect` has not decoded yet: the newest frame's sim time (None: no frame) and how many
        other samples (events, deliveries, medium steps)."""
        with self._lock:
            return (self._state.sim_ns if self._state is not None else None), len(self._pending)

    def subscribe(self, session: zenoh.Session) -> list[zenoh.Subscriber[None]]:
        """Subscribers for state frames, world and agent events, medium steps and deliveries, the run's end."""
        k = self.keys
        exprs = (k.state, k.end, k.events, f"{k.prefix}/agents/*/events", f"{k.prefix}/medium/*/step",
                 f"{k.prefix}/medium/*/deliver/*")
        return [session.declare_subscriber(expr, self.on_sample) for expr in exprs]

    # --- the update loop ------------------------------------------------------------------------

    def collect(self) -> Update:
        """Decode what arrived since the last call: the newest frame, events, deliveries, counts."""
        with self._lock:
            state, self._state = self._state, None
            pending = list(self._pending)
            self._pending.clear()
            end, self._end = self._end, None
            dropped, self._dropped_batches = self._dropped_batches, 0
        if dropped:
            self._drops.drop("deliveries", f"{dropped} batches waited too long for the view")
        new_events: list[dict[str, object]] = []
        messages_before = self._messages_added
        for raw in pending:
            try:
                self._decode(raw, new_events)
            except (WireError, UtsimError) as exc:
                self._drops.drop(raw.key, str(exc))
        frame = None
        restarted = False
        if state is not None:
            try:
                frame = StateFrame.decode(state.data)
                refusal = self._refusal(frame)
                if refusal is not None:
                    self._drops.drop(state.key, refusal)
                    frame = None
            except WireError as exc:
                self._drops.drop(state.key, str(exc))
        if frame is not None:
            if frame.sim_time_ns < self._last_frame_ns:  # a replay started again: what it showed starts over
                self._arcs.clear()
                self._sent.clear()
                # what came since the last frame and belongs to the new pass: up to the new frame's time
                added = min(self._messages_added - messages_before, len(self.messages))
                fresh = [m for m in list(self.messages)[len(self.messages) - added:] if m[0] <= frame.sim_time_ns]
                self.events.clear()
                self.messages.clear()
                self.messages.extend(fresh)
                new_events = [e for e in new_events if int(e["t_ns"]) <= frame.sim_time_ns]  # type: ignore[call-overload]
                for entry in new_events:  # the new pass's own, decoded before its frame came
                    if entry["uav"]:
                        self.events.setdefault(int(entry["uav"]),  # type: ignore[call-overload]
                                               collections.deque(maxlen=EVENTS_PER_UAV)).append(entry)
                restarted = True
            self._last_frame_ns = frame.sim_time_ns
            self.frames_seen += 1
        if end is not None:
            try:
                self.ended = parse(RunEnd, end)
            except WireError as exc:
                self._drops.drop(self.keys.end, str(exc))
        now_ns = self._last_frame_ns
        return Update(frame, self._recent_arcs(now_ns), self._rate(now_ns), self._realtime_factor(),
                      self.ended if end is not None else None, new_events, restarted)

    def _decode(self, raw: Raw, new_events: list[dict[str, object]]) -> None:
        parts = self.keys.relative(raw.key)
        sim_ns = raw.sim_ns or 0
        if parts[-1] == "events":
            batch = parse(EventBatch, raw.data)
            for ev in batch.events:
                entry: dict[str, object] = {"t": batch.sim_time_ns / NS, "t_ns": int(batch.sim_time_ns),
                                            "kind": event_name(ev.kind),
                                            "uav": ev.uav, "name": ev.uav_name, "other": ev.other,
                                            "detail": ev.detail}
                new_events.append(entry)
                if ev.uav:
                    self.events.setdefault(int(ev.uav), collections.deque(maxlen=EVENTS_PER_UAV)).append(entry)
            self._pair_events(batch)
        elif parts[0] == "medium" and parts[-1] == "step":
            step = MediumStep.decode(raw.data)
            self._sent.append((sim_ns, int(step.msg_ids.size)))
        elif parts[0] == "medium" and len(parts) == 4 and parts[2] == "deliver":
            batch = DeliveryBatch.decode(raw.data)
            if not batch.receivers.size:
                return
            sent = batch.messages
            pairs = np.column_stack([sent.sender[batch.message_index], batch.receivers]).astype(np.uint32)
            self._arcs.append((sim_ns, pairs))
            for receiver, index in zip(batch.receivers[-200:].tolist(), batch.message_index[-200:].tolist()):
                kind = int(sent.kind[index])
                self.messages.append((sim_ns, int(sent.sender[index]), receiver, KIND_NAMES.get(kind, str(kind)),
                                      int(sent.msg_id[index])))
                self._messages_added += 1

    def _pair_events(self, batch: EventBatch) -> None:
        """The batch's losses of separation, NMACs and conflicts, into both UAVs' own event lists (not the run's
        list: a dense fleet makes hundreds a second)."""
        p = batch.pairs
        for kind, a, b, at_ns, distance_m, time_to_los_s in zip(p.kind, p.uav, p.other_uav, p.sim_time_ns,
                                                                 p.distance_m, p.time_to_los_s):
            name = event_name(kind)
            detail = (f"in {time_to_los_s:.1f} s" if kind == EventKind.EVENT_CONFLICT_START
                      else f"{distance_m:.2f} m" if name.endswith("_end") and distance_m else "")
            for me, them in ((a, b), (b, a)):
                entry: dict[str, object] = {"t": at_ns / NS, "t_ns": int(at_ns), "kind": name, "uav": int(me),
                                            "name": "", "other": str(them), "detail": detail}
                self.events.setdefault(int(me), collections.deque(maxlen=EVENTS_PER_UAV)).append(entry)

    def _recent_arcs(self, now_ns: int) -> np.ndarray:
        while self._arcs and self._arcs[0][0] < now_ns - ARC_WINDOW_NS:
            self._arcs.popleft()
        if not self._arcs:
            return np.zeros((0, 2), np.uint32)
        arcs = np.concatenate([pairs for _, pairs in self._arcs])
        return arcs[-MAX_ARCS:]

    def _rate(self, now_ns: int) -> float:
        """Messages the medium handled per sim second, over the last sim second."""
        while self._sent and self._sent[0][0] <= now_ns - RATE_WINDOW_NS:
            self._sent.popleft()
        return float(sum(count for _, count in self._sent)) / (RATE_WINDOW_NS / NS)

    def _realtime_factor(self) -> float:
        """Sim seconds per wall second over the last wall second of frames."""
        with self._lock:
            pace = self._pace
            while len(pace) > 2 and pace[-1][1] - pace[1][1] >= NS:
                pace.popleft()
            if len(pace) < 2:
                return 0.0
            (s0, w0), (s1, w1) = pace[0], pace[-1]
        if w1 <= w0 or s1 < s0:
            return 0.0
        return (s1 - s0) / (w1 - w0)

    def uav_events(self, uav: int) -> list[dict[str, object]]:
        return list(self.events.get(uav, ()))

    def uav_messages(self, uav: int, limit: int = 12) -> list[dict[str, object]]:
        """The newest deliveries `uav` sent or received."""
        out: list[dict[str, object]] = []
        for sim_ns, sender, receiver, kind, msg_id in reversed(self.messages):
            if sender == uav or receiver == uav:
                out.append({"t": sim_ns / NS, "dir": "sent" if sender == uav else "received",
                            "other": receiver if sender == uav else sender, "kind": kind, "msg_id": msg_id})
                if len(out) >= limit:
                    break
        return out
