"""Joining a run: the handshake every participant (agents, medium, recorder) makes with the world.

A participant sends a JoinRequest to the world's queryable and gets back the
scenario (file text and name), seed, step and, for agent hosts, the UAVs it flies.
It then declares a liveliness token so the world notices at once when it goes away.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import zenoh

from utsim.errors import JoinError, WireError
from utsim.keys import Keys, participant
from utsim.messages import JoinReply, JoinRequest, parse
from utsim.zconfig import LEASE_S

log = logging.getLogger(__name__)


def join(session: zenoh.Session, keys: Keys, role: str, name: str, *, share_index: int = 0,
         share_count: int = 0, timeout_s: float = 30.0) -> JoinReply:
    """Ask the world to admit `role/name`, retrying until it answers or `timeout_s` passes."""
    request = JoinRequest(role=role, name=name, share_index=share_index, share_count=share_count)
    payload = request.SerializeToString()
    deadline = time.monotonic() + timeout_s
    key = keys.join_as(role, name)
    while True:
        for reply in session.get(key, payload=payload, timeout=2.0):
            if reply.ok is None:
                continue
            try:
                answer = parse(JoinReply, reply.ok.payload.to_bytes())
            except WireError as exc:
                log.warning("ignoring malformed join reply: %s", exc)
                continue
            if not answer.accepted:
                raise JoinError(f"world refused {participant(role, name)}: {answer.error}")
            return answer
        if time.monotonic() > deadline:
            raise JoinError(f"no world answered on {key} within {timeout_s:.0f} s")
        time.sleep(0.2)


def input_wait_s(reply: JoinReply, wait_timeout_s: float) -> float:
    """How long a participant waits in lockstep for another's input (a host's step, a medium's deliveries):
    as long as the world waits for an answer, when it says (an input lost with a cut link comes back with
    the new one), else `wait_timeout_s`."""
    return reply.answer_timeout_ns / 1e9 if reply.answer_timeout_ns else wait_timeout_s


def world_wait_s(reply: JoinReply, join_timeout_s: float) -> float:
    """How long a participant waits for a world cut off from it: the run's answer timeout (the world
    waits that long for it), then as long as it would wait to join."""
    return reply.answer_timeout_ns / 1e9 + join_timeout_s


WORLD = ("world", "world")
"""Role and name of the world's liveliness token."""


BEAT_S = 1.0
"""How often a service's beat goes out: far more often than half a lease (`fell_silent`)."""


class Alive:
    """A service's presence in its run: its liveliness token, and its beat.

    The beat (an empty sample on `Keys.beat(role, name)` every BEAT_S, never blocking) tells
    the others that its link carries traffic even while the lockstep waits for someone
    else, so a token that goes right after a beat is a service that left (crashed or
    ended), and one that goes after half a lease without beats is a cut link.
    """

    def __init__(self, session: zenoh.Session, keys: Keys, role: str, name: str) -> None:
        self._beat = session.declare_publisher(keys.beat(role, name), congestion_control=zenoh.CongestionControl.DROP,
                                               reliability=zenoh.Reliability.BEST_EFFORT)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beating, name=f"beat-{role}-{name}", daemon=True)
        self._thread.start()
        self._token = session.liveliness().declare_token(keys.alive(role, name))  # last: others act on it

    def _beating(self) -> None:
        while not self._stop.wait(BEAT_S):
            try:
                self._beat.put(b"")
            except zenoh.ZError:  # the session is closing
                return

    def undeclare(self) -> None:
        """The token first (the others stop waiting at once), then the beat."""
        self._token.undeclare()
        self._stop.set()
        self._thread.join(2 * BEAT_S)
        self._beat.undeclare()


def declare_alive(session: zenoh.Session, keys: Keys, role: str, name: str) -> Alive:
    return Alive(session, keys, role, name)


TOKEN_GRACE_S = 2.0
"""How long a token that went while its owner was talking may take to come back before its owner is taken
to have left. A link closed at the far end by its lease delivers what it still held, then closes: the token
goes as if its owner had just crashed, and comes back with the new link within about a second."""


def fell_silent(last_heard: float | None, lease_s: float, now: float | None = None) -> bool:
    """Whether a liveliness token that went at `now` went after its owner's silence, not with its link.

    A participant that crashes or ends closes its link, and its token goes at once, while it
    is talking (a lockstep participant speaks every tick). A link that is cut goes silent, and
    zenoh closes it only after its lease: a token that goes when its owner had been silent
    for half the lease or more may come back with a new link. `last_heard` is
    `time.monotonic()` of the owner's last beat (`Alive`) or sample (None: never heard, so
    it cannot have fallen silent).
    """
    now = time.monotonic() if now is None else now
    return last_heard is not None and now - last_heard >= lease_s / 2


class Presence:
    """The liveliness of the participants of one role (or of the world), told apart as they go.

    A participant whose token went while it was talking, and did not come back within
    TOKEN_GRACE_S, has *left* (`gone()`): it crashed or ended, and nobody waits for it. One
    whose token went after it fell silent (`fell_silent`) is *cut off* (`silent_since`): its
    link may come back, so whoever waits for it goes on waiting up to its own timeout. The
    owner calls `heard(who)` for each sample it takes from a participant; `on_change` is
    called after every change (to wake a waiter).
    """

    def __init__(self, session: zenoh.Session, keys: Keys, role: str, on_change: Callable[[], None],
                 lease_s: float = LEASE_S) -> None:
        self._keys = keys
        self._on_change = on_change
        self._lease_s = lease_s
        self._lock = threading.Lock()
        self._gone: set[str] = set()
        self._leaving: dict[str, threading.Timer] = {}
        self._cut: dict[str, float] = {}
        self._heard: dict[str, float] = {}
        self._subscriber = session.liveliness().declare_subscriber(f"{keys.prefix}/alive/{role}/*", self._on_token)
        self._beats = session.declare_subscriber(keys.any_beat(role), self._on_beat)

    def heard(self, who: str) -> None:
        self._heard[who] = time.monotonic()

    def _on_beat(self, sample: zenoh.Sample) -> None:
        who = self._keys.beat_of(str(sample.key_expr))
        if who is not None:
            self._heard[who] = time.monotonic()

    def _on_token(self, sample: zenoh.Sample) -> None:
        who = self._keys.participant_of(str(sample.key_expr))
        if who is None:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.DELETE:
                now = time.monotonic()
                if fell_silent(self._heard.get(who), self._lease_s, now):
                    self._cut[who] = now
                    log.warning("%s fell silent %.1f s ago and its link closed: waiting for it to come back",
                                who, now - self._heard[who])
                elif who not in self._leaving:
                    timer = self._leaving[who] = threading.Timer(TOKEN_GRACE_S, self._left, (who,))
                    timer.daemon = True
                    timer.start()
                    return
            else:
                if self._cut.pop(who, None) is not None:
                    log.info("%s is back", who)
                leaving = self._leaving.pop(who, None)
                if leaving is not None:
                    leaving.cancel()
                self._gone.discard(who)
        self._on_change()

    def _left(self, who: str) -> None:
        with self._lock:
            if self._leaving.pop(who, None) is None:
                return
            self._gone.add(who)
        self._on_change()

    def gone(self) -> frozenset[str]:
        """Participants that left (crashed or ended) and have not come back."""
        with self._lock:
            return frozenset(self._gone)

    def silent_since(self, who: str) -> float | None:
        """`time.monotonic()` when the token of `who`, silent, went (None: not cut off)."""
        with self._lock:
            return self._cut.get(who)

    def undeclare(self) -> None:
        self._subscriber.undeclare()
        self._beats.undeclare()
        with self._lock:
            for timer in self._leaving.values():
                timer.cancel()
            self._leaving.clear()


class WorldWatch(Presence):
    """The world's token (`utsim/<run>/alive/world/world`): `on_gone` when the world left (it crashed, or
    ended without a RunEnd that reached here).

    A world cut off (its token went after silence) is waited for up to `wait_s` (`given_up()`
    says when that has passed); when its token comes back, `on_back` is called (the world may
    have gone on without this participant: its next frame may skip ticks).
    """

    def __init__(self, session: zenoh.Session, keys: Keys, on_gone: Callable[[], None],
                 lease_s: float = LEASE_S, wait_s: float = 60.0,
                 on_back: Callable[[], None] | None = None) -> None:
        self._world = participant(*WORLD)
        self._on_gone = on_gone
        self._on_back = on_back
        self._wait_s = wait_s
        self._told = False
        self._was_cut = False
        super().__init__(session, keys, WORLD[0], self._changed, lease_s)

    def _changed(self) -> None:
        if self._world in self.gone() and not self._told:
            self._told = True
            log.error("the world of run %s is gone", self._keys.run_id)
            self._on_gone()
        cut = self.silent_since(self._world) is not None
        if self._was_cut and not cut and self._on_back is not None:
            self._on_back()
        self._was_cut = cut

    def given_up(self) -> bool:
        """Whether the world has been cut off for longer than this participant waits for it."""
        since = self.silent_since(self._world)
        return since is not None and time.monotonic() - since > self._wait_s

    def heard_world(self) -> None:
        self.heard(self._world)
