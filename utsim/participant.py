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
            return answer  # type: ignore[return-value]
        if time.monotonic() > deadline:
            raise JoinError(f"no world answered on {key} within {timeout_s:.0f} s")
        time.sleep(0.2)


WORLD = ("world", "world")
"""Role and name of the world's liveliness token."""


def declare_alive(session: zenoh.Session, keys: Keys, role: str, name: str) -> zenoh.LivelinessToken:
    return session.liveliness().declare_token(keys.alive(role, name))


def watch_world(session: zenoh.Session, keys: Keys, on_gone: Callable[[], None]) -> zenoh.Subscriber:
    """Call `on_gone` when the world's liveliness token disappears (the world crashed or its link did).

    Participants use it to end instead of waiting for frames that will never come.
    """
    def handler(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            log.error("the world of run %s is gone", keys.run_id)
            on_gone()

    return session.liveliness().declare_subscriber(keys.alive(*WORLD), handler, history=True)


class Presence:
    """Which participants of one role have lost their liveliness token (and not declared it again).

    A participant waiting for another's sample in lockstep asks `gone()` so that it stops
    waiting at once for one whose token went (crashed, or its link was dropped), instead of
    for its whole timeout; `on_change` is called after every change (to wake the waiter).
    """

    def __init__(self, session: zenoh.Session, keys: Keys, role: str, on_change: Callable[[], None]) -> None:
        self._keys = keys
        self._on_change = on_change
        self._lock = threading.Lock()
        self._gone: set[str] = set()
        self._subscriber = session.liveliness().declare_subscriber(f"{keys.prefix}/alive/{role}/*", self._on_token)

    def _on_token(self, sample: zenoh.Sample) -> None:
        who = self._keys.participant_of(str(sample.key_expr))
        if who is None:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.DELETE:
                self._gone.add(who)
            else:
                self._gone.discard(who)
        self._on_change()

    def gone(self) -> frozenset[str]:
        with self._lock:
            return frozenset(self._gone)

    def undeclare(self) -> None:
        self._subscriber.undeclare()
