"""`utsim replay`: a recording republished over zenoh on its original keys, with its original timing.

Every recorded UTSim sample (the keys of :mod:`utsim.keys`; the Foxglove visual layer
is not republished) goes out again on its key, the run id replaced by `run_id`
(default: the recorded one), with its sim time as the usual attachment, at the
recorded sim-time spacing divided by `speed`. `start_s`/`end_s` cut a window of sim
time, `topics` (globs on the key, with or without the ``utsim/<run>/`` prefix, e.g.
``world/*``) select keys, `loop` starts again at the end.

A replay can be steered while it plays: a ReplayControl on ``utsim/<run>/replay/control``
pauses or resumes it and changes its speed (``utsim view`` does this from its page), and
the replay publishes its pacing and position on ``utsim/<run>/replay/state``.

So that a recorder can record a replay, the replay answers the world's join
queryable (``utsim/<run>/world/join``) for role ``recorder`` with the scenario
attached to the recording and a run key of its own, with which it seals what it
republishes as a world would (utsim.seal), and refuses other roles (nothing can be
simulated against a replay). A recording's refused channel and its recorder's progress are not
republished. A recorder records one pass of a looped replay: when it starts again its samples
go back in sim time, and the recorder refuses them as sent again. With `expect_recorders` it waits for that many recorders'
liveliness tokens before the first sample.
"""

from __future__ import annotations

import contextlib
import fnmatch
import logging
import os
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TextIO

import zenoh

from utsim.errors import UtsimError, WireError
from utsim.keys import PROTO_PACKAGE, ROOT, Keys
from utsim.messages import JoinReply, JoinRequest, ReplayControl, parse
from utsim.recording import end_time_ns, iter_raw, read_attachments, read_metadata
from utsim.seal import RunSeal
from utsim.service import EXIT_INTERRUPTED
from utsim.zconfig import ZenohOptions, open_session, publisher, sim_time_attachment

log = logging.getLogger(__name__)

REFUSED = f"{PROTO_PACKAGE}.RefusedSample"
"""The recorder's channel of samples it refused: not part of the run, not republished."""
RECORDER_STEP = f"{PROTO_PACKAGE}.RecorderStep"
"""A recorder's progress: the recording's own recorder's, which a recorder of the replay would take as forged."""

PROGRESS_INTERVAL_S = 0.25
STATE_INTERVAL_S = 0.5
MAX_SPEED = 1000.0
MAX_LAG_S = 0.1
"""How far behind its clock a replay may fall before it slips rather than catches up."""
NS = 1_000_000_000


class ReplayError(UtsimError):
    """A recording that cannot be replayed as asked."""


@dataclass(frozen=True)
class ReplayConfig:
    path: str
    speed: float = 1.0
    """Sim seconds per wall second."""
    start_s: float | None = None
    end_s: float | None = None
    topics: tuple[str, ...] = ()
    """Key globs to replay (default: every UTSim key)."""
    loop: bool = False
    run_id: str | None = None
    """Run id of the replayed keys (default: the recorded run's)."""
    expect_recorders: int = 0
    """Wait for this many recorders to join before the first sample."""
    start_timeout_s: float = 30.0


@dataclass(frozen=True)
class Recorded:
    """What a replay needs to know of the recording."""

    run_id: str
    scenario_name: str
    scenario_xml: bytes
    seed: int
    step_ns: int
    lockstep: bool = True
    """The recorded run's pacing: a recorder of the replay believes frames of that pacing only."""
    end_ns: int | None = None
    """Log time of the recording's last message (None: a file without a summary)."""


class ReplayClock:
    """Sim time against wall time at a speed that may change, with pauses. Thread-safe.

    `due(sim_ns)` is the wall time (monotonic) at which a sample of that sim time goes out:
    the clock is anchored at the last (sim, wall) pair where the pacing changed.
    """

    def __init__(self, speed: float) -> None:
        self.speed = speed
        self.paused = False
        self.changed = threading.Condition()
        self._anchor: tuple[int, float] | None = None
        self.sim_ns = 0
        """The sim time of the last sample out."""

    def start(self, sim_ns: int) -> None:
        with self.changed:
            self._anchor = (sim_ns, time.monotonic())
            self.sim_ns = sim_ns

    def due(self, sim_ns: int) -> float | None:
        """Wall time to publish a sample of `sim_ns`; None while paused.

        A replay that fell more than MAX_LAG_S behind (a stalled machine, a slow subscriber) goes on
        at its speed from where it is, rather than catching up in a burst faster than asked.
        """
        with self.changed:
            if self.paused or self._anchor is None:
                return None
            anchor_sim, anchor_wall = self._anchor
            due = anchor_wall + (sim_ns - anchor_sim) / NS / self.speed
            now = time.monotonic()
            if due < now - MAX_LAG_S:
                self._anchor = (sim_ns, now)
                return now
            return due

    def sent(self, sim_ns: int) -> None:
        with self.changed:
            self.sim_ns = sim_ns

    def control(self, paused: bool, speed: float) -> bool:
        """Apply a control (speed 0: unchanged); True if the pacing changed."""
        with self.changed:
            speed = self.speed if speed <= 0 or speed != speed else min(speed, MAX_SPEED)
            if paused == self.paused and speed == self.speed:
                return False
            self.paused, self.speed = paused, speed
            self._anchor = (self.sim_ns, time.monotonic())  # go on from where it is, at the new pace
            self.changed.notify_all()
            return True

    def state(self) -> ReplayControl:
        with self.changed:
            return ReplayControl(paused=self.paused, speed=self.speed, sim_time_ns=self.sim_ns)


@dataclass
class ReplayStats:
    published: int = 0
    loops: int = 0
    last_sim_ns: int = 0


def describe(path: str | os.PathLike[str]) -> Recorded:
    """Run id, scenario and seed of a recording (metadata first, keys as a fallback)."""
    meta = read_metadata(path).get("utsim", {})
    run_id = meta.get("run_id", "")
    if not run_id:
        for _, channel, _ in iter_raw(path, log_time_order=False):
            parts = channel.topic.split("/")
            if len(parts) > 2 and parts[0] == ROOT:
                run_id = parts[1]
                break
    if not run_id:
        raise ReplayError(f"{os.fspath(path)} holds no UTSim messages (no utsim/<run>/... topic)")
    scenario = next((a for a in read_attachments(path) if a.media_type == "application/xml"), None)
    return Recorded(run_id=run_id, scenario_name=scenario.name if scenario else meta.get("scenario", ""),
                    scenario_xml=bytes(scenario.data) if scenario else b"", seed=int(meta.get("seed", "0") or 0),
                    step_ns=int(meta.get("step_ns", "0") or 0), lockstep=meta.get("lockstep", "true") == "true",
                    end_ns=end_time_ns(path))


def selected(keys: Keys, topic: str, globs: tuple[str, ...]) -> bool:
    """Whether `topic` is a UTSim key of the run matching one of `globs` (every key when none)."""
    if keys.message_type(topic) in (None, REFUSED, RECORDER_STEP) or topic.startswith(f"{keys.prefix}/replay/"):
        return False  # a recorded replay's own pacing, and the recorder's progress, are not replayed
    if not globs:
        return True
    relative = topic.removeprefix(keys.prefix + "/")
    return any(fnmatch.fnmatchcase(relative, g) or fnmatch.fnmatchcase(topic, g) for g in globs)


def samples(path: str | os.PathLike[str], recorded: Recorded, config: ReplayConfig) -> Iterator[tuple[str, int, bytes]]:
    """(key relative to the run prefix, sim time ns, payload) to replay, in sim-time order."""
    keys = Keys(recorded.run_id)
    start = None if config.start_s is None else round(config.start_s * NS)
    end = None if config.end_s is None else round(config.end_s * NS)
    for _, channel, message in iter_raw(path):
        if start is not None and message.log_time < start:
            continue
        if end is not None and message.log_time > end:
            break
        if selected(keys, channel.topic, config.topics):
            yield channel.topic.removeprefix(keys.prefix + "/"), message.log_time, bytes(message.data)


class Replay:
    """The zenoh side of a replay: the join queryable, the recorders' tokens, one publisher per key."""

    def __init__(self, session: zenoh.Session, keys: Keys, recorded: Recorded,
                 clock: ReplayClock | None = None) -> None:
        self._session = session
        self._keys = keys
        self._recorded = recorded
        self.clock = clock or ReplayClock(1.0)
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._recorders: set[str] = set()
        self._changed = threading.Condition()
        self._state = publisher(session, keys.replay_state, keys.message_type(keys.replay_state))
        self._state_sent = 0.0
        self.seal = RunSeal.new()
        self._declared = contextlib.ExitStack()
        """What close() undeclares."""
        self._declared.enter_context(session.declare_queryable(keys.join, self._on_join))
        self._declared.enter_context(session.liveliness().declare_subscriber(keys.any_alive, self._on_alive,
                                                                             history=True))
        self._declared.enter_context(session.declare_subscriber(keys.replay_control, self._on_control))

    def _on_control(self, sample: zenoh.Sample) -> None:
        try:
            control = parse(ReplayControl, sample.payload.to_bytes())
        except WireError as exc:
            log.warning("ignoring a replay control: %s", exc)
            return
        if self.clock.control(control.paused, control.speed):
            state = self.clock.state()
            log.info("replay %s at x%g", "paused" if state.paused else "playing", state.speed)
            self.publish_state()

    def publish_state(self, every_s: float = 0.0) -> None:
        """Publish the replay's pacing (at most every `every_s` seconds)."""
        now = time.monotonic()
        if every_s and now - self._state_sent < every_s:
            return
        self._state_sent = now
        self._state.put(self.clock.state().SerializeToString())

    def _on_join(self, query: zenoh.Query) -> None:
        try:
            request = parse(JoinRequest, query.payload.to_bytes() if query.payload else b"")
        except WireError as exc:
            reply = JoinReply(accepted=False, error=str(exc))
        else:
            if request.role == "recorder":
                r = self._recorded
                reply = JoinReply(accepted=True, run_id=self._keys.run_id, scenario_name=r.scenario_name,
                                  scenario_xml=r.scenario_xml, seed=r.seed, step_ns=r.step_ns,
                                  lockstep=r.lockstep, run_key=self.seal.secret)
                log.info("%s joined the replay", request.name)
            else:
                reply = JoinReply(accepted=False, error=f"a replay admits recorders only, not {request.role!r}")
        query.reply(query.key_expr, reply.SerializeToString())

    def _on_alive(self, sample: zenoh.Sample) -> None:
        try:
            who = self._keys.participant_of(str(sample.key_expr))
        except UtsimError:
            return
        if who and who.startswith("recorder/"):
            with self._changed:
                if sample.kind == zenoh.SampleKind.PUT:
                    self._recorders.add(who)
                else:
                    self._recorders.discard(who)
                self._changed.notify_all()

    @property
    def run_id(self) -> str:
        return self._keys.run_id

    def wait_for_recorders(self, count: int, timeout_s: float) -> None:
        with self._changed:
            if not self._changed.wait_for(lambda: len(self._recorders) >= count, timeout_s):
                raise ReplayError(f"{count - len(self._recorders)} more recorder(s) did not join within "
                                  f"{timeout_s:.0f} s")

    def put(self, relative: str, sim_ns: int, payload: bytes) -> None:
        key = f"{self._keys.prefix}/{relative}"
        pub = self._publishers.get(relative)
        if pub is None:
            pub = self._publishers[relative] = publisher(self._session, key, self._keys.message_type(key))
        if self._keys.is_sealed(key):
            self.seal.put(pub, sim_ns, payload)
        else:
            pub.put(payload, attachment=sim_time_attachment(sim_ns))

    def close(self) -> None:
        self._state.undeclare()
        for pub in self._publishers.values():
            pub.undeclare()
        self._declared.close()


def replay(config: ReplayConfig, zenoh_options: ZenohOptions, *, stop: threading.Event | None = None,
           progress: TextIO | None = None) -> ReplayStats:
    """Replay a recording; returns what was published. `stop` ends it early (between samples)."""
    if config.speed <= 0:
        raise ReplayError(f"speed must be positive, got {config.speed}")
    recorded = describe(config.path)
    keys = Keys(config.run_id or recorded.run_id)
    stop = stop or threading.Event()
    stats = ReplayStats()
    session = open_session(zenoh_options)
    try:
        zreplay = Replay(session, keys, recorded, ReplayClock(config.speed))
        try:
            if config.expect_recorders:
                zreplay.wait_for_recorders(config.expect_recorders, config.start_timeout_s)
            while not stop.is_set():
                _one_pass(config, recorded, zreplay, stats, stop, progress)
                stats.loops += 1
                if not config.loop or stats.published == 0:
                    break
        finally:
            zreplay.close()
    finally:
        session.close()
    if progress is not None:
        progress.write("\n")
        progress.flush()
    return stats


def _one_pass(config: ReplayConfig, recorded: Recorded, zreplay: Replay, stats: ReplayStats,
              stop: threading.Event, progress: TextIO | None) -> None:
    first_ns: int | None = None
    clock = zreplay.clock
    shown = 0.0
    end_s = config.end_s if config.end_s is not None else (recorded.end_ns / NS if recorded.end_ns else None)
    end_label = f"{end_s:.2f} s" if end_s is not None else "the end"
    for relative, sim_ns, payload in samples(config.path, recorded, config):
        if first_ns is None:
            first_ns = sim_ns
            clock.start(sim_ns)
        if not _wait_until_due(clock, sim_ns, stop, zreplay):
            return
        zreplay.put(relative, sim_ns, payload)
        clock.sent(sim_ns)
        zreplay.publish_state(STATE_INTERVAL_S)
        stats.published += 1
        stats.last_sim_ns = sim_ns
        now = time.monotonic()
        if progress is not None and now - shown >= PROGRESS_INTERVAL_S:
            shown = now
            state = clock.state()
            progress.write(f"\rreplay {zreplay.run_id}: t={sim_ns / NS:8.2f} s of {end_label}  "
                           f"x{state.speed:g}{' paused' if state.paused else ''}  {stats.published} samples  "
                           f"loop {stats.loops + 1}")
            progress.flush()
    if first_ns is None:
        raise ReplayError(f"nothing to replay in {config.path} with these --start/--end/--topics")


def _wait_until_due(clock: ReplayClock, sim_ns: int, stop: threading.Event, zreplay: Replay) -> bool:
    """Block until the sample of `sim_ns` is due (through pauses and speed changes); False on stop."""
    while not stop.is_set():
        due = clock.due(sim_ns)
        wait_s = PROGRESS_INTERVAL_S if due is None else due - time.monotonic()
        if wait_s <= 0:
            return True
        with clock.changed:  # woken early by a control
            clock.changed.wait(min(wait_s, PROGRESS_INTERVAL_S))
        if due is None:
            zreplay.publish_state(STATE_INTERVAL_S)
    return False


def main(config: ReplayConfig, zenoh_options: ZenohOptions, *, stop: threading.Event | None = None,
         progress: TextIO | None = None) -> int:
    """Replay and return an exit code: 0 done, 130 interrupted; errors raise UtsimError."""
    try:
        stats = replay(config, zenoh_options, stop=stop, progress=progress)
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    log.info("replayed %d samples (%d pass(es)) up to t=%.2f s", stats.published, stats.loops, stats.last_sim_ns / NS)
    return 0
