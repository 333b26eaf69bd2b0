"""World, medium and recorder on one host, the agent host on another (network namespaces over veth)."""

from __future__ import annotations

import time
import sys
from pathlib import Path

from conftest import BASIC, rid, start_argv, utsim
from netns import link, two_hosts
from test_run_e2e import _payloads




def test_agents_on_another_host_give_the_same_recording(tmp_path: Path, no_orphans: list[str]) -> None:
    run_id = rid("two-hosts")
    no_orphans.append(run_id)
    local = tmp_path / "local"
    result = utsim(["run", str(BASIC), "--out", str(local), "--seed", "1", "--run-id", rid("one-host")])
    assert result.returncode == 0, result.stderr

    py = [sys.executable, "-m", "utsim"]
    with two_hosts("ut") as (a, b):
        world_ep, medium_ep, rec_ep, agents_ep = a.endpoint(7447), a.endpoint(7448), a.endpoint(7449), b.endpoint(7450)
        procs = [
            start_argv(a.command([*py, "world", str(BASIC), "--run-id", run_id, "--seed", "1", "--listen", world_ep,
                              "--expect", "agents:1", "--expect", "medium", "--expect", "recorder"]),
                   tmp_path / "world.log"),
            start_argv(a.command([*py, "medium", "--run-id", run_id, "--connect", world_ep, "--listen", medium_ep]),
                   tmp_path / "medium.log"),
            start_argv(a.command([*py, "recorder", "--run-id", run_id, "--out", str(tmp_path / "run.mcap"),
                              "--connect", world_ep, "--listen", rec_ep]), tmp_path / "recorder.log"),
            start_argv(b.command([*py, "agents", "--run-id", run_id, "--connect", world_ep, "--listen", agents_ep]),
                   tmp_path / "agents.log"),
        ]
        try:
            codes = [p.wait(180) for p in procs]
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.wait()
    assert codes == [0, 0, 0, 0], [(tmp_path / f).read_text()[-2000:] for f in ("world.log", "agents.log")]
    here, there = _payloads(local / "run.mcap"), _payloads(tmp_path / "run.mcap")
    assert sorted(here) == sorted(there)
    for topic in here:
        assert here[topic] == there[topic], topic


def test_a_cut_link_stalls_the_lockstep_run_which_resumes_unchanged(tmp_path: Path, no_orphans: list[str]) -> None:
    run_id = rid("cut-link")
    no_orphans.append(run_id)
    local = tmp_path / "local"
    result = utsim(["run", str(BASIC), "--out", str(local), "--seed", "1", "--run-id", rid("cut-link-ref")])
    assert result.returncode == 0, result.stderr

    py = [sys.executable, "-m", "utsim"]
    with two_hosts("uc", subnet="10.231.8") as (a, b):
        world_ep = a.endpoint(7447)
        world_log = tmp_path / "world.log"
        procs = [
            start_argv(a.command([*py, "world", str(BASIC), "--run-id", run_id, "--seed", "1", "--listen", world_ep,
                              "--timeout", "30", "--expect", "agents:1", "--expect", "medium",
                              "--expect", "recorder"]), world_log),
            start_argv(a.command([*py, "medium", "--run-id", run_id, "--connect", world_ep,
                              "--listen", a.endpoint(7448)]), tmp_path / "medium.log"),
            start_argv(a.command([*py, "recorder", "--run-id", run_id, "--out", str(tmp_path / "run.mcap"),
                              "--connect", world_ep, "--listen", a.endpoint(7449)]), tmp_path / "recorder.log"),
            start_argv(b.command([*py, "agents", "--run-id", run_id, "--connect", world_ep,
                              "--listen", b.endpoint(7450)]), tmp_path / "agents.log"),
        ]
        try:
            deadline = time.monotonic() + 60
            while world_log.read_text().count("joined") < 3:
                assert time.monotonic() < deadline and procs[0].poll() is None
                time.sleep(0.05)
            link(b, up=False)
            time.sleep(3.0)  # the outage itself is what is tested: three wall seconds without the agent host
            stalled = procs[0].poll() is None
            link(b, up=True)
            codes = [p.wait(180) for p in procs]
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.wait()
    assert stalled and codes == [0, 0, 0, 0], world_log.read_text()[-2000:]
    assert "lost" not in world_log.read_text()
    here, there = _payloads(local / "run.mcap"), _payloads(tmp_path / "run.mcap")
    for topic in here:
        assert here[topic] == there[topic], topic
