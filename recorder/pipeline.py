"""The recorder's writer thread: received samples in, MCAP messages and RecorderSteps out.

The zenoh callback only queues :class:`Received` items; :class:`Pipeline` (one thread)
checks each sample, writes it, tracks the latest frame and every participant's latest
step answer, and ends the file when the run ends:

* after writing StateFrame k it announces tick k: the first frame, then in lockstep
  whenever the latest frame written is `announce_every` ticks past the last announced one
  (the world lets a recorder lag a window of ticks, 100 by default, so it needs no more;
  one sample a tick fewer for the world and the recorder), in real time every frame (the
  world counts a silent participant as lost), and the latest one when it finishes;
* on RunEnd it keeps recording until the step answers of tick RunEnd.tick of every
  participant RunEnd lists are written (or `end_timeout_s` passes), then writes the
  RunEnd itself and finishes the file;
* after a StateFrame it writes the down-sampled visual layer (:mod:`utsim.foxglove`),
  unless it is behind: with more than `behind_samples` samples waiting it skips the
  visual update (counted) and says so in the log (at most every `BEHIND_LOG_S`).

Each sample is checked with the rules its consumers apply before it goes on its own
channel: the run's seal (utsim.seal) on every key but MAVLink frames and a replay's, a
sim time not earlier than the last one on its key (nor the same sample again), within the
run (not past the latest frame by more than the lag window), and a frame that continues
the run (:class:`utsim.clock.TickGuard`). A sample that fails goes, whole, with the key
and the reason, on the one ``recorder/<name>/refused`` channel (RefusedSample, at the
latest frame's sim time), never on a typed channel.

When it closes the file it adds the ``utsim.recorder`` metadata record: messages
written, visual messages, visual updates skipped, samples refused, dropped (inbox full)
and without a UTSim type, and the largest backlog seen.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

from recorder.mcap_file import McapRecording
from utsim.clock import RECORDER_LAG_TICKS, RECORDER_STEP_EVERY_TICKS, TickGuard
from utsim.errors import WireError
from utsim.foxglove import VisualLayer
from utsim.garbage import DropCounter
from utsim.keys import PROTO_PACKAGE, Keys
from utsim.messages import RunEnd, StateFrame, parse
from utsim.proto.utsim_pb2 import RefusedSample
from utsim.recording import decode
from utsim.seal import TIME_BYTES, RunSeal
from utsim.stats import StageTimer

log = logging.getLogger(__name__)

POLL_S = 0.1
BEHIND_SAMPLES = 2000
"""Inbox backlog above which the writer skips visual updates and says it is behind."""
BEHIND_LOG_S = 10.0
STATS_METADATA = "utsim.recorder"
STATE_FRAME = f"{PROTO_PACKAGE}.StateFrame"
RUN_END = f"{PROTO_PACKAGE}.RunEnd"
REFUSED = f"{PROTO_PACKAGE}.RefusedSample"

StepCallback = Callable[[int, int, int, bool], None]
"""publish_step(tick, sim_time_ns, messages_written, final)."""


@dataclass(frozen=True)
class Received:
    """One zenoh sample as the callback queued it."""

    key: str
    payload: bytes
    attachment: bytes | None
    """As the sample carried it: its sim time, and on the run's own keys the run's seal."""
    wall_ns: int
    """Wall clock when received, ns since the Unix epoch (MCAP publish time)."""


@dataclass(frozen=True)
class Outcome:
    """How the writer thread ended."""

    run_end: RunEnd | None
    """The RunEnd recorded, None when stopped before the run ended."""
    messages_written: int
    """UTSim messages written (the visual layer not counted)."""
    complete: bool
    """Whether every step answer RunEnd asked for was recorded."""
    stats: dict[str, int]
    """What went into the ``utsim.recorder`` metadata record."""


class Pipeline:
    """Writes queued samples into `recording`; every method runs in the writer thread."""

    def __init__(self, recording: McapRecording, keys: Keys, name: str, publish_step: StepCallback,
                 end_timeout_s: float, drops: DropCounter, *, seal: RunSeal, visual: VisualLayer | None = None,
                 overflow: DropCounter | None = None, behind_samples: int = BEHIND_SAMPLES,
                 guard: TickGuard | None = None, announce_every: int = RECORDER_STEP_EVERY_TICKS) -> None:
        if announce_every < 1:
            raise ValueError(f"announce_every must be at least 1 tick, not {announce_every}")
        self._recording = recording
        self._announce_every = int(announce_every)
        self._lockstep = True
        """Whether the last frame written was a lockstep one (real time: every frame is announced)."""
        self._visual = visual
        self._overflow = overflow
        self._behind_samples = behind_samples
        self._backlog = 0
        self._max_backlog = 0
        self._behind_logged = -BEHIND_LOG_S
        self.visual_written = 0
        self.visual_skipped = 0
        self.timer = StageTimer()
        self.guard = guard
        self._keys = keys
        self._seal = seal
        self._refused_key = keys.refused(name)
        self.refused = 0
        """Samples written on the refused channel."""
        self._last_on_key: dict[str, tuple[int, bytes | None]] = {}
        """Per sealed key, the sim time and attachment of the last sample recorded (a sample sent again is refused)."""
        self._self = f"recorder/{name}"
        self._own_step = keys.step("recorder", name)
        self._publish_step = publish_step
        self._end_timeout_s = end_timeout_s
        self._drops = drops
        self._unknown: dict[str, int] = {}
        self._answers: dict[str, int] = {}
        self._frame_tick: int | None = None
        self._frame_sim_ns = 0
        self._announced: int | None = None
        self._end: tuple[RunEnd, Received, int] | None = None
        self._end_deadline = 0.0

    def run(self, inbox: queue.Queue[Received], stop: threading.Event) -> Outcome:
        """Consume `inbox` until the run ends (and its answers are in) or `stop` is set."""
        while True:
            if self._end is not None and (self._end_ready() or time.monotonic() >= self._end_deadline):
                return self._close()
            if stop.is_set():
                self._drain(inbox)
                return self._close()
            try:
                item = inbox.get(timeout=POLL_S)
            except queue.Empty:
                continue
            self._note_backlog(inbox.qsize())
            self.handle(item)
            self._drain(inbox)
            self._announce()

    def _note_backlog(self, backlog: int) -> None:
        self._backlog = backlog
        self._max_backlog = max(self._max_backlog, backlog)
        if backlog > self._behind_samples and time.monotonic() - self._behind_logged >= BEHIND_LOG_S:
            self._behind_logged = time.monotonic()
            log.warning("recorder is behind: %d samples waiting (skipping visual updates; %d skipped so far)",
                        backlog, self.visual_skipped)

    @property
    def utsim_written(self) -> int:
        """The run's messages written (the visual layer and the refused channel not counted)."""
        return self._recording.messages_written - self.visual_written - self.refused

    def handle(self, item: Received) -> None:
        """Check and write one sample (RunEnd is held back until the end; a refused one goes on its channel)."""
        type_name = self._keys.message_type(item.key)
        if type_name is None:
            count = self._unknown.get(item.key, 0)
            self._unknown[item.key] = count + 1
            if not count:
                log.warning("not recording %s: UTSim defines no message type for this key", item.key)
            return
        try:
            if item.key == self._own_step:
                raise WireError("on this recorder's own key, not published by it")
            sealed = self._keys.is_sealed(item.key)
            with self.timer.stage("check"):
                sim_ns = self._sim_time(item, type_name, sealed)
                run_end = cast(RunEnd, parse(RunEnd, item.payload)) if type_name == RUN_END else None
                decoded = decode(type_name, item.payload) if run_end is None else run_end
                self._check(type_name, decoded, sim_ns)
        except WireError as exc:
            self._refuse(item, exc)
            return
        if sealed:
            self._last_on_key[item.key] = (cast(int, sim_ns), item.attachment)
        if run_end is not None:
            if self._end is None:
                self._end = (run_end, item, cast(int, sim_ns))
                self._end_deadline = time.monotonic() + self._end_timeout_s
                log.info("run ended at tick %d (%s); waiting for the answers of %s", run_end.tick,
                         run_end.reason, ", ".join(run_end.answered) or "nobody")
            return
        tick = int(getattr(decoded, "tick", 0))
        log_time = sim_ns if sim_ns is not None else self._frame_sim_ns
        with self.timer.stage("write"):
            self._recording.write(item.key, type_name, log_time, item.wall_ns, item.payload)
        if type_name == STATE_FRAME:
            self.timer.tick()
            with self.timer.stage("visual"):
                self._write_visual(item, log_time, cast(StateFrame, decoded))
            if self._frame_tick is None or tick >= self._frame_tick:
                self._frame_tick, self._frame_sim_ns = tick, log_time
                self._lockstep = cast(StateFrame, decoded).lockstep
        else:
            who = self._keys.participant_of(item.key)
            if who is not None:
                self._answers[who] = max(self._answers.get(who, -1), tick)

    def _sim_time(self, item: Received, type_name: str, sealed: bool) -> int | None:
        """The sample's sim time, sealed for the run on its own keys (else as the attachment says, if it does)."""
        if sealed:
            sim_ns: int | None = self._seal.open(item.key, item.payload, item.attachment)
            last = self._last_on_key.get(item.key)
            if last is not None and (sim_ns < last[0] or (sim_ns, item.attachment) == last):  # type: ignore[operator]
                raise WireError(f"sent again: sim time {sim_ns} ns after {last[0]} ns on the same key")
        elif item.attachment is not None and len(item.attachment) == TIME_BYTES:
            sim_ns = int.from_bytes(item.attachment, "little")
        else:
            sim_ns = None
        if sim_ns is not None and type_name != STATE_FRAME and self.guard is not None and self._frame_tick is not None:
            latest = self._frame_sim_ns  # (before its first frame a recorder started again knows no run time yet)
            if sim_ns > latest + RECORDER_LAG_TICKS * self.guard.step_ns:
                raise WireError(f"sim time {sim_ns / 1e9:.3f} s is outside the run (latest frame at "
                                f"{latest / 1e9:.3f} s)")
        return sim_ns

    def _check(self, type_name: str, decoded: object, sim_ns: int | None) -> None:
        """The consumers' rules: a frame continues the run, a run end fits it (raises WireError if not)."""
        if self.guard is None:
            return
        if type_name == STATE_FRAME:
            f = cast(StateFrame, decoded)
            if sim_ns is not None and sim_ns != f.sim_time_ns:
                raise WireError(f"frame {f.tick}: sealed at {sim_ns} ns, says {f.sim_time_ns} ns")
            refused = self.guard.frame(f.tick, f.sim_time_ns, f.step_ns, f.lockstep, f.ids)
        elif type_name == RUN_END:
            end = cast(RunEnd, decoded)
            refused = self.guard.end(end.tick, end.sim_time_ns, end.reason)
        else:
            refused = None
        if refused:
            raise WireError(refused)

    def _refuse(self, item: Received, why: Exception) -> None:
        """`item` on the refused channel, whole, at the latest frame's sim time."""
        self._drops.drop(item.key, why)
        record = RefusedSample(key=item.key, reason=str(why), payload=item.payload, attachment=item.attachment or b"")
        self._recording.write(self._refused_key, REFUSED, self._frame_sim_ns, item.wall_ns,
                              record.SerializeToString())
        self.refused += 1

    def _write_visual(self, item: Received, log_time: int, frame: StateFrame) -> None:
        if self._visual is None or not self._visual.due(log_time):
            return
        if self._backlog > self._behind_samples:
            self._visual.skip(log_time)
            self.visual_skipped += 1
            return
        for msg in self._visual.on_frame(log_time, frame):
            self._recording.write(msg.topic, msg.type_name, log_time, item.wall_ns, msg.data,
                                  schema_data=msg.schema_data)
            self.visual_written += 1

    def _drain(self, inbox: queue.Queue[Received]) -> None:
        while True:
            try:
                item = inbox.get_nowait()
            except queue.Empty:
                return
            self.handle(item)

    def _announce(self, latest: bool = False) -> None:
        """RecorderStep of the latest frame written, if it is `announce_every` past the last (`latest`: if newer)."""
        if self._frame_tick is None:
            return
        every = self._announce_every if self._lockstep and not latest else 1
        due = self._announced is None or self._frame_tick >= self._announced + every
        if due:
            self._announced = self._frame_tick
            self._publish_step(self._frame_tick, self._frame_sim_ns, self.utsim_written, False)

    def _waiting_for(self) -> list[str]:
        assert self._end is not None
        run_end = self._end[0]
        return [p for p in run_end.answered if p != self._self and self._answers.get(p, -1) < run_end.tick]

    def _end_ready(self) -> bool:
        return not self._waiting_for()

    def _close(self) -> Outcome:
        self._announce(latest=True)
        complete = True
        run_end: RunEnd | None = None
        if self._end is not None:
            run_end, item, sim_ns = self._end
            missing = self._waiting_for()
            if missing:
                complete = False
                log.warning("closing the recording without the tick-%d answers of %s (%.1f s timeout)",
                            run_end.tick, ", ".join(missing), self._end_timeout_s)
            self._recording.write(item.key, RUN_END, sim_ns, item.wall_ns, item.payload)
        else:
            complete = False
        written = self.utsim_written
        stats = {
            "messages_written": written,
            "visual_messages": self.visual_written,
            "visual_updates_skipped": self.visual_skipped,
            "refused": self.refused,
            "dropped_inbox_full": self._overflow.total if self._overflow is not None else 0,
            "unknown_key_samples": sum(self._unknown.values()),
            "max_backlog": self._max_backlog,
        }
        self._recording.add_metadata(STATS_METADATA, {k: str(v) for k, v in stats.items()})
        self._recording.finish()
        if self._unknown:
            log.info("%d samples on %d keys without a UTSim type were not recorded",
                     sum(self._unknown.values()), len(self._unknown))
        return Outcome(run_end, written, complete, stats)
