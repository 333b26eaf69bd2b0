"""`utsim study run --scheduler`: a study's cases on a Dask distributed cluster, its scheduler and workers each on a
host of its own (network namespaces on one bridge), the client beside the scheduler."""

from __future__ import annotations

import os
import pty
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import psutil
import pytest
from helpers.commands import BASIC, ROOT, start_argv, utsim
from helpers.netns import Host, hosts_on_bridge, unavailable
from test_study import rows, wait_for, write

from cli.studies.cases import plan
from cli.studies.study_file import read_study

SUBNET = "10.231.20"
SCHEDULER = f"tcp://{SUBNET}.1:8786"
DASK = [sys.executable, "-m", "dask"]
STUDY = f"""\
[study]
name = "on-a-cluster"

[scenario]
file = "{BASIC}"

[factors]
seed = {{seeds}}
cruise_speed_mps = {{speeds}}

[run]
until_s = 6
"""
"""scenarios/paper/basic.xml for 6 s of sim time, a few seconds of wall time per case."""
SIX = STUDY.format(seeds="[1, 2, 3]", speeds="[3, 5]")
STOPPED_WITHIN_S = 40.0
"""A run told to stop (SIGTERM: it stops its services, 10 s grace each) has ended within this long."""


def text(path: Path) -> str:
    return path.read_text(errors="replace") if path.is_file() else ""


def comparable(table: list[dict[str, str]]) -> list[dict[str, str]]:
    """Rows as the same study gives them anywhere: without the wall time and where a recording was kept."""
    return [{k: v for k, v in row.items() if k not in ("wall_s", "recording")} for row in table]


def utsim_runs(worker: psutil.Process) -> list[psutil.Process]:
    """The `utsim run` processes of a worker whose services have started (its cases in progress)."""
    found = []
    for child in worker.children():
        try:
            if "utsim" in child.cmdline() and "run" in child.cmdline() and child.children():
                found.append(child)
        except psutil.NoSuchProcess:
            continue
    return found


def ended(procs: list[psutil.Process]) -> bool:
    """Whether every one of `procs` has exited (a zombie waiting for its new parent to reap it has)."""
    for proc in procs:
        try:
            if proc.is_running() and proc.status() != psutil.STATUS_ZOMBIE:
                return False
        except psutil.NoSuchProcess:
            continue
    return True


def stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def on_a_terminal(argv: list[str], timeout_s: float = 120.0) -> tuple[int, str]:
    """Run `argv` with its output on a pseudo-terminal, as in a user's shell: (exit code, what it showed)."""
    leader, follower = pty.openpty()
    proc = subprocess.Popen(argv, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=follower, stderr=follower)
    os.close(follower)
    shown = b""
    try:
        while chunk := _read(leader):
            shown += chunk
    finally:
        os.close(leader)
    return proc.wait(timeout_s), shown.decode(errors="replace")


def _read(fd: int) -> bytes:
    try:
        return os.read(fd, 4096)
    except OSError:  # the other end closed: the command is over
        return b""


def in_host(host: Host, args: list[str]) -> list[str]:
    """`utsim ARGS...` run on `host`."""
    return host.command([sys.executable, "-m", "utsim", "--log-level", "WARNING", *args])


@pytest.fixture(scope="module")
def hosts(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Host, ...]]:
    """Three hosts: the Dask scheduler (and each test's client) on the first, its workers on the others."""
    reason = unavailable()
    if reason:
        pytest.skip(reason)
    log = tmp_path_factory.mktemp("scheduler") / "scheduler.log"
    with hosts_on_bridge("udk", 3, subnet=SUBNET) as made:
        scheduler = start_argv(made[0].command([*DASK, "scheduler", "--host", made[0].address, "--port", "8786",
                                                "--no-dashboard"]), log)
        try:
            wait_for("the scheduler to listen", lambda: scheduler.poll() is not None or "Scheduler at:" in text(log),
                     timeout_s=60)
            assert scheduler.poll() is None, text(log)
            yield made
        finally:
            stop(scheduler)


def start_workers(hosts: tuple[Host, ...], folder: Path, before: list[str] | None = None) -> list[subprocess.Popen[bytes]]:
    """A worker on each host but the scheduler's, one thread each, without a nanny (a worker killed stays dead),
    registered with the scheduler; `before`: what runs the worker (env ...)."""
    procs = [start_argv(host.command([*(before or []), *DASK, "worker", SCHEDULER, "--nthreads", "1", "--no-nanny",
                                      "--name", f"worker-{i}", "--local-directory", str(folder / f"dask-{i}")]),
                        folder / f"worker-{i}.log")
             for i, host in enumerate(hosts[1:], start=1)]
    for i, proc in enumerate(procs, start=1):
        log = folder / f"worker-{i}.log"
        wait_for(f"worker {i} to register", lambda: proc.poll() is not None or "Registered to" in text(log),
                 timeout_s=60)
        assert proc.poll() is None, text(log)
    return procs


@pytest.fixture
def workers(hosts: tuple[Host, ...], tmp_path: Path) -> Iterator[list[subprocess.Popen[bytes]]]:
    procs = start_workers(hosts, tmp_path)
    try:
        yield procs
    finally:
        for proc in procs:
            stop(proc)


def test_a_study_outlives_a_worker_killed_mid_case_and_gives_the_rows_of_a_local_run(
        no_orphans: list[str], hosts: tuple[Host, ...], workers: list[subprocess.Popen[bytes]],
        tmp_path: Path) -> None:
    no_orphans.append(str(tmp_path))
    study = write(tmp_path, SIX)
    out = tmp_path / "cluster"
    client = start_argv(in_host(hosts[0], ["study", "run", str(study), "--out", str(out), "--scheduler", SCHEDULER,
                                           "--worker-dir", str(tmp_path / "on-workers")]), tmp_path / "client.log")
    try:
        victim = psutil.Process(workers[0].pid)
        wait_for("a finished case, and worker 1 running another", lambda: client.poll() is not None or (
            (out / "results.csv").is_file() and len(rows(out / "results.csv")) >= 1 and bool(utsim_runs(victim))))
        assert client.poll() is None, text(tmp_path / "client.log")
        its_processes = victim.children(recursive=True)
        victim.kill()
        wait_for("the killed worker's run and its services to end", lambda: ended(its_processes),
                 timeout_s=STOPPED_WITHIN_S)
        assert client.wait(150) == 0, text(tmp_path / "client.log")
    finally:
        stop(client)
    assert workers[1].poll() is None
    table = rows(out / "results.csv")
    assert [r["case_id"] for r in table] == [c.id for c in plan(read_study(study)).cases]  # each once, in plan order

    local = tmp_path / "local"
    done = utsim(["--log-level", "WARNING", "study", "run", str(study), "--out", str(local), "--jobs", "2"],
                 timeout_s=180)
    assert done.returncode == 0, done.stderr
    assert comparable(table) == comparable(rows(local / "results.csv"))
    assert "recording" not in table[0]  # fetched: every recording is in DIR/cases
    for row in table:
        here, there = out / "cases" / row["case_id"], local / "cases" / row["case_id"]
        files = sorted(p.relative_to(here).as_posix() for p in here.rglob("*") if p.is_file())
        assert files == sorted(p.relative_to(there).as_posix() for p in there.rglob("*") if p.is_file())
        assert {"run.mcap", "summary.json", "scenario.xml", "case.json", "run.log"} <= set(files), files
        assert (here / "scenario.xml").read_bytes() == (there / "scenario.xml").read_bytes()
        assert (here / "case.json").read_bytes() == (there / "case.json").read_bytes()
    left = list((tmp_path / "on-workers" / "on-a-cluster").iterdir())  # each fetched folder is removed, but ...
    assert len(left) == 1 and left[0].name.startswith(".")  # ... the killed worker's attempt: it died first
    assert "SIGTERM: stopping every process" in text(left[0] / "run.log")  # its run was told to stop, not orphaned


def test_kept_recordings_stay_on_their_worker_and_the_row_says_where(
        no_orphans: list[str], hosts: tuple[Host, ...], workers: list[subprocess.Popen[bytes]],
        tmp_path: Path) -> None:
    no_orphans.append(str(tmp_path))
    study = write(tmp_path, STUDY.format(seeds="[1, 2]", speeds="[5]"))
    out, kept = tmp_path / "out", tmp_path / "on-workers"
    command = in_host(hosts[0], ["study", "run", str(study), "--out", str(out), "--scheduler", SCHEDULER,
                                 "--recordings", "keep", "--worker-dir", str(kept)])
    code, shown = on_a_terminal(command)
    assert code == 0, shown
    progress = [part for part in shown.split("\r") if part.startswith("utsim study: ")]
    assert progress[0].startswith("utsim study: 0/2 cases done (0 failed)"), shown
    assert any(re.search(rf"1 running \({SUBNET}\.[23] 1\)|2 running \({SUBNET}\.2 1, {SUBNET}\.3 1\)", part)
               for part in progress), shown  # the cases in progress, by worker
    assert "2/2 cases done (0 failed), 0 running" in progress[-1] and " left" in progress[-1], shown
    table = rows(out / "results.csv")
    assert len(table) == 2 and list(table[0])[-3:] == ["exit_code", "error", "recording"]
    for row in table:
        host, _, path = row["recording"].partition(":")
        assert host == socket.gethostname()  # the namespaces share the machine's name
        assert Path(path) == kept / "on-a-cluster" / row["case_id"] / "run.mcap" and Path(path).is_file()
        assert not (out / "cases" / row["case_id"]).exists()
    again = subprocess.run(command, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert again.returncode == 0 and "(0 run now, 2 finished before, 0 failed)" in again.stderr, again.stderr


def test_a_case_that_fails_on_a_worker_is_a_row_saying_why(no_orphans: list[str], hosts: tuple[Host, ...],
                                                           workers: list[subprocess.Popen[bytes]],
                                                           tmp_path: Path) -> None:
    no_orphans.append(str(tmp_path))
    write(tmp_path, "raise RuntimeError('this plug-in is broken on purpose')\n", "broken.py")
    write(tmp_path, BASIC.read_text().replace("<seed>1</seed>", '<seed>1</seed>\n<avoidance file="broken.py" '
                                                                'class="Broken"/>'), "broken.xml")
    study = write(tmp_path, '[scenario]\nfile = "broken.xml"\n\n[factors]\nseed = [1]\n\n[run]\nuntil_s = 2\n')
    out = tmp_path / "out"
    done = subprocess.run(in_host(hosts[0], ["study", "run", str(study), "--out", str(out), "--scheduler", SCHEDULER,
                                             "--worker-dir", str(tmp_path / "on-workers")]),
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 1 and "(1 run now, 0 finished before, 1 failed)" in done.stderr, done.stderr
    [row] = rows(out / "results.csv")
    assert row["exit_code"] == "2" and "broken on purpose" in row["error"], row
    assert "broken on purpose" in text(out / "cases" / row["case_id"] / "run.log")  # fetched, failed or not


LONG = """\
[study]
name = "long"

[scenario]
generator = "random"
uavs = 3
area_m = 10000

[factors]
seed = [1, 2, 3]

[run]
until_s = 1000
"""
"""Three UAVs flying kilometres for 1000 s of sim time: about a minute of wall time per case, left to itself."""
CANCELLED_WITHIN_S = 20.0


def test_ctrl_c_cancels_the_cases_on_the_workers_which_stop_their_runs(
        no_orphans: list[str], hosts: tuple[Host, ...], workers: list[subprocess.Popen[bytes]],
        tmp_path: Path) -> None:
    no_orphans.append(str(tmp_path))
    out, on_disk = tmp_path / "out", tmp_path / "on-workers"
    client = start_argv(in_host(hosts[0], ["study", "run", str(write(tmp_path, LONG)), "--out", str(out),
                                           "--scheduler", SCHEDULER, "--worker-dir", str(on_disk)]),
                        tmp_path / "client.log")
    on_workers = [psutil.Process(w.pid) for w in workers]
    try:
        wait_for("both workers running a case", lambda: client.poll() is not None or all(
            utsim_runs(w) for w in on_workers))
        assert client.poll() is None, text(tmp_path / "client.log")
        runs = [run for w in on_workers for run in w.children(recursive=True)]
        os.killpg(client.pid, signal.SIGINT)  # as Ctrl-C at a terminal
        assert client.wait(30) == 130, text(tmp_path / "client.log")
    finally:
        stop(client)
    cancelled = time.monotonic()
    wait_for("the cancelled cases' runs to end", lambda: ended(runs), timeout_s=CANCELLED_WITHIN_S)
    wait_for("the workers to clear the stopped cases' folders",
             lambda: not list((on_disk / "long").iterdir()), timeout_s=CANCELLED_WITHIN_S)
    assert time.monotonic() - cancelled < CANCELLED_WITHIN_S  # well before a case would end by itself
    assert all(w.poll() is None for w in workers)  # the workers go on, idle
    assert rows(out / "results.csv") == []  # no row of a case stopped


def test_a_worker_of_another_code_version_is_refused(no_orphans: list[str], hosts: tuple[Host, ...],
                                                     tmp_path: Path) -> None:
    no_orphans.append(str(tmp_path))
    other = tmp_path / "other"
    shutil.copytree(ROOT / "cli", other / "cli", ignore=shutil.ignore_patterns("__pycache__"))
    with open(other / "cli" / "__init__.py", "a") as stream:
        stream.write("# edited: another code version\n")
    # from a folder without UTSim's checkout, with the edited copy first: the worker's `cli` is the copy
    procs = start_workers(hosts[:2], tmp_path, ["env", "-C", str(other), f"PYTHONPATH={other}"])
    try:
        done = subprocess.run(in_host(hosts[0], ["study", "run", str(write(tmp_path, SIX)), "--out",
                                                 str(tmp_path / "out"), "--scheduler", SCHEDULER]),
                              capture_output=True, text=True, timeout=60, cwd=ROOT)
    finally:
        for proc in procs:
            stop(proc)
    assert done.returncode == 2, done.stderr
    message = done.stderr.strip()
    assert "\n" not in message and message.startswith(f"utsim study: worker tcp://{hosts[1].address}:"), message
    assert "runs another code version" in message, message
    assert not (tmp_path / "out").exists()


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def test_a_scheduler_that_cannot_be_reached_is_one_line_within_ten_seconds(tmp_path: Path) -> None:
    address = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    started = time.monotonic()
    done = utsim(["study", "run", str(write(tmp_path, SIX)), "--out", str(tmp_path / "out"), "--scheduler", address],
                 timeout_s=30)
    assert time.monotonic() - started < 10.0
    assert done.returncode == 2, done.stderr
    message = done.stderr.strip()
    assert "\n" not in message and message.startswith(f"utsim study: cannot reach the Dask scheduler {address}: "), \
        message
    assert not (tmp_path / "out").exists()


def test_without_dask_the_scheduler_option_names_the_extra_to_install(tmp_path: Path) -> None:
    missing = tmp_path / "no-dask" / "distributed"
    missing.mkdir(parents=True)
    (missing / "__init__.py").write_text("raise ImportError('No module named distributed')\n")
    done = utsim(["study", "run", str(write(tmp_path, SIX)), "--out", str(tmp_path / "out"), "--scheduler",
                  "tcp://127.0.0.1:1"], timeout_s=60, env={**os.environ, "PYTHONPATH": str(missing.parent)})
    assert done.returncode == 2, done.stderr
    message = done.stderr.strip()
    assert "\n" not in message and "--scheduler" in message and "pip install 'utsim[cluster]'" in message, message
