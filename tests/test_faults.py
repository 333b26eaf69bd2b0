"""Faults: the medium killed and restarted, the recorder killed, agent hosts killed and restarted, the world dying.

Stale, forged and garbage samples are sent from a host of their own in tests/test_distributed.py."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import zenoh
from helpers.commands import BASIC, ROOT, processes_mentioning, rid, start, utsim

from readers.summary import summarize
from utsim.clock import Inbox
from utsim.keys import Keys
from utsim.messages import LOST, EventKind, StateFrame
from utsim.recording import decoded, is_complete
from utsim.zconfig import ZenohOptions, free_port, loopback_endpoint, open_session


class ByHand:
    """A run's services started by hand on loopback, each logging to `out/<name>.log`."""

    def __init__(self, out: Path, run_id: str) -> None:
        self.out, self.run_id = out, run_id
        self.world_ep = loopback_endpoint(free_port())
        self.world_log = out / "world.log"
        self.progress = out / "progress.json"

    def world(self, *args: str, expect_hosts: int = 1) -> subprocess.Popen[bytes]:
        expect = ["--expect", f"agents:{expect_hosts}", "--expect", "medium", "--expect", "recorder"]
        return start(["world", str(BASIC), "--run-id", self.run_id, "--listen", self.world_ep,
                      "--progress", str(self.progress), *args, *expect], self.world_log)

    def sim_s(self) -> float:
        return sim_time_s(self.progress)

    def service(self, role: str, log: str, *args: str) -> subprocess.Popen[bytes]:
        return start([role, "--run-id", self.run_id, *args, "--connect", self.world_ep], self.out / f"{log}.log")

    def host(self, index: int, count: int, log: str | None = None) -> subprocess.Popen[bytes]:
        """Agent host `agents-<a, b, ...>` flying share index/count (one host: `agents`, all UAVs)."""
        if count == 1:
            return self.service("agents", log or "agents")
        name = f"agents-{'abcdefgh'[index]}"
        return self.service("agents", log or name, "--name", name, "--share", f"{index}/{count}")

    def others(self, hosts: int = 1) -> list[subprocess.Popen[bytes]]:
        """The medium, the agent hosts and the recorder, in that order."""
        return [self.service("medium", "medium"), *(self.host(i, hosts) for i in range(hosts)),
                self.service("recorder", "recorder", "--out", str(self.out / "run.mcap"))]


def kill_leftovers(procs: list[subprocess.Popen[bytes]]) -> None:
    """Kill the processes still running (continued first, should one be stopped) and reap them all."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGCONT)
            p.kill()
        p.wait()


def sim_time_s(progress: Path) -> float:
    """The run's sim time as the world's progress file says (rewritten every wall second); 0 before the first."""
    try:
        return float(json.loads(progress.read_text())["sim_time_s"])
    except (OSError, ValueError, KeyError):
        return 0.0


def until_sim(progress: Path, sim_s: float, timeout_s: float = 60.0) -> None:
    """Wait until the run has flown to `sim_s` (its progress file says so)."""
    deadline = time.monotonic() + timeout_s
    while sim_time_s(progress) < sim_s:
        assert time.monotonic() < deadline, f"the run never reached t={sim_s} s"
        time.sleep(0.05)


def wait_for(path: Path, text: str, count: int = 1, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not path.exists() or path.read_text(errors="replace").count(text) < count:
        assert time.monotonic() < deadline, f"{text!r} never appeared in {path}"
        time.sleep(0.05)


def test_a_restarted_medium_rejoins_and_messages_in_between_count_as_lost(tmp_path: Path,
                                                                         no_orphans: list[str]) -> None:
    run_id = rid("medium-restart")
    no_orphans.append(run_id)
    run = ByHand(tmp_path, run_id)
    world_log = run.world_log
    world = run.world("--timeout", "1", "--speed", "4")
    others = run.others()
    try:
        wait_for(world_log, "joined", 3)
        until_sim(run.progress, 6.0)  # a second past the first periodic broadcast
        others[0].send_signal(signal.SIGKILL)
        others[0].wait()
        wait_for(world_log, "medium/medium lost")
        until_sim(run.progress, run.sim_s() + 6.0)  # more periodic broadcasts while no medium runs
        others.append(run.service("medium", "medium-2"))
        assert world.wait(120) == 0
        assert all(p.wait(30) == 0 for p in others[1:])
    finally:
        kill_leftovers([world, *others])
    events = [e for _, b in decoded(tmp_path / "run.mcap", "EventBatch") for e in b.events]
    medium_events = [(e.kind, e.other) for e in events if e.other == "medium/medium"]
    assert medium_events == [(EventKind.EVENT_PARTICIPANT_JOINED, "medium/medium"),
                             (EventKind.EVENT_PARTICIPANT_LOST, "medium/medium"),
                             (EventKind.EVENT_PARTICIPANT_JOINED, "medium/medium")]
    summary = summarize(tmp_path / "run.mcap", 1.0)
    assert summary["messages"]["lost"] > 0
    assert summary["messages"]["delivered"] > 0  # before the kill and after the restart


def test_a_killed_recorder_ends_the_run_after_the_timeout_and_its_file_is_recovered(tmp_path: Path,
                                                                                      no_orphans: list[str]) -> None:
    """In real time the world flies on for --timeout without it, then ends the run "recorder lost" (exit 1)."""
    run_id = rid("recorder-killed")
    no_orphans.append(run_id)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "utsim", "run", str(BASIC), "--out", str(out), "--run-id", run_id,
                             "--speed", "2", "--timeout", "2"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    wait_for(out / "logs" / "world.log", "joined", 3)
    until_sim(out / "logs" / "progress.json", 6.0)  # a few chunks' worth recorded
    recorders = [p for p in processes_mentioning(run_id) if "recorder" in p.cmdline()]
    assert len(recorders) == 1
    os.kill(recorders[0].pid, signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1 and "recorder exited with code -9" in err
    assert "world exited with code 1" in err and "(recorder lost)" in (out / "logs" / "world.log").read_text()
    summary = json.loads((out / "summary.json").read_text())
    (missed_from, flown_to), = summary["unrecorded_s"]  # after the last frame the file holds, to the world's end
    assert missed_from == pytest.approx(summary["sim_time_s"] + 0.1) and flown_to >= missed_from + 2 * 2.0 - 0.2
    assert flown_to < 27.0  # --timeout 2 at x2: long before the plans end
    fixed = tmp_path / "fixed.mcap"
    result = utsim(["recover", str(out / "run.mcap"), "--out", str(fixed)], timeout_s=60)
    assert result.returncode == 0, result.stderr
    frames = [f for _, f in decoded(fixed, "StateFrame")]
    assert len(frames) > 20 and [f.tick for f in frames] == sorted(f.tick for f in frames)


def _wait_for_tick(session: zenoh.Session, keys: Keys, tick: int, timeout_s: float = 60.0) -> None:
    """Until the world's frames reach `tick`."""
    frames = session.declare_subscriber(keys.state, zenoh.handlers.FifoChannel(1024))
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            sample = frames.try_recv()
            if sample is None:
                time.sleep(0.01)
            elif StateFrame.decode(sample.payload.to_bytes()).tick >= tick:
                return
        raise AssertionError(f"no frame of tick {tick} within {timeout_s:.0f} s")
    finally:
        frames.undeclare()


def test_a_restarted_agent_host_re_attaches_and_its_uavs_fly_on(tmp_path: Path, no_orphans: list[str]) -> None:
    run_id = rid("agents-restart")
    no_orphans.append(run_id)
    run = ByHand(tmp_path, run_id)
    world_log = run.world_log
    world = run.world("--timeout", "1", "--speed", "2", expect_hosts=2)
    procs = run.others(hosts=2)  # medium, agents-a, agents-b, recorder
    try:
        wait_for(world_log, "joined", 4)
        until_sim(run.progress, 4.0)  # agents-b flies UAV 2 for a few simulated seconds
        procs[2].send_signal(signal.SIGKILL)
        procs[2].wait()
        wait_for(world_log, "agents/agents-b lost")
        procs.append(run.host(1, 2, log="agents-b2"))
        wait_for(world_log, "re-attached")
        assert world.wait(120) == 0
        assert all(p.wait(30) == 0 for i, p in enumerate(procs) if i != 2)
    finally:
        kill_leftovers([world, *procs])
    events = [e for _, b in decoded(tmp_path / "run.mcap", "EventBatch") for e in b.events]
    assert [(e.kind, e.other) for e in events if e.other == "agents/agents-b"] == [
        (EventKind.EVENT_PARTICIPANT_JOINED, "agents/agents-b"), (EventKind.EVENT_PARTICIPANT_LOST, "agents/agents-b"),
        (EventKind.EVENT_PARTICIPANT_JOINED, "agents/agents-b")]
    *_, (_, last) = decoded(tmp_path / "run.mcap", "StateFrame")
    assert not (last.status & LOST).any()  # no UAV is left marked lost
    assert np.linalg.norm(last.position[1] - np.array([71.5, 44.4, 55.0])) < 1.0  # UAV 2 reached its target


def test_the_wait_for_answers_stops_waiting_for_a_participant_whose_token_goes() -> None:
    answers: Inbox[str] = Inbox()
    answers.put("medium/medium", 7, "step 7")
    gone: set[str] = set()
    waiting = threading.Event()

    def token_gone() -> set[str]:
        now = set(gone)
        waiting.set()  # asked under the inbox's lock: the waiter is about to sleep on it
        return now

    def collect() -> tuple[dict[str, str], float]:
        start = time.monotonic()
        have = answers.wait(7, ["agents/agents", "medium/medium"], 30.0, token_gone)
        return have, time.monotonic() - start

    with ThreadPoolExecutor(1) as pool:
        result = pool.submit(collect)
        assert waiting.wait(10)
        gone.add("agents/agents")
        answers.wake()
        have, waited_s = result.result(timeout=10)
    assert have == {"medium/medium": "step 7"} and waited_s < 10.0  # not the 30 s timeout
    assert not answers.wait_progress("recorder/recorder", 3, 30.0, lambda: {"recorder/recorder"})


def test_a_killed_agent_host_is_lost_when_its_token_goes_and_the_last_frame_shows_its_uavs_lost(
        tmp_path: Path, no_orphans: list[str]) -> None:
    run_id = rid("agents-killed")
    no_orphans.append(run_id)
    run = ByHand(tmp_path, run_id)
    world_log = run.world_log
    world = run.world("--timeout", "20")
    procs = run.others()  # medium, agents (all three UAVs), recorder
    session = open_session(ZenohOptions(connect=(run.world_ep,)))
    try:
        wait_for(world_log, "joined", 3)
        _wait_for_tick(session, Keys(run_id), 50)  # a second of flight, long before the plans end
        procs[1].send_signal(signal.SIGKILL)
        procs[1].wait()
        wait_for(world_log, "agents/agents lost: its liveliness token disappeared", timeout_s=10)  # not the 20 s
        assert world.wait(60) == 1  # no UAV finished: every one was lost with its host
        assert procs[0].wait(30) == 0 and procs[2].wait(30) == 0
    finally:
        session.close()
        kill_leftovers([world, *procs])
    assert "no answer" not in world_log.read_text()
    lost = [(b.tick, e.detail) for _, b in decoded(tmp_path / "run.mcap", "EventBatch") for e in b.events
            if e.kind == EventKind.EVENT_PARTICIPANT_LOST]
    frames = [f for _, f in decoded(tmp_path / "run.mcap", "StateFrame")]
    [(_, end)] = decoded(tmp_path / "run.mcap", "RunEnd")
    last = frames[-1]
    assert lost == [(last.tick, "its liveliness token disappeared")]  # recorded with the frame after the loss
    assert (last.status & LOST).tolist() == [LOST, LOST, LOST]
    assert [f.tick for f in frames if (f.status & LOST).any()] == [last.tick]
    assert (end.tick, end.reason) == (last.tick, "all UAVs collided or lost (3 lost)")


def test_in_real_time_a_silent_participant_is_lost_after_the_timeout(tmp_path: Path, no_orphans: list[str]) -> None:
    run_id = rid("realtime-silent")
    no_orphans.append(run_id)
    run = ByHand(tmp_path, run_id)
    world_log = run.world_log
    world = run.world("--timeout", "1", "--speed", "2", "--until", "12", expect_hosts=2)
    procs = run.others(hosts=2)  # medium, agents-a, agents-b, recorder
    try:
        wait_for(world_log, "joined", 4)
        procs[2].send_signal(signal.SIGSTOP)  # hung, not dead: its liveliness token outlives the timeout
        wait_for(world_log, "agents/agents-b lost: no answer for 1.0 s", timeout_s=30)
        procs[2].send_signal(signal.SIGCONT)
        procs[2].kill()
        assert world.wait(120) == 0
    finally:
        kill_leftovers([world, *procs])
    *_, (_, last) = decoded(tmp_path / "run.mcap", "StateFrame")
    assert (last.status & LOST).tolist() == [0, LOST, 0]


def test_when_the_world_dies_every_participant_ends_and_the_recording_is_finished(tmp_path: Path,
                                                                                 no_orphans: list[str]) -> None:
    run_id = rid("world-killed")
    no_orphans.append(run_id)
    run = ByHand(tmp_path, run_id)
    world_log = run.world_log
    world = run.world("--speed", "1")
    procs = run.others()
    try:
        wait_for(world_log, "joined", 3)
        until_sim(run.progress, 2.0)  # a couple of simulated seconds
        world.send_signal(signal.SIGKILL)
        world.wait()
        codes = [p.wait(30) for p in procs]
    finally:
        kill_leftovers([world, *procs])
    assert codes == [1, 1, 1]
    with open(tmp_path / "run.mcap", "rb") as stream:
        assert is_complete(stream)
    assert len(list(decoded(tmp_path / "run.mcap", "StateFrame"))) >= 15  # the 20 of those two sim seconds, less what the recorder had not yet written
