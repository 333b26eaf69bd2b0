"""The agent steps the medium has received and not yet handled.

Lockstep: on frame k the medium waits for AgentStep k-1 of exactly the hosts the
frame lists as answered (:class:`utsim.clock.Inbox`). Real time: it takes every step
that arrived for a tick before k and was not handled yet, without waiting.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Collection

from utsim.clock import Inbox
from utsim.keys import participant
from utsim.messages import AgentStep


class StepArrivals:
    """Thread-safe store of AgentSteps, filled from the zenoh callback."""

    def __init__(self) -> None:
        self._inbox: Inbox[AgentStep] = Inbox()
        self._lock = threading.Lock()
        self._pending: set[tuple[str, int]] = set()

    def put(self, step: AgentStep) -> None:
        with self._lock:
            self._pending.add((step.host, step.tick))
        self._inbox.put(participant("agents", step.host), step.tick, step)

    def close(self) -> None:
        """Wake a waiting consumer (the run is over)."""
        self._inbox.close()

    def reopen(self) -> None:
        """Wait again (what closed it turned out not to end the run)."""
        self._inbox.reopen()

    def wake(self) -> None:
        """Look again at who is gone (a host's liveliness token changed)."""
        self._inbox.wake()

    def lockstep(self, tick: int, hosts: list[str], timeout_s: float,
                 gone: Callable[[], Collection[str]] = frozenset) -> list[AgentStep]:
        """AgentStep `tick` of each of `hosts`, sorted by host, waiting up to `timeout_s` (not for those `gone`).

        Steps of `tick` and older are forgotten afterwards; a missing host is simply absent.
        """
        who = {participant("agents", h): h for h in hosts}
        got = self._inbox.take(tick, who, timeout_s, gone)
        with self._lock:
            self._pending = {p for p in self._pending if p[1] > tick}
        return [got[w] for w in sorted(got, key=lambda w: who[w])]

    def realtime(self, before_tick: int) -> list[AgentStep]:
        """Every unhandled step of a tick before `before_tick`, sorted by host then tick."""
        with self._lock:
            due = sorted(p for p in self._pending if p[1] < before_tick)
            self._pending.difference_update(due)
        out: list[AgentStep] = []
        for host, tick in due:
            got = self._inbox.wait(tick, [participant("agents", host)], None)
            out.extend(got.values())
        self._inbox.forget_through(before_tick - 1)
        return out
