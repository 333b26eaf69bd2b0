"""World, medium and recorder on one host, the agent host on another (network namespaces over veth), an intruder."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers.commands import BASIC, ROOT, rid, start_argv, utsim
from helpers.netns import CUT_TOLERANT_TCP, Host, hosts_on_bridge, link, two_hosts
from helpers.recordings import assert_same_payloads, payloads

from readers.summary import summarize
from utsim.proto.utsim_pb2 import RefusedSample
from utsim.recording import decoded
from utsim.zconfig import lease_for

PY = [sys.executable, "-m", "utsim"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same scenario and seed run on one machine: the recording every distributed run is compared with."""
    local = tmp_path_factory.mktemp("local")
    result = utsim(["run", str(BASIC), "--out", str(local), "--seed", "1", "--run-id", rid("one-host"), "--force"])
    assert result.returncode == 0, result.stderr
    return local / "run.mcap"


def _split_run(a: Host, b: Host, run_id: str, tmp_path: Path, *world_args: str,
               lease_s: float | None = None) -> list[subprocess.Popen[bytes]]:
    """World, medium and recorder on host a, the agent host on host b, all linked by zenoh TCP endpoints
    (every one with `--lease lease_s` when given)."""
    world_ep = a.endpoint(7447)
    common = ["--run-id", run_id, *(["--lease", f"{lease_s:g}"] if lease_s is not None else [])]
    return [
        start_argv(a.command([*PY, "world", str(BASIC), *common, "--seed", "1", "--listen", world_ep,
                              "--expect", "agents:1", "--expect", "medium", "--expect", "recorder", *world_args]),
                   tmp_path / "world.log"),
        start_argv(a.command([*PY, "medium", *common, "--connect", world_ep,
                              "--listen", a.endpoint(7448)]), tmp_path / "medium.log"),
        start_argv(a.command([*PY, "recorder", *common, "--out", str(tmp_path / "run.mcap"),
                              "--connect", world_ep, "--listen", a.endpoint(7449)]), tmp_path / "recorder.log"),
        start_argv(b.command([*PY, "agents", *common, "--connect", world_ep,
                              "--listen", b.endpoint(7450)]), tmp_path / "agents.log"),
    ]


def _until_joined(world_log: Path, count: int, world: subprocess.Popen[bytes], timeout_s: float = 60.0) -> None:
    """Wait until the world has logged `count` participants joined (and has not ended)."""
    deadline = time.monotonic() + timeout_s
    while world_log.read_text().count("joined") < count:
        assert time.monotonic() < deadline and world.poll() is None, world_log.read_text()[-2000:]
        time.sleep(0.05)


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait()


def test_agents_on_another_host_give_the_same_recording(tmp_path: Path, no_orphans: list[str],
                                                       reference: Path) -> None:
    run_id = rid("two-hosts")
    no_orphans.append(run_id)
    with two_hosts("ut") as (a, b):
        procs = _split_run(a, b, run_id, tmp_path)
        try:
            codes = [p.wait(180) for p in procs]
        finally:
            _stop(procs)
    assert codes == [0, 0, 0, 0], [(tmp_path / f).read_text()[-2000:] for f in ("world.log", "agents.log")]
    assert_same_payloads(reference, tmp_path / "run.mcap")


CUTS = ((10.0, 15.0), (35.0, 40.0))
"""The cut-link test's cuts and answer timeouts, seconds."""
PACE = 4.0
"""The cut-link runs' pace: the 28 s plan lasts 7 s of wall time, so the cut made just after the joins
falls inside the plan however fast the machine (unpaced it would be over in under a second)."""


def test_a_cut_link_stalls_the_lockstep_run_which_resumes_unchanged(tmp_path: Path, no_orphans: list[str],
                                                                    reference: Path) -> None:
    """Two runs at once, each on two hosts of its own: the agent host's link cut for 10 s with a 15 s timeout
    in one and for 35 s with a 40 s one in the other, every service given the lease `utsim run` gives (longer
    than the timeout), on hosts whose TCP is set as the README asks (CUT_TOLERANT_TCP), each run paced
    (PACE) so that the cut falls inside its plan: each link lives through its cut and TCP resumes it within
    a second; each recording is the one-machine (unpaced) run's."""
    with contextlib.ExitStack() as stack:
        runs = []
        for i, (cut_s, timeout_s) in enumerate(CUTS):
            run_id = rid(f"cut-link-{cut_s:g}")
            no_orphans.append(run_id)
            folder = tmp_path / f"cut-{cut_s:g}"
            folder.mkdir()
            a, b = stack.enter_context(two_hosts(f"u{i}c", subnet=f"10.231.{8 + 4 * i}", sysctls=CUT_TOLERANT_TCP))
            procs = _split_run(a, b, run_id, folder, "--timeout", f"{timeout_s:g}", "--pace", f"{PACE:g}",
                               lease_s=lease_for(timeout_s))
            stack.callback(_stop, procs)
            runs.append((cut_s, b, folder, procs))
        for _, _, folder, procs in runs:
            _until_joined(folder / "world.log", 3, procs[0])
        for _, b, _, _ in runs:
            link(b, up=False)
        cut_at, stalled = time.monotonic(), {}
        for cut_s, b, _, procs in runs:  # the shorter cut first
            time.sleep(max(0.0, cut_at + cut_s - time.monotonic()))  # the outage itself is what is tested
            stalled[cut_s] = all(p.poll() is None for p in procs)
            link(b, up=True)
        codes = {cut_s: [p.wait(180) for p in procs] for cut_s, _, _, procs in runs}
    for cut_s, _, folder, _ in runs:
        logs = {name: (folder / f"{name}.log").read_text() for name in ("world", "medium", "agents", "recorder")}
        assert stalled[cut_s] and codes[cut_s] == [0, 0, 0, 0], (cut_s, logs)
        assert "lost" not in logs["world"] and "link closed" not in logs["world"], cut_s  # TCP resumed the link
        assert_same_payloads(reference, folder / "run.mcap")


def _shared_fleet_run(a: Host, b: Host, run_id: str, tmp_path: Path,
                      *world_args: str) -> list[subprocess.Popen[bytes]]:
    """World, medium, recorder and agents-0 on host a, agents-1 on host b, sharing the fleet; a 30 s lease.
    Each one's log is `tmp_path/<name>.log`, the recording `tmp_path/run.mcap`."""
    world_ep = a.endpoint(7447)
    common = ["--run-id", run_id, "--lease", "30"]
    argv = {
        "world": a.command([*PY, "world", str(BASIC), *common, "--seed", "1", "--listen", world_ep,
                            "--expect", "agents:2", "--expect", "medium", "--expect", "recorder", *world_args]),
        "medium": a.command([*PY, "medium", *common, "--connect", world_ep, "--listen", a.endpoint(7448)]),
        "recorder": a.command([*PY, "recorder", *common, "--out", str(tmp_path / "run.mcap"),
                               "--connect", world_ep, "--listen", a.endpoint(7449)]),
        "agents-0": a.command([*PY, "agents", *common, "--name", "agents-0", "--share", "0/2",
                               "--connect", world_ep, "--listen", a.endpoint(7450)]),
        "agents-1": b.command([*PY, "agents", *common, "--name", "agents-1", "--share", "1/2",
                               "--connect", world_ep, "--listen", b.endpoint(7451)]),
    }
    return [start_argv(command, tmp_path / f"{name}.log") for name, command in argv.items()]


def test_an_agent_host_cut_off_past_the_timeout_is_lost_then_comes_back_and_its_uavs_fly_on(
        tmp_path: Path, no_orphans: list[str]) -> None:
    """Two agent hosts sharing the fleet, one on a host of its own whose link is cut for longer than the
    world's timeout (a real-time run at x2, a lease longer than the cut): it is lost, its UAV stops, and
    when the link comes back it answers again, is taken back under its name and its UAV flies its plan
    to the end. (A cut past the lease closes the link and its tokens go: what the world and the host do
    then is tested in tests/test_links.py, and a host whose token goes and comes back in test_faults.py.)"""
    from utsim.messages import LOST

    run_id = rid("rejoin")
    no_orphans.append(run_id)
    world_log, far_log = tmp_path / "world.log", tmp_path / "agents-1.log"
    with hosts_on_bridge("ur", 2, subnet="10.231.10") as (a, b):
        procs = _shared_fleet_run(a, b, run_id, tmp_path, "--speed", "2", "--timeout", "4")
        try:
            _until_joined(world_log, 4, procs[0])
            link(b, up=False)
            time.sleep(10.0)  # past the 4 s timeout
            link(b, up=True)
            codes = [p.wait(120) for p in procs]
        finally:
            _stop(procs)
    logs = world_log.read_text()
    assert codes == [0, 0, 0, 0, 0], (logs[-3000:], far_log.read_text()[-3000:])
    assert "agents/agents-1 lost: no answer" in logs and "agents/agents-1 re-attached 1 UAVs" in logs, logs[-3000:]
    frames = [f for _, f in decoded(tmp_path / "run.mcap", "StateFrame")]
    lost = [f.tick for f in frames if f.status[1] & LOST]  # UAV 2, agents-1's
    assert lost and lost == list(range(lost[0], lost[-1] + 1)), "lost once, for one stretch of frames"
    assert lost[-1] < frames[-1].tick and not (frames[-1].status & LOST).any()
    assert (frames[-1].position[1] != frames[lost[-1]].position[1]).any(), "it flew on after coming back"
    assert "uav 2: plan done" in far_log.read_text()
    [(_, end)] = decoded(tmp_path / "run.mcap", "RunEnd")
    assert end.reason == "all UAVs done"


def test_an_agent_host_cut_off_when_the_run_ends_gets_its_run_end_once_its_link_comes_back(
        tmp_path: Path, no_orphans: list[str]) -> None:
    """A real-time run at x4 to t=20 s: agents-1's link is cut at t=12..16 s and comes back 4 s (wall)
    after the run has ended, within the 12 s timeout. The world stays for it; it fetches the RunEnd and
    ends like the others, exit code 0."""
    run_id = rid("endcut")
    no_orphans.append(run_id)
    world_log = tmp_path / "world.log"
    with hosts_on_bridge("ue", 2, subnet="10.231.11", sysctls=CUT_TOLERANT_TCP) as (a, b):
        progress = tmp_path / "progress.json"
        procs = _shared_fleet_run(a, b, run_id, tmp_path, "--speed", "4", "--timeout", "12", "--until", "20",
                                  "--progress", str(progress))
        try:
            _until_joined(world_log, 4, procs[0])
            while not progress.exists() or json.loads(progress.read_text() or "{}").get("sim_time_s", 0) < 12.0:
                assert procs[0].poll() is None, world_log.read_text()[-3000:]
                time.sleep(0.05)  # (the progress file is replaced whole, once a wall second)
            link(b, up=False)
            while "run ended" not in world_log.read_text():
                assert procs[0].poll() is None, world_log.read_text()[-3000:]
                time.sleep(0.05)
            time.sleep(4.0)  # the world's own end is long past: only the wait for a cut-off host holds it
            still_there = procs[0].poll() is None
            link(b, up=True)
            codes = [p.wait(60) for p in procs]
        finally:
            _stop(procs)
    logs = world_log.read_text()
    far = (tmp_path / "agents-1.log").read_text()
    assert still_there and codes == [0, 0, 0, 0, 0], (logs[-3000:], far[-3000:])
    assert "for agents/agents-1, cut off at the end of the run" in logs and "lost" not in logs, logs[-3000:]
    assert "run ended at tick 200 (until)" in far, far[-3000:]


WATCH_TICK = """
import sys, zenoh
from utsim.keys import Keys
from utsim.messages import StateFrame
from utsim.zconfig import ZenohOptions, open_session
session = open_session(ZenohOptions(connect=(sys.argv[1],)))
frames = session.declare_subscriber(Keys(sys.argv[2]).state, zenoh.handlers.FifoChannel(4096))
print("watching", flush=True)
while StateFrame.decode(frames.recv().payload.to_bytes()).tick < int(sys.argv[3]):
    pass
print("reached", flush=True)
session.close()
"""


def test_a_recorder_on_its_own_host_killed_and_started_again_records_the_rest_into_its_next_part(
        tmp_path: Path, no_orphans: list[str]) -> None:
    """World, medium and agent host on one host, the recorder on another. The recorder is SIGKILLed at tick 60;
    in lockstep the world waits for it; a recorder started again on its host with the same --out records the
    rest of the run into run.part2.mcap, and the readers take both parts as one recording."""
    from utsim.messages import EventKind

    run_id = rid("recorder-again")
    no_orphans.append(run_id)
    world_log, out = tmp_path / "world.log", tmp_path / "run.mcap"
    with hosts_on_bridge("uk", 2, subnet="10.231.11") as (a, b):
        world_ep = a.endpoint(7447)
        common = ["--run-id", run_id]
        procs = [start_argv(a.command([*PY, "world", str(BASIC), *common, "--listen", world_ep, "--timeout", "30",
                                       "--expect", "agents:1", "--expect", "medium", "--expect", "recorder"]),
                            world_log)]
        watcher = subprocess.Popen(a.command([PY[0], "-c", WATCH_TICK, world_ep, run_id, "60"]), cwd=ROOT,
                                   stdout=subprocess.PIPE, text=True)
        try:
            assert watcher.stdout is not None and watcher.stdout.readline().strip() == "watching"
            procs += [start_argv(a.command([*PY, "medium", *common, "--connect", world_ep,
                                            "--listen", a.endpoint(7448)]), tmp_path / "medium.log"),
                      start_argv(a.command([*PY, "agents", *common, "--connect", world_ep,
                                            "--listen", a.endpoint(7449)]), tmp_path / "agents.log")]
            recorder = [*PY, "recorder", *common, "--out", str(out), "--connect", world_ep, "--listen",
                        b.endpoint(7450)]
            first = start_argv(b.command(recorder), tmp_path / "recorder.log")
            procs.append(first)
            assert watcher.stdout.readline().strip() == "reached"
            first.kill()
            deadline = time.monotonic() + 60
            while "waiting up to 30 s for recorder/recorder to come back" not in world_log.read_text():
                assert time.monotonic() < deadline and procs[0].poll() is None, world_log.read_text()[-2000:]
                time.sleep(0.05)
            again = start_argv(b.command(recorder), tmp_path / "recorder-2.log")
            procs.append(again)
            codes = [p.wait(120) for p in (procs[0], procs[1], procs[2], again)]
        finally:
            _stop([*procs, watcher])  # type: ignore[list-item]
    assert codes == [0, 0, 0, 0], world_log.read_text()[-2000:]
    assert "recording the rest into" in (tmp_path / "recorder-2.log").read_text()
    assert (tmp_path / "run.part2.mcap").is_file()
    ticks = [f.tick for _, f in decoded(out, "StateFrame")]  # both parts, in order, each frame once
    assert ticks == sorted(set(ticks)) and ticks[-1] > 200  # the plans' end, recorded by the second
    summary = summarize(out, 1.0)
    assert summary["end_reason"] == "all UAVs done" and summary["uavs"] == 3
    # what the killed recorder had not written out yet (nothing, if it had just written a chunk) is reported
    unrecorded = {tick for a_s, b_s in summary["unrecorded_s"] for tick in range(round(a_s * 10), round(b_s * 10) + 1)}
    assert len(summary["unrecorded_s"]) <= 1 and set(range(ticks[-1] + 1)) - set(ticks) == unrecorded
    events = [(e.kind, e.other) for _, batch in decoded(out, "EventBatch") for e in batch.events
              if e.other == "recorder/recorder"]  # the loss and the return, recorded by the one that returned
    assert events[-2:] == [(EventKind.EVENT_PARTICIPANT_LOST, "recorder/recorder"),
                           (EventKind.EVENT_PARTICIPANT_JOINED, "recorder/recorder")]


def test_stale_forged_replayed_and_garbage_samples_from_a_third_host_change_nothing(
        tmp_path: Path, no_orphans: list[str], reference: Path) -> None:
    """World, medium and recorder on host 1, the agent host on host 2, an intruder on host 3, all on one bridge.

    The intruder (tests/intruder.py) did not join: it sends another run's RunEnd, an empty one, live
    samples with a bit flipped and again unchanged, AgentSteps on the agent host's key and garbage.
    The run ends as the same run on one machine, bit for bit, and every sample it sent is on the
    recorder's refused channel, none on a typed one.
    """
    run_id = rid("intruded")
    no_orphans.append(run_id)
    world_log = tmp_path / "world.log"
    with hosts_on_bridge("ui", 3) as (a, b, c):
        intruder = subprocess.Popen(c.command([*PY[:1], str(Path(__file__).with_name("intruder.py")), run_id,
                                               a.endpoint(7447), str(reference)]), stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True, cwd=Path(__file__).parents[1])
        procs: list[subprocess.Popen[bytes]] = []
        try:
            assert intruder.stdout is not None and intruder.stdout.readline().strip() == "ready"
            procs = _split_run(a, b, run_id, tmp_path)
            out, err = intruder.communicate(timeout=180)
            codes = [p.wait(180) for p in procs]
        finally:
            _stop([*procs, intruder])  # type: ignore[list-item]
    assert intruder.returncode == 0, err[-3000:]
    assert codes == [0, 0, 0, 0], world_log.read_text()[-2000:]
    sent = json.loads(out.splitlines()[-1])
    logs = {name: (tmp_path / f"{name}.log").read_text() for name in ("world", "medium", "agents", "recorder")}
    assert all("Traceback" not in text for text in logs.values())
    assert all("dropped" in logs[name] for name in ("world", "medium", "agents"))
    ended = [line for line in logs["world"].splitlines() if "run ended" in line]
    assert len(ended) == 1 and "all UAVs done" in ended[0]

    here, there = payloads(reference), payloads(tmp_path / "run.mcap")
    refused = [RefusedSample.FromString(data) for data in there.pop("recorder/recorder/refused")]
    assert sorted(here) == sorted(there)
    for topic in here:
        assert here[topic] == there[topic], topic
    by_key: dict[str, int] = {}
    for sample in refused:
        key = sample.key.removeprefix(f"utsim/{run_id}/")
        by_key[key] = by_key.get(key, 0) + 1
    assert by_key == sent
    reasons = {r.reason.split(":")[0] for r in refused}
    assert {"its seal does not check out", "sent again"} <= reasons
    assert any(r.reason.startswith("not sealed for the run") for r in refused)
    assert summarize(tmp_path / "run.mcap", 1.0)["refused_samples"] == sum(sent.values())
