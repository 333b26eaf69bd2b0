"""World, medium and recorder on one host, the agent host on another (network namespaces over veth)."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from conftest import BASIC, rid, start_argv, utsim
from netns import Host, link, two_hosts
from test_run_e2e import _payloads

PY = [sys.executable, "-m", "utsim"]


def _reference(tmp_path: Path, name: str) -> Path:
    """The same scenario and seed run on one machine: the recording to compare with."""
    local = tmp_path / "local"
    result = utsim(["run", str(BASIC), "--out", str(local), "--seed", "1", "--run-id", rid(name)])
    assert result.returncode == 0, result.stderr
    return local / "run.mcap"


def _split_run(a: Host, b: Host, run_id: str, tmp_path: Path, *world_args: str) -> list[subprocess.Popen[bytes]]:
    """World, medium and recorder on host a, the agent host on host b, all linked by zenoh TCP endpoints."""
    world_ep = a.endpoint(7447)
    return [
        start_argv(a.command([*PY, "world", str(BASIC), "--run-id", run_id, "--seed", "1", "--listen", world_ep,
                              "--expect", "agents:1", "--expect", "medium", "--expect", "recorder", *world_args]),
                   tmp_path / "world.log"),
        start_argv(a.command([*PY, "medium", "--run-id", run_id, "--connect", world_ep,
                              "--listen", a.endpoint(7448)]), tmp_path / "medium.log"),
        start_argv(a.command([*PY, "recorder", "--run-id", run_id, "--out", str(tmp_path / "run.mcap"),
                              "--connect", world_ep, "--listen", a.endpoint(7449)]), tmp_path / "recorder.log"),
        start_argv(b.command([*PY, "agents", "--run-id", run_id, "--connect", world_ep,
                              "--listen", b.endpoint(7450)]), tmp_path / "agents.log"),
    ]


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait()


def _assert_same_payloads(reference: Path, recording: Path) -> None:
    here, there = _payloads(reference), _payloads(recording)
    assert sorted(here) == sorted(there)
    for topic in here:
        assert here[topic] == there[topic], topic


def test_agents_on_another_host_give_the_same_recording(tmp_path: Path, no_orphans: list[str]) -> None:
    run_id = rid("two-hosts")
    no_orphans.append(run_id)
    reference = _reference(tmp_path, "one-host")
    with two_hosts("ut") as (a, b):
        procs = _split_run(a, b, run_id, tmp_path)
        try:
            codes = [p.wait(180) for p in procs]
        finally:
            _stop(procs)
    assert codes == [0, 0, 0, 0], [(tmp_path / f).read_text()[-2000:] for f in ("world.log", "agents.log")]
    _assert_same_payloads(reference, tmp_path / "run.mcap")


def test_a_cut_link_stalls_the_lockstep_run_which_resumes_unchanged(tmp_path: Path, no_orphans: list[str]) -> None:
    run_id = rid("cut-link")
    no_orphans.append(run_id)
    reference = _reference(tmp_path, "cut-link-ref")
    world_log = tmp_path / "world.log"
    with two_hosts("uc", subnet="10.231.8") as (a, b):
        procs = _split_run(a, b, run_id, tmp_path, "--timeout", "30")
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
            _stop(procs)
    assert stalled and codes == [0, 0, 0, 0], world_log.read_text()[-2000:]
    assert "lost" not in world_log.read_text()
    _assert_same_payloads(reference, tmp_path / "run.mcap")
