"""Each service started on its own, as on separate machines: explicit endpoints, a shared run id.

Two agent hosts split the fleet; one is killed mid-run. The world declares it lost when its
liveliness token goes, records the loss, and the run goes on to its end with the other host.
"""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import numpy as np
from helpers.commands import BASIC, rid, start

from utsim.messages import LOST, EventKind
from utsim.recording import decoded
from utsim.zconfig import free_port, loopback_endpoint


def thread_names(pid: int) -> list[str]:
    """The names of a process's threads (zenoh names its runtime threads rx-0, tx-0, app-0, ...)."""
    return sorted((task / "comm").read_text().strip() for task in Path(f"/proc/{pid}/task").iterdir())


def test_lost_agent_host_is_recorded_and_the_run_goes_on(tmp_path: Path, no_orphans: list[str]) -> None:
    run_id = rid("by-hand-lost")
    no_orphans.append(run_id)
    world_ep = loopback_endpoint(free_port())
    eps = [loopback_endpoint(free_port()) for _ in range(4)]
    procs = {
        "world": start(["world", str(BASIC), "--run-id", run_id, "--listen", world_ep, "--timeout", "1",
                        "--expect", "agents:2", "--expect", "medium", "--expect", "recorder", "--speed", "4",
                        "--progress", str(tmp_path / "progress.json")],
                       tmp_path / "world.log"),
        "medium": start(["medium", "--run-id", run_id, "--connect", world_ep, "--listen", eps[0]],
                        tmp_path / "medium.log"),
        "agents-a": start(["agents", "--run-id", run_id, "--name", "agents-a", "--share", "0/2",
                           "--connect", world_ep, "--listen", eps[1]], tmp_path / "agents-a.log"),
        "agents-b": start(["agents", "--run-id", run_id, "--name", "agents-b", "--share", "1/2",
                           "--connect", world_ep, "--listen", eps[2]], tmp_path / "agents-b.log"),
        "recorder": start(["recorder", "--run-id", run_id, "--out", str(tmp_path / "run.mcap"),
                           "--connect", world_ep, "--listen", eps[3]], tmp_path / "recorder.log"),
    }
    try:
        deadline = time.monotonic() + 60
        while "joined" not in (tmp_path / "world.log").read_text() or \
                (tmp_path / "world.log").read_text().count("joined") < 4:
            assert time.monotonic() < deadline and procs["world"].poll() is None
            time.sleep(0.1)
        progress = tmp_path / "progress.json"
        while not progress.exists() or json.loads(progress.read_text() or "{}").get("sim_time_s", 0) < 3.0:
            assert time.monotonic() < deadline and procs["world"].poll() is None  # a few seconds with both hosts
            time.sleep(0.05)
        for role, proc in procs.items():  # each service runs zenoh's receiving on two threads, the rest on one
            threads = thread_names(proc.pid)
            runtimes = sorted({t.split("-")[0] for t in threads if t.split("-")[0] in ("app", "rx", "tx", "net", "acc")})
            assert runtimes == ["app", "rx"] and "rx-1" in threads and "rx-2" not in threads, (role, threads)
        procs["agents-b"].send_signal(signal.SIGKILL)
        assert procs["world"].wait(120) == 0
        for role in ("medium", "agents-a", "recorder"):
            assert procs[role].wait(30) == 0, role
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()

    batches = [batch for _, batch in decoded(tmp_path / "run.mcap", "EventBatch")]
    events = [e for batch in batches for e in batch.events]
    lost = [(batch.tick, e) for batch in batches for e in batch.events if e.kind == EventKind.EVENT_PARTICIPANT_LOST]
    assert [e.other for _, e in lost] == ["agents/agents-b"]
    frames = [frame for _, frame in decoded(tmp_path / "run.mcap", "StateFrame")]
    last = frames[-1]
    # agents-b flew share 1 of 2: UAV 2; UAVs 1 and 3 flew on and finished
    lost_ids = last.ids[(last.status & LOST) != 0].tolist()
    assert lost_ids == [2]
    after = [frame for frame in frames if frame.tick > lost[0][0]]
    assert after and not [f.tick for f in after if "agents/agents-b" in f.answered]
    # in real time a frame lists the hosts that answered one of its last three ticks: one held up a moment is left out
    assert sum("agents/agents-a" in f.answered for f in after) > len(after) // 2
    done = [e.uav for e in events if e.kind == EventKind.EVENT_PLAN_DONE]
    assert sorted(done) == [1, 3]
    assert np.isfinite(last.position).all()
