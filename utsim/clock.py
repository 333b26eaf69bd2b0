"""The lockstep clock protocol.

A tick is one control period. The world publishes StateFrame k, then waits until every
registered participant has published its step answer for tick k (keys ``<role>/<name>/step``,
tick in field 1; the recorder may lag by a window of ticks), then flies the period's physics
steps and publishes frame k+1.
Frame k+1 lists in ``answered`` the participants whose answer to tick k it used; a
consumer that needs another participant's tick-k output (the medium needs the agents'
transmissions, agents need the medium's deliveries) waits, on frame k+1, for exactly
those, so every run with the same seed sees the same inputs in the same ticks.

A participant that stays silent past the timeout, or whose liveliness token goes while
the world waits for it, is declared lost by the world and dropped from the barrier; the
run goes on without it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Collection, Iterable
from typing import Any, Generic, TypeVar

T = TypeVar("T")

DEFAULT_STEP_NS = 20_000_000
"""The tick when a join reply or frame gives none: 0.02 s, Unity's FixedUpdate default (a run's tick is its
control period, which the world always gives)."""

OVERTAKEN_FRAMES_WAIT_S = 1.0
"""After a RunEnd, how long a participant waits for the frames up to its tick that the end overtook
(in real time the end's callback may run before the last frame's): they are answered, then it stops."""
RECORDER_LAG_TICKS = 100
"""How far (ticks) a recorder may fall behind the world in lockstep before the world waits for it."""
RECORDER_STEP_EVERY_TICKS = 10
"""In lockstep a recorder reports its progress (RecorderStep) at most this often; well inside the lag window."""
assert RECORDER_STEP_EVERY_TICKS < RECORDER_LAG_TICKS


def ns_to_s(ns: int) -> float:
    return ns / 1e9


def s_to_ns(seconds: float) -> int:
    return int(round(seconds * 1e9))


class Inbox(Generic[T]):
    """Thread-safe store of per-participant, per-tick items that a consumer waits on."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._items: dict[tuple[str, int], T] = {}
        self._newest: dict[str, int] = {}
        self._closed = False

    def put(self, who: str, tick: int, item: T) -> None:
        """Keep `item` as `who`'s answer to `tick`; the first answer stands (a later one is ignored)."""
        with self._cond:
            self._items.setdefault((who, tick), item)
            self._newest[who] = max(tick, self._newest.get(who, tick))
            self._cond.notify_all()

    def wait_progress(self, who: str, tick: int, timeout_s: float,
                      gone: Callable[[], Collection[str]] = frozenset) -> bool:
        """Wait until `who` has answered `tick` or a later tick (for participants allowed to lag).

        Gives up at once when `who` is in `gone()` (asked again at every `wake`).
        """
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._newest.get(who, -1) < tick:
                left = deadline - time.monotonic()
                if left <= 0 or self._closed or who in gone():
                    return False
                self._cond.wait(left)
            return True

    def close(self) -> None:
        """Wake every waiter; later waits return at once with what is there."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def reopen(self) -> None:
        """Undo `close`: waits wait again."""
        with self._cond:
            self._closed = False

    def wake(self) -> None:
        """Wake every waiter to look again (what `gone` answers has changed)."""
        with self._cond:
            self._cond.notify_all()

    def wait(self, tick: int, who: Iterable[str], timeout_s: float | None,
             gone: Callable[[], Collection[str]] = frozenset) -> dict[str, T]:
        """Items of tick `tick` from each of `who`, waiting up to `timeout_s` (None: no wait).

        Stops waiting for those of `who` in `gone()` (asked again at every `wake`): they will not answer.
        """
        wanted = set(who)
        deadline = time.monotonic() + (timeout_s or 0.0)
        with self._cond:
            while True:
                have = {w: self._items[(w, tick)] for w in wanted if (w, tick) in self._items}
                if len(have) == len(wanted) or self._closed or timeout_s is None or wanted <= have.keys() | gone():
                    return have
                left = deadline - time.monotonic()
                if left <= 0:
                    return have
                self._cond.wait(left)

    def take(self, tick: int, who: Iterable[str], timeout_s: float | None,
             gone: Callable[[], Collection[str]] = frozenset) -> dict[str, T]:
        """Like wait, and forget every item of `tick` and older afterwards."""
        have = self.wait(tick, who, timeout_s, gone)
        self.forget_through(tick)
        return have

    def latest(self, who: str) -> T | None:
        """The newest item from `who` (real-time pacing acts on whatever arrived last)."""
        with self._cond:
            ticks = [t for (w, t) in self._items if w == who]
            return self._items[(who, max(ticks))] if ticks else None

    def forget_through(self, tick: int) -> None:
        with self._cond:
            for key in [k for k in self._items if k[1] <= tick]:
                del self._items[key]


class TickGuard:
    """Accepts the world's frames and run end only when they continue the run consistently.

    Bytes from anywhere can parse as protobuf; a frame or RunEnd is believed only if its
    step, sim time and pacing agree with the run's, it carries every UAV, and its tick
    follows the last one (in lockstep, exactly; a run end may come while a participant
    is behind). Each check returns None, or why it was refused.
    """

    MAX_JUMP_TICKS = 50_000
    """In real time frames may be skipped, but not by more than this (1,000 s at 0.02 s)."""

    def __init__(self, step_ns: int, uavs: int, lockstep: bool = True) -> None:
        self.step_ns = step_ns
        self.uavs = uavs
        self.lockstep = lockstep
        """The run's pacing, from the join reply (a frame's own flag is not trusted)."""
        self.last_tick: int | None = None
        self._may_jump = False

    def allow_jump(self) -> None:
        """The next frame may skip ticks: this participant was cut off, and the world may have gone on without it."""
        self._may_jump = True

    def frame(self, tick: int, sim_time_ns: int, step_ns: int, lockstep: bool, ids: Any) -> str | None:
        if step_ns != self.step_ns or sim_time_ns != tick * self.step_ns:
            return (f"frame {tick}: step {step_ns} ns and sim time {sim_time_ns} ns "
                    f"do not fit the run's {self.step_ns} ns")
        if len(ids) != self.uavs or (self.uavs and (int(ids[0]) != 1 or int(ids[-1]) != self.uavs)):
            return f"frame {tick}: {len(ids)} UAV rows, the run has {self.uavs}"
        if self.last_tick is not None:
            if tick <= self.last_tick:
                return f"frame {tick}: already at tick {self.last_tick}"
            if self.lockstep and tick != self.last_tick + 1 and not self._may_jump:
                return f"frame {tick}: lockstep frames follow one another, expected {self.last_tick + 1}"
            if tick - self.last_tick > self.MAX_JUMP_TICKS and not self._may_jump:
                return f"frame {tick}: jumps {tick - self.last_tick} ticks past {self.last_tick}"
        if lockstep != self.lockstep:
            return f"frame {tick}: pacing {'lockstep' if lockstep else 'real time'} is not the run's"
        self.last_tick = tick
        self._may_jump = False
        return None

    def end(self, tick: int, sim_time_ns: int, reason: str) -> str | None:
        if not reason or sim_time_ns != tick * self.step_ns:
            return f"run end at tick {tick}: no reason, or sim time {sim_time_ns} ns does not fit the run's step"
        if self.last_tick is not None and tick < self.last_tick:
            return f"run end at tick {tick}: the last frame was already tick {self.last_tick}"
        return None
