"""What the services deliver to this host each tick, held until the tick that consumes it: the media's
DeliveryBatches, the U-space service's UspaceSteps.

In lockstep, frame k lists in ``answered`` the media (and U-space services) whose tick-(k-1)
work the world used; if this host was listed in frame k-1 (so they answered it), the host
waits for each one's answer of tick k-1 before it steps. In real time it takes whatever
has arrived and never waits.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Collection, Iterable
from typing import Generic, Protocol, TypeVar

from utsim.clock import Inbox

log = logging.getLogger(__name__)

MEDIUM_ROLE = "medium"
USPACE_ROLE = "uspace"


class _Ticked(Protocol):
    @property
    def tick(self) -> int: ...


T = TypeVar("T", bound=_Ticked)


def media_of(answered: Iterable[str], role: str = MEDIUM_ROLE) -> list[str]:
    """The "<role>/<name>" entries of a frame's `answered` (the media by default), sorted."""
    return sorted(a for a in answered if a.startswith(role + "/"))


class Deliveries(Generic[T]):
    """Thread-safe store of one kind of service's answers per service ("medium/<name>") and tick."""

    def __init__(self, what: str = "deliveries") -> None:
        self._what = what
        self._inbox: Inbox[T] = Inbox()
        self._lock = threading.Lock()
        self._media: set[str] = set()
        self._consumed_through = -1

    def put(self, medium: str, batch: T) -> None:
        """Called from the zenoh callback. A batch of a tick already consumed, or from before this host's
        first frame (a medium's cache hands a new subscriber its newest: a host before this one's), is dropped."""
        with self._lock:
            self._media.add(medium)
            if batch.tick <= self._consumed_through:
                return
        self._inbox.put(medium, batch.tick, batch)

    def start(self, first_tick: int) -> None:
        """The host's first frame is `first_tick`: only deliveries of its previous tick and later count."""
        with self._lock:
            self._consumed_through = max(self._consumed_through, first_tick - 2)
        self._inbox.forget_through(first_tick - 2)

    def close(self) -> None:
        """Wake a waiting consumer for good (the run is over)."""
        self._inbox.close()

    def wake(self) -> None:
        """Look again at which media are gone (a medium's liveliness token changed)."""
        self._inbox.wake()

    def lockstep(self, tick: int, media: list[str], timeout_s: float | None,
                 gone: Callable[[], Collection[str]] = frozenset) -> list[T]:
        """The batches of `tick` from every one of `media`, waiting up to `timeout_s` for them (not for those `gone`).

        With `timeout_s` None, takes what is already here and does not wait.
        """
        have = self._inbox.take(tick, media, timeout_s, gone)
        self._consumed_through = max(self._consumed_through, tick)
        missing = [m for m in media if m not in have]
        if missing and timeout_s is not None:
            left = [m for m in missing if m in gone()]
            log.warning("tick %d: no %s from %s %s, going on without them", tick, self._what, ", ".join(missing),
                        f"(its liveliness token went: {', '.join(left)})" if left else f"within {timeout_s:.1f} s")
        return [have[m] for m in media if m in have]

    def available(self, through_tick: int) -> list[T]:
        """Every batch already here for ticks up to `through_tick` not consumed yet, without waiting.

        A batch arriving after its tick has been consumed is dropped (real-time pacing
        acts on what it has).
        """
        with self._lock:
            media = sorted(self._media)
        out: list[T] = []
        for tick in range(max(self._consumed_through + 1, through_tick - _REALTIME_LOOKBACK), through_tick + 1):
            have = self._inbox.wait(tick, media, None)
            out += [have[m] for m in media if m in have]
        self._inbox.forget_through(through_tick)
        self._consumed_through = max(self._consumed_through, through_tick)
        return out


_REALTIME_LOOKBACK = 64
"""Real time looks back at most this many ticks for unconsumed batches."""
