"""The recorder service: everything published under a run's key prefix, into one MCAP file.

Joins the run (to get the scenario and seed), writes the run's metadata and the
scenario file, subscribes to ``utsim/<run>/**`` and hands every sample to one writer
thread (:mod:`recorder.pipeline`). It reports its progress with a RecorderStep once it
has written a tick's frame (in lockstep at most every `announce_every` ticks, in real
time every tick), and on RunEnd closes the file and publishes a final RecorderStep.
See docs/protocol.md.

Besides the run's own messages it writes a down-sampled visual layer in Foxglove's
schemas (:mod:`utsim.foxglove`). Samples are never dropped silently: when more than
`max_backlog` samples wait for the writer (only possible in real-time pacing, where
the world does not wait for the recorder), new ones are dropped, counted and logged,
and the counts land in the ``utsim.recorder`` metadata record.
"""

from __future__ import annotations

import dataclasses
import logging
import platform
import queue
import shlex
import sys
import threading
import time
from collections import deque
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import zenoh

from recorder.config import RecorderConfig
from recorder.mcap_file import RUN_METADATA, SCENARIO_MEDIA_TYPE, McapRecording
from recorder.pipeline import Outcome, Pipeline, Received
from utsim.clock import TickGuard
from utsim.errors import UtsimError
from utsim.foxglove import VisualLayer
from utsim.garbage import DropCounter
from utsim.keys import BEAT, Keys
from utsim.messages import JoinReply, RecorderStep
from utsim.participant import WorldWatch, declare_alive, world_wait_s
from utsim.recording import parts, read_metadata
from utsim.seal import RunSeal, from_join
from utsim.service import EXIT_INTERRUPTED, Joined, participate
from utsim.zconfig import LEASE_S, ZenohOptions, attachment_bytes, cached_publisher, subscriber

log = logging.getLogger(__name__)

ROLE = "recorder"
POLL_S = 0.2
OWN_STEPS_KEPT = 16


def _version(package: str) -> str:
    try:
        return version(package)
    except PackageNotFoundError:
        return "unknown"


def run_metadata(config: RecorderConfig, reply: JoinReply, zstd_level: int) -> dict[str, str]:
    """The ``utsim`` metadata record: what ran, with which software (`zstd_level`: the level chunks get)."""
    return {
        "run_id": config.run_id,
        "run_fingerprint": from_join(reply.run_key).fingerprint,
        "seed": str(reply.seed),
        "scenario": reply.scenario_name,
        "step_ns": str(reply.step_ns),
        "lockstep": str(bool(reply.lockstep)).lower(),
        "utsim_version": _version("utsim"),
        "python_version": platform.python_version(),
        "zenoh_version": _version("eclipse-zenoh"),
        "mcap_version": _version("mcap"),
        "protobuf_version": _version("protobuf"),
        "command_line": shlex.join(config.command_line or tuple(sys.argv)),
        "zstd_level": str(zstd_level),
    }


class Recorder:
    """The recorder's zenoh plumbing for one run; `serve` runs it."""

    def __init__(self, session: zenoh.Session, keys: Keys, config: RecorderConfig,
                 recording: McapRecording, seal: RunSeal, visual: VisualLayer | None = None,
                 guard: TickGuard | None = None, lease_s: float = LEASE_S, world_wait_s: float = 60.0) -> None:
        self._session = session
        self._lease_s = lease_s
        self._world_wait_s = world_wait_s
        self._world: WorldWatch | None = None
        self._seal = seal
        self._keys = keys
        self._config = config
        self._recording = recording
        self._own_step = keys.step(ROLE, config.name)
        self._alive_prefix = keys.any_alive.removesuffix("**")
        self._inbox: queue.Queue[Received] = queue.Queue()
        self._drops = DropCounter(log)
        self._overflow = DropCounter(log)
        self._visual = visual
        self._guard = guard
        self._step_pub: zenoh.ext.AdvancedPublisher | None = None
        self._own_attachments: deque[bytes] = deque(maxlen=OWN_STEPS_KEPT)
        """The attachments of its latest RecorderSteps, which its subscription hears back."""
        self.outcome: Outcome | None = None
        self._failure: Exception | None = None

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        key = str(sample.key_expr)
        if key.startswith(self._alive_prefix) or (key.endswith(BEAT) and self._keys.beat_of(key)):
            return  # presence, not the run's data
        if key == self._keys.state and self._world is not None:
            self._world.heard_world()
        if key == self._own_step and attachment_bytes(sample) in self._own_attachments:
            return  # its own progress (another's sample on its key goes on to be refused)
        if self._inbox.qsize() >= self._config.max_backlog:
            self._overflow.drop(key, f"recorder inbox full ({self._config.max_backlog} samples waiting)")
            return
        self._inbox.put(Received(key, sample.payload.to_bytes(), attachment_bytes(sample), time.time_ns()))

    def _publish_step(self, tick: int, sim_time_ns: int, written: int, final: bool) -> None:
        assert self._step_pub is not None
        step = RecorderStep(tick=tick, name=self._config.name, final=final, messages_written=written).SerializeToString()
        attachment = self._seal.attachment(self._own_step, sim_time_ns, step)
        self._own_attachments.append(attachment)
        self._step_pub.put(step, attachment=attachment)

    def _write(self, pipeline: Pipeline, stop: threading.Event, done: threading.Event) -> None:
        try:
            self.outcome = pipeline.run(self._inbox, stop)
            pipeline.timer.write(self._config.stats_path)
        except Exception as exc:  # reported by serve in the main thread
            log.exception("recorder writer thread failed")
            self._failure = exc
            if not self._recording.finished:
                try:
                    self._recording.finish()
                except (OSError, UtsimError) as close_exc:
                    log.error("cannot finish the recording: %s", close_exc)
        finally:
            done.set()

    def serve(self, stop: threading.Event | None = None) -> int:
        """Record until RunEnd (0), an interrupt or `stop` (130); the file is finished either way."""
        world_gone = threading.Event()
        watcher = self._world = WorldWatch(self._session, self._keys, world_gone.set, self._lease_s,
                                           self._world_wait_s, self._guard.allow_jump if self._guard else None)
        sub = subscriber(self._session, self._keys.everything, self._on_sample)
        self._step_pub = cached_publisher(self._session, self._own_step, self._keys.message_type(self._own_step))
        pipeline = Pipeline(self._recording, self._keys, self._config.name, self._publish_step,
                            self._config.end_timeout_s, self._drops, seal=self._seal, visual=self._visual,
                            overflow=self._overflow, guard=self._guard, announce_every=self._config.announce_every)
        halt = threading.Event()
        done = threading.Event()
        writer = threading.Thread(target=self._write, args=(pipeline, halt, done), name="recorder-writer",
                                  daemon=True)
        writer.start()
        token = declare_alive(self._session, self._keys, ROLE, self._config.name)
        log.info("recorder %s recording run %s into %s", self._config.name, self._keys.run_id,
                 self._config.out_path)
        code = 0
        # Wait on an Event, not Thread.join: an interrupted join can leave the thread looking finished.
        try:
            while not done.wait(POLL_S):
                if stop is not None and stop.is_set():
                    halt.set()
                    code = EXIT_INTERRUPTED
                if (world_gone.is_set() or watcher.given_up()) and not halt.is_set():
                    log.error("recorder %s: the world is gone; finishing %s", self._config.name,
                              self._config.out_path)
                    halt.set()
                    code = 1
        except KeyboardInterrupt:
            log.info("recorder %s interrupted; finishing %s", self._config.name, self._config.out_path)
            halt.set()
            while not done.wait(POLL_S):
                pass
            code = EXIT_INTERRUPTED
        finally:
            watcher.undeclare()
            sub.undeclare()
            token.undeclare()
        writer.join()
        try:
            if self._failure is not None:
                log.error("recorder %s failed: %s", self._config.name, self._failure)
                return 1
            outcome = self.outcome
            assert outcome is not None
            if outcome.run_end is not None and code == 0:
                self._publish_step(outcome.run_end.tick, outcome.run_end.sim_time_ns, outcome.messages_written,
                                   True)
            log.info("recorder %s wrote %d messages (+%d visual) to %s (%d samples refused, %d dropped with the "
                     "inbox full)", self._config.name, outcome.messages_written,
                     outcome.stats["visual_messages"], self._config.out_path, self._drops.total, self._overflow.total)
            return code
        finally:
            self._step_pub.undeclare()


def out_path(path: str | Path, run_id: str, fingerprint: str) -> Path:
    """Where to record: `path`, or when it holds the start of this very run (a recorder started again), its next part.

    This very run: its run id and its fingerprint (utsim.seal), since a run id may be used again. A file of
    another run, or no recording, is never written over.
    """
    first = Path(path)
    if not first.exists():
        return first
    try:
        recorded = read_metadata(first).get(RUN_METADATA, {})
    except (UtsimError, OSError):
        recorded = {}
    if recorded.get("run_id") != run_id or recorded.get("run_fingerprint") != fingerprint:
        held = f"another run (run id {recorded['run_id']})" if recorded.get("run_id") else "no recording of a run"
        raise UtsimError(f"{first} exists and holds {held}: give another --out (a recorder of run {run_id} "
                         "continues only its own recording)")
    part = first.with_name(f"{first.stem}.part{len(parts(first)) + 1}{first.suffix}")
    log.warning("%s holds the start of run %s: recording the rest into %s", first, run_id, part)
    return part


def main(config: RecorderConfig, zenoh_options: ZenohOptions, *, stop: threading.Event | None = None) -> int:
    """Record a run until RunEnd (0), an interrupt or `stop` (130); a failure raises (utsim.service), and no world
    admitting it within join_timeout_s makes no file.

    `stop` lets an embedding program (or a test) end the recorder from another thread;
    the file is finished in every case.
    """
    def serve(joined: Joined) -> int:
        reply = joined.reply
        seal = from_join(reply.run_key)
        out = out_path(config.out_path, joined.keys.run_id, seal.fingerprint)  # in the run only once it has a file
        recording = McapRecording.create(out, library=f"utsim-recorder/{_version('utsim')}",
                                         zstd_level=config.zstd_level)
        serving = False
        try:
            served = dataclasses.replace(config, out_path=str(out))
            recording.add_metadata(RUN_METADATA, run_metadata(served, reply, recording.zstd_level))
            recording.add_attachment(reply.scenario_name or "scenario.xml", SCENARIO_MEDIA_TYPE,
                                     bytes(reply.scenario_xml), create_time_ns=time.time_ns())
            scenario = joined.scenario
            guard = TickGuard(reply.step_ns, len(scenario.uavs), reply.lockstep)
            recorder = Recorder(joined.session, joined.keys, served, recording, seal,
                                VisualLayer(scenario) if config.visual else None, guard, zenoh_options.link_lease_s,
                                world_wait_s(reply, config.join_timeout_s))
            serving = True  # from here on the writer thread owns (and finishes) the file
            return recorder.serve(stop)
        finally:
            if not serving and not recording.finished:
                recording.finish()

    return participate(ROLE, config.name, config.run_id, zenoh_options, serve, join_timeout_s=config.join_timeout_s)
