"""World, medium and recorder on one host, the agent host on another (network namespaces over veth), an intruder."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from conftest import BASIC, rid, start_argv, utsim
from netns import Host, hosts_on_bridge, link, two_hosts
from test_run_e2e import _payloads

from utsim.proto.utsim_pb2 import RefusedSample
from utsim.summary import summarize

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


def test_stale_forged_replayed_and_garbage_samples_from_a_third_host_change_nothing(
        tmp_path: Path, no_orphans: list[str]) -> None:
    """World, medium and recorder on host 1, the agent host on host 2, an intruder on host 3, all on one bridge.

    The intruder (tests/intruder.py) did not join: it sends another run's RunEnd, an empty one, live
    samples with a bit flipped and again unchanged, AgentSteps on the agent host's key and garbage.
    The run ends as the same run on one machine, bit for bit, and every sample it sent is on the
    recorder's refused channel, none on a typed one.
    """
    run_id = rid("intruded")
    no_orphans.append(run_id)
    reference = _reference(tmp_path, "intruded-ref")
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

    here, there = _payloads(reference), _payloads(tmp_path / "run.mcap")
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
