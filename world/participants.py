"""Who takes part in a run: join requests, liveliness, UAV ownership, losses.

Zenoh callbacks (join queries, liveliness changes) only record what happened; the
world's tick loop applies it between ticks (`changes`), so nobody joins the barrier of a
tick while that tick is in flight. A participant whose token goes for good (`token_gone`:
the world's `on_alive` decides when, utsim.participant.fell_silent) while the world waits
for its answer is dropped from the barrier at once.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from utsim.errors import JoinError
from utsim.keys import ROLES, check_name, participant

log = logging.getLogger(__name__)

LAGGED_ROLES = ("recorder",)
"""Roles the world lets fall behind by a window of ticks instead of waiting every tick."""


@dataclass
class Member:
    role: str
    name: str
    owned: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    sites: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    """Radio sites (ground stations, satellites) an agent host runs: all of them, on one host."""
    alive: bool = False
    joined: bool = False
    """Whether it was ever in the run (declared its token), not only asked to join."""

    @property
    def key(self) -> str:
        return participant(self.role, self.name)


class Registry:
    """Participants and the UAVs each agent host flies. Thread-safe."""

    def __init__(self, uav_count: int, site_count: int = 0) -> None:
        self._lock = threading.Lock()
        self._uav_count = uav_count
        self._site_ids = np.arange(uav_count + 1, uav_count + 1 + site_count, dtype=np.uint32)
        self._site_host = ""
        """The agent host that runs the radio sites: the one taking share 0, or the first to take what is left."""
        self._members: dict[str, Member] = {}
        self._owner = np.full(uav_count, "", dtype=object)
        self._appeared: list[str] = []
        self._vanished: list[str] = []

    def admit(self, role: str, name: str, share_index: int, share_count: int) -> Member:
        """Register a participant (again, after a restart) and give an agent host its UAVs."""
        if role not in ROLES:
            raise JoinError(f"unknown role {role!r} (known: {', '.join(ROLES)})")
        check_name(f"{role} name", name)
        with self._lock:
            key = participant(role, name)
            member = self._members.get(key)
            if member is not None and member.alive:
                raise JoinError(f"{key} is already in the run")
            if member is None:
                member = Member(role, name)
                if role == "agents":
                    member.owned = self._claim(name, share_index, share_count)
                    if not self._site_host and (share_count == 0 or share_index == 0):
                        self._site_host = name
                    if self._site_host == name:
                        member.sites = self._site_ids
                self._members[key] = member
            return member

    def _claim(self, name: str, share_index: int, share_count: int) -> np.ndarray:
        ids = np.arange(1, self._uav_count + 1, dtype=np.uint32)
        if share_count:
            if not 0 <= share_index < share_count:
                raise JoinError(f"share {share_index} of {share_count} does not exist")
            wanted = ids[(ids - 1) % share_count == share_index]
        else:
            wanted = ids[self._owner == ""]
        taken = [int(i) for i in wanted if self._owner[i - 1] not in ("", name)]
        if taken:
            raise JoinError(f"UAVs {taken[:5]} already belong to {self._owner[taken[0] - 1]}")
        self._owner[wanted - 1] = name
        return wanted

    def liveliness(self, key: str, alive: bool) -> None:
        """The token of `key` came (alive) or went; only the latest of the two since `changes` counts."""
        with self._lock:
            member = self._members.get(key)
            if member is None:
                return
            now, before = (self._appeared, self._vanished) if alive else (self._vanished, self._appeared)
            if key in before:
                before.remove(key)
            now.append(key)

    def changes(self) -> tuple[list[Member], list[Member]]:
        """Participants that appeared and vanished since the last call; applies them."""
        with self._lock:
            appeared = [self._members[k] for k in sorted(set(self._appeared)) if not self._members[k].alive]
            for m in appeared:
                m.alive = m.joined = True
            vanished = [self._members[k] for k in sorted(set(self._vanished)) if self._members[k].alive]
            self._appeared.clear()
            self._vanished.clear()
            return appeared, vanished

    def token_gone(self) -> set[str]:
        """Live participants whose liveliness token has gone since the last `changes` (not lost yet)."""
        with self._lock:
            return {k for k in self._vanished if self._members[k].alive}

    def lose(self, key: str) -> Member | None:
        """Take a participant out of the run; its token's disappearance, if pending, is used up with it."""
        with self._lock:
            self._vanished = [k for k in self._vanished if k != key]
            member = self._members.get(key)
            if member is None or not member.alive:
                return None
            member.alive = False
            return member

    def was_lost(self, key: str) -> bool:
        """Whether `key` was in the run and is not now."""
        with self._lock:
            member = self._members.get(key)
            return member is not None and member.joined and not member.alive

    def is_alive(self, key: str) -> bool:
        with self._lock:
            member = self._members.get(key)
            return member is not None and member.alive

    def alive(self) -> list[Member]:
        with self._lock:
            return sorted((m for m in self._members.values() if m.alive), key=lambda m: m.key)

    def missing(self, role: str) -> list[str]:
        """Participants of `role` that were in the run and are not now (lost, not back yet)."""
        with self._lock:
            return sorted(m.key for m in self._members.values() if m.role == role and m.joined and not m.alive)

    def count_alive(self, role: str) -> int:
        return sum(1 for m in self.alive() if m.role == role)

    def owned_rows(self, key: str) -> np.ndarray:
        with self._lock:
            member = self._members.get(key)
            return member.owned.astype(np.int64) - 1 if member is not None else np.zeros(0, np.int64)


@dataclass
class Departures:
    """Whom the world still waits for after the RunEnd, decided from times alone (`World.wait_for_leaving`).

    A participant that leaves goes within `leave_s` of `since` (the end). One silent for more than
    `silence_s` (it beats far more often) is cut off: it is waited for until `answer_timeout_s` has
    passed since it was last heard, so that a link back in time brings it its RunEnd; once heard
    again, it has `leave_s` more to fetch the RunEnd and leave. Times are `time.monotonic()` seconds.
    """

    since: float
    leave_s: float
    silence_s: float
    answer_timeout_s: float
    cut: set[str] = field(default_factory=set)
    """Those found cut off since the end (whether heard again or not)."""
    back_at: dict[str, float] = field(default_factory=dict)
    """When each one cut off was heard again."""

    def waiting_for(self, who: str, now: float, last_heard: float | None, gone: bool) -> bool:
        """Whether the world still waits for `who` at `now` (`gone`: its token went and it counts as left)."""
        if gone:
            return False
        if last_heard is not None and now - last_heard > self.silence_s:
            self.cut.add(who)
            self.back_at.pop(who, None)
            return now - last_heard < self.answer_timeout_s
        if who in self.cut:
            return now - self.back_at.setdefault(who, now) < self.leave_s
        return now - self.since < self.leave_s


class RecorderWatch:
    """Whether fewer recorders than the run expects are in it, and none came back in time.

    In lockstep the world waits in `lost`, up to the answer timeout, for one to join again (nothing
    happens meanwhile, so nothing goes unrecorded: the recorder started again records from the
    next frame on); in real time it flies on and ends the run once the timeout has passed. An
    extra recorder, beyond those expected, may come and go.
    """

    def __init__(self, registry: Registry, needed: int, timeout_s: float, realtime: bool,
                 refresh: Callable[[], None]) -> None:
        self.registry = registry
        self.needed = needed
        self.timeout_s = timeout_s
        self.realtime = realtime
        self.refresh = refresh
        """Takes in who joined and who went (the world's membership), while it waits."""
        self.gone_at: float | None = None
        """Real time: when a recorder was found gone (monotonic), None while every recorder is there."""

    def lost(self) -> bool:
        if self.registry.count_alive("recorder") >= self.needed:
            self.gone_at = None
            return False
        if self.realtime:
            now = time.monotonic()
            self.gone_at = self.gone_at or now
            return now - self.gone_at > self.timeout_s
        log.warning("waiting up to %.0f s for %s to come back", self.timeout_s,
                    ", ".join(self.registry.missing("recorder")) or "a recorder")
        deadline = time.monotonic() + self.timeout_s
        while self.registry.count_alive("recorder") < self.needed and time.monotonic() < deadline:
            time.sleep(0.05)
            self.refresh()
        return self.registry.count_alive("recorder") < self.needed

    def wait_final(self, final: dict[str, bool], timeout_s: float) -> None:
        """Until every recorder in the run has confirmed it holds the run's end (`final`, by recorder), or
        `timeout_s`."""
        recorders = [m.key for m in self.registry.alive() if m.role == "recorder"]
        if not within(timeout_s, lambda: all(final.get(r) for r in recorders)):
            log.warning("recorder did not confirm the end within %.0f s", timeout_s)


def within(timeout_s: float, done: Callable[[], bool]) -> bool:
    """Look at `done` every 20 ms until it holds (True) or `timeout_s` has passed (False)."""
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True
