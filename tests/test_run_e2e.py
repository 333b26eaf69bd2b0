"""`utsim run` end to end: four processes over zenoh, the paper's first scenario, read back from run.mcap."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers.commands import BASIC, ROOT, processes_mentioning, rid, utsim
from helpers.recordings import payloads
from mcap.reader import make_reader

from utsim.messages import COLLIDED, EventKind, MessageKind
from utsim.recording import decoded, read_metadata, records
from utsim.scenario import Move, load


@pytest.fixture(scope="module")
def basic_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("basic")
    result = utsim(["run", str(BASIC), "--out", str(out), "--seed", "1", "--run-id", rid("e2e-basic-a")])
    assert result.returncode == 0, result.stderr
    return out


def test_run_leaves_recording_and_summary(basic_run: Path) -> None:
    summary = json.loads((basic_run / "summary.json").read_text())
    for key in ("uavs", "collided", "at_end", "sim_time_s", "wall_time_s", "ticking_wall_s", "realtime_factor",
                "messages"):
        assert key in summary
    assert summary["uavs"] == 3 and summary["collided"] == 0
    # all three hover at their last targets: active (not collided, not lost), in the air, powered
    assert summary["at_end"] == {"active": 3, "airborne": 3, "on_ground": 0, "powered": 3, "collided": 0, "lost": 0}
    assert summary["end_reason"] == "all UAVs done"
    assert set(summary["messages"]) >= {"sent", "delivered", "faded", "congested", "beyond_reach", "periodic"}
    assert "dropped" not in summary["messages"]
    assert summary["messages"]["sent"] == summary["messages"]["periodic"] + summary["messages"]["status"]
    assert summary["messages"]["periodic"] > 0 and summary["messages"]["status"] > 0
    assert summary["messages"]["delivered"] > 0
    assert all(code == 0 for code in summary["exit_codes"].values())


def test_every_uav_ends_at_its_last_move_target(basic_run: Path) -> None:
    scenario = load(BASIC)
    *_, (_, last) = decoded(basic_run / "run.mcap", "StateFrame")
    for uav in scenario.uavs:
        target = [a for a in uav.actions if isinstance(a, Move)][-1].target
        row = int(np.flatnonzero(last.ids == uav.id)[0])
        assert np.linalg.norm(last.position[row] - np.array(target)) < 1.0, uav.name
    assert not (last.status & COLLIDED).any()


def test_no_collision_events(basic_run: Path) -> None:
    kinds = [e.kind for _, batch in decoded(basic_run / "run.mcap", "EventBatch") for e in batch.events]
    assert EventKind.EVENT_COLLIDED not in kinds
    assert kinds.count(EventKind.EVENT_PARTICIPANT_JOINED) == 3
    assert kinds.count(EventKind.EVENT_PLAN_DONE) == 3


def test_periodic_messages_at_the_configured_period(basic_run: Path) -> None:
    period_ns = int(load(BASIC).periodic_period_s * 1e9)
    sent: dict[int, list[int]] = {}
    for _, step in decoded(basic_run / "run.mcap", "AgentStep"):
        for tx in step.transmissions:
            assert tx.kind in (MessageKind.MESSAGE_PERIODIC, MessageKind.MESSAGE_STATUS)
            if tx.kind == MessageKind.MESSAGE_PERIODIC:
                sent.setdefault(tx.sender, []).append(tx.sim_time_ns)
    *_, (end_ns, _) = decoded(basic_run / "run.mcap", "StateFrame")
    expected = list(range(period_ns, end_ns + 1, period_ns))
    assert len(expected) >= 4
    assert sorted(sent) == [1, 2, 3]
    for sender, times in sent.items():
        assert times == expected[: len(times)] and len(times) >= len(expected) - 1, sender


def test_recording_is_indexed_mcap_with_schemas(basic_run: Path) -> None:
    with open(basic_run / "run.mcap", "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        for channel in summary.channels.values():
            assert channel.message_encoding == "protobuf"
            schema = summary.schemas[channel.schema_id]
            assert schema.encoding == "protobuf" and schema.data
        count = sum(1 for _ in reader.iter_messages())
        assert count == summary.statistics.message_count > 0


def test_same_seed_gives_identical_payloads(basic_run: Path, tmp_path: Path, no_orphans: list[str]) -> None:
    """Also at another compression level: the level changes the chunks, never what they hold."""
    no_orphans.append(rid("e2e-basic-b"))
    result = utsim(["run", str(BASIC), "--out", str(tmp_path), "--seed", "1", "--run-id", rid("e2e-basic-b"),
                    "--zstd-level", "9"])
    assert result.returncode == 0, result.stderr
    first, second = payloads(basic_run / "run.mcap"), payloads(tmp_path / "run.mcap")
    assert sorted(first) == sorted(second)
    for topic in first:
        assert first[topic] == second[topic], topic
    assert read_metadata(basic_run / "run.mcap")["utsim"]["zstd_level"] == "1"
    assert read_metadata(tmp_path / "run.mcap")["utsim"]["zstd_level"] == "9"


def test_bad_scenario_fails_before_any_process(tmp_path: Path) -> None:
    bad = tmp_path / "bad.xml"
    bad.write_text(BASIC.read_text().replace("move x88 y50 z-76.4", "move x88 y50"))
    out = tmp_path / "out"
    result = utsim(["run", str(bad), "--out", str(out)], timeout_s=60)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{bad}:" in lines[0] and "missing z" in lines[0]
    assert not out.exists()


def test_missing_scenario_file(tmp_path: Path) -> None:
    result = utsim(["run", str(tmp_path / "nope.xml"), "--out", str(tmp_path / "out")], timeout_s=60)
    assert result.returncode == 2 and "nope.xml: no such file" in result.stderr


@pytest.mark.parametrize(("args", "says"), [
    (["--agent-hosts", "0"], "--agent-hosts: must be at least 1, got 0"),
    (["--until", "abc"], "--until: expected a number, got 'abc'"),
    (["--until", "nan"], "--until: must be a positive number, got nan"),
    (["--mavlink", "7"], "--mavlink: no vehicle 7 (vehicles: 0..2)"),
    (["--mavlink", "foo"], "--mavlink 'foo': not a vehicle index"),
])
def test_run_options_that_cannot_be_obeyed_fail_before_any_process(tmp_path: Path, args: list[str],
                                                                   says: str) -> None:
    out = tmp_path / "out"
    result = utsim(["run", str(BASIC), "--out", str(out), *args], timeout_s=60)
    assert result.returncode == 2
    assert says in result.stderr.strip().splitlines()[-1]
    assert not out.exists()


def test_an_output_folder_that_cannot_be_made_is_named(tmp_path: Path) -> None:
    taken = tmp_path / "file"
    taken.write_text("")
    result = utsim(["run", str(BASIC), "--out", str(taken)], timeout_s=60)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [f"utsim run: cannot write the run to {taken}: Not a directory"]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_stops_every_child_and_keeps_the_recording(tmp_path: Path, signum: int,
                                                             no_orphans: list[str]) -> None:
    run_id = rid(f"e2e-signal-{signum}")
    no_orphans.append(run_id)
    proc = subprocess.Popen([sys.executable, "-m", "utsim", "run", str(BASIC), "--out", str(tmp_path),
                             "--run-id", run_id, "--speed", "1"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    recorder_log = tmp_path / "logs" / "recorder.log"
    deadline = time.monotonic() + 60
    while not (recorder_log.exists() and "admitted" in (tmp_path / "logs" / "world.log").read_text(errors="replace")
               and (tmp_path / "run.mcap").exists()):
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read() if proc.stderr else ""
        time.sleep(0.1)
    progress = tmp_path / "logs" / "progress.json"
    while not progress.exists() or json.loads(progress.read_text() or "{}").get("sim_time_s", 0) < 2.0:
        assert proc.poll() is None and time.monotonic() < deadline, "the run never reached t=2 s"
        time.sleep(0.05)  # a couple of simulated seconds recorded (the progress file is replaced whole)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    frames = list(decoded(tmp_path / "run.mcap", "StateFrame"))
    assert len(frames) > 10
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["interrupted"] in ("SIGINT", "SIGTERM")
    assert summary["end_reason"] == f"interrupted ({summary['interrupted']})"
    for role in ("world", "medium", "agents"):  # every service's stage times, however it ended
        stats = json.loads((tmp_path / "logs" / f"{role}.stats.json").read_text())
        assert stats["ticks"] > 10, role


def test_real_time_pacing_follows_the_wall_clock(tmp_path: Path, no_orphans: list[str]) -> None:
    no_orphans.append(rid("e2e-realtime"))
    result = utsim(["run", str(BASIC), "--out", str(tmp_path), "--run-id", rid("e2e-realtime"), "--speed", "4",
                    "--until", "6"])
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["end_reason"] == "until" and summary["sim_time_s"] == pytest.approx(6.0)
    frames = [f for _, f in decoded(tmp_path / "run.mcap", "StateFrame")]
    assert not any(f.lockstep for f in frames)
    # 6 simulated seconds at 4x take at least 1.5 s of wall time (an upper bound belongs to benchmarks)
    assert summary["wall_time_s"] >= 1.5
    # the speed is the ticking's own: from the first frame to the last, start-up left out
    assert 1.4 <= summary["ticking_wall_s"] < summary["wall_time_s"]
    assert summary["realtime_factor"] == pytest.approx(6.0 / summary["ticking_wall_s"], rel=0.01)


def test_a_paced_lockstep_run_is_held_to_its_pace_and_records_what_an_unpaced_one_does(
        basic_run: Path, tmp_path: Path, no_orphans: list[str]) -> None:
    no_orphans.append(rid("e2e-paced"))
    result = utsim(["run", str(BASIC), "--out", str(tmp_path), "--seed", "1", "--run-id", rid("e2e-paced"),
                    "--pace", "4", "--until", "6"])
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["end_reason"] == "until" and summary["ticking_wall_s"] >= 1.4  # 6 sim s at 4x at most
    paced = [r.data for r in records(tmp_path / "run.mcap", ["StateFrame"])]
    unpaced = [r.data for r in records(basic_run / "run.mcap", ["StateFrame"])][:len(paced)]
    assert len(paced) == 61 and paced == unpaced  # ticks 0..60, byte for byte


def test_utsim_run_killed_takes_its_children_along(tmp_path: Path, no_orphans: list[str]) -> None:
    """Killed once its run has started (its three participants have joined the world: all four services
    are running their own code), `utsim run` leaves nothing behind."""
    run_id = rid("e2e-sigkill")
    no_orphans.append(run_id)
    proc = subprocess.Popen([sys.executable, "-m", "utsim", "run", str(BASIC), "--out", str(tmp_path),
                             "--run-id", run_id, "--speed", "1"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    world_log = tmp_path / "logs" / "world.log"
    deadline = time.monotonic() + 60
    while not world_log.exists() or world_log.read_text().count(" joined") < 3:
        assert proc.poll() is None and time.monotonic() < deadline, "the run never started"
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 30
    while left := processes_mentioning(run_id):
        assert time.monotonic() < deadline, [p.cmdline() for p in left]
        time.sleep(0.1)


def test_a_child_whose_utsim_run_died_before_it_could_exec_exits_at_once() -> None:
    """The fork of a service can outlive `utsim run` killed before the service set its parent-death signal
    (a kill between fork and exec): the child sees it is no longer the parent's and exits, never orphaned."""
    from cli.run import ORPHANED_EXIT, dies_with

    parent = subprocess.Popen([sys.executable, "-c", "pass"])  # a pid that is not the child's parent
    parent.wait()
    orphan = subprocess.run([sys.executable, "-c", "print('ran')"], preexec_fn=dies_with(parent.pid),
                            capture_output=True, text=True, timeout=30)
    assert (orphan.returncode, orphan.stdout) == (ORPHANED_EXIT, "")
    kept = subprocess.run([sys.executable, "-c", "print('ran')"], preexec_fn=dies_with(os.getpid()),
                          capture_output=True, text=True, timeout=30)
    assert (kept.returncode, kept.stdout) == (0, "ran\n")


def test_every_command_reaching_an_autopilot_is_recorded(basic_run: Path) -> None:
    commands: dict[str, list[tuple[str, str]]] = {}
    for record in records(basic_run / "run.mcap", ["EventBatch"]):
        for e in record.decode().events:
            if e.kind == EventKind.EVENT_COMMAND:
                assert record.topic.endswith("/agents/agents/events")
                commands.setdefault(e.uav_name, []).append((e.other, e.detail))
    scenario = load(BASIC)
    for uav in scenario.uavs:
        assert commands[uav.name] == [("plan", f"{a.text}: ACCEPTED") for a in uav.actions]


def test_drone_1_senses_in_the_order_of_the_papers_first_scenario(basic_run: Path) -> None:
    """Figure 8: the building sensed then lost, drone 2 then drone 3 sensed, drone 2 lost, the house
    sensed, drone 3 lost, the house lost (by distance to the object's surface, from the recording)."""
    seen = [(e.kind, e.other, t) for t, batch in decoded(basic_run / "run.mcap", "EventBatch") for e in batch.events
            if e.uav == 1 and e.kind in (EventKind.EVENT_DETECTED, EventKind.EVENT_OUT_OF_RANGE)]
    D, L = EventKind.EVENT_DETECTED, EventKind.EVENT_OUT_OF_RANGE
    assert [(k, o) for k, o, _ in seen] == [
        (D, "Passive Object 1"), (L, "Passive Object 1"), (D, "drone 2"), (D, "drone 3"), (L, "drone 2"),
        (D, "Passive Object 2"), (L, "drone 3"), (L, "Passive Object 2")]
    assert seen[0][2] < 1e9 and 4e9 < seen[1][2] < 9e9  # the building at once, lost a few seconds later


def test_an_earlier_run_is_not_overwritten_unless_forced(tmp_path: Path) -> None:
    out = tmp_path / "run"
    (out / "utsim-logs").mkdir(parents=True)
    (out / "utsim-logs" / "messages.csv").write_text("time_s\n")
    (out / "run.mcap").write_bytes(b"an earlier recording")
    (out / "notes.txt").write_text("mine\n")
    refused = utsim(["run", str(BASIC), "--out", str(out), "--until", "1"], timeout_s=60)
    assert refused.returncode == 2 and refused.stderr.strip().splitlines() == [
        f"utsim run: {out} holds an earlier run (run.mcap, utsim-logs): give another --out, or --force to replace it"]
    assert (out / "run.mcap").read_bytes() == b"an earlier recording" and not (out / "logs").exists()
    done = utsim(["run", str(BASIC), "--out", str(out), "--until", "1", "--force", "--run-id", rid("e2e-force")])
    assert done.returncode == 0, done.stderr
    assert not (out / "utsim-logs").exists() and (out / "notes.txt").read_text() == "mine\n"
    assert json.loads((out / "summary.json").read_text())["sim_time_s"] >= 1.0


def test_a_port_taken_before_its_service_binds_it_starts_the_services_again(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        no_orphans: list[str]) -> None:
    """Another program may take a picked port before the service binds it: the run starts again elsewhere."""
    import socket

    import cli.run as run_module
    from utsim.zconfig import free_port

    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        taken = holder.getsockname()[1]
        picks = iter([taken])  # the world's first pick is the held port, every later pick a free one
        monkeypatch.setattr(run_module, "free_port", lambda: next(picks, None) or free_port())
        run_id = rid("taken-port")
        no_orphans.append(run_id)
        code = run_module.run(run_module.RunOptions(scenario=str(BASIC), out_dir=str(tmp_path / "run"),
                                                    until_s=1.0, run_id=run_id))
    assert code == 0
    assert "the port of world was taken; started again" in capsys.readouterr().err
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["exit_codes"] == {"world": 0, "medium": 0, "agents": 0, "recorder": 0}
    assert summary["sim_time_s"] == pytest.approx(1.0, abs=0.05)


def test_a_service_whose_listen_port_is_taken_exits_with_its_own_code(tmp_path: Path) -> None:
    import socket

    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        endpoint = f"tcp/127.0.0.1:{holder.getsockname()[1]}"
        for service in (["medium"], ["recorder", "--out", str(tmp_path / "r.mcap")], ["agents"]):
            done = utsim([*service, "--run-id", rid("taken"), "--listen", endpoint], timeout_s=60)
            assert done.returncode == 75, (service, done.stderr)
            assert f"a listen endpoint is taken ({endpoint})" in done.stderr


def test_the_orphan_check_sees_only_this_sessions_processes() -> None:
    import os

    from helpers.commands import SESSION_TAG, processes_mentioning

    marker = rid("orphan-check")
    script = "import time; time.sleep(60)"
    others = {k: v for k, v in os.environ.items() if k != SESSION_TAG}
    foreign = subprocess.Popen([sys.executable, "-c", script, marker], env=others)  # another program's
    own = subprocess.Popen([sys.executable, "-c", script, marker])
    try:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not processes_mentioning(marker):
            time.sleep(0.05)
        assert [p.pid for p in processes_mentioning(marker)] == [own.pid]
    finally:
        for proc in (foreign, own):
            proc.kill()
            proc.wait()


def test_a_run_on_a_terminal_shows_its_progress_and_is_quiet_in_a_pipe(tmp_path: Path, no_orphans: list[str]) -> None:
    from helpers.commands import on_a_terminal

    run_id = rid("progress")
    no_orphans.append(run_id)
    code, text = on_a_terminal(["--log-level", "WARNING", "run", str(BASIC), "--out", str(tmp_path / "tty"),
                                "--run-id", run_id])
    assert code == 0, text
    lines = [part for part in text.split("\r") if part.startswith("utsim run: t=")]
    assert lines, text
    assert "of about 29 s" in lines[0] and "x real time" in lines[0] and "/3 UAVs done" in lines[0]
    assert "3/3 UAVs done" in lines[-1]  # the last line is the end of the run
    assert "summarising the recording" in text and "summarised in" in text
    summary = json.loads((tmp_path / "tty" / "summary.json").read_text())
    assert summary["summary_wall_s"] > 0
    quiet = utsim(["--log-level", "WARNING", "run", str(BASIC), "--out", str(tmp_path / "pipe"), "--run-id", run_id])
    assert quiet.returncode == 0 and "\r" not in quiet.stderr and "x real time" not in quiet.stderr


@pytest.mark.parametrize("option", ["--view", "--foxglove-port"])
def test_a_taken_view_port_fails_before_any_process(tmp_path: Path, option: str) -> None:
    import socket

    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        port = holder.getsockname()[1]
        done = utsim(["run", str(BASIC), "--out", str(tmp_path / "out"), option, str(port)], timeout_s=60)
    assert done.returncode == 2 and f"{option} {port}: the port is taken" in done.stderr, done.stderr
    assert "live view on" not in done.stderr and not (tmp_path / "out" / "logs").exists()
