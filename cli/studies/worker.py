"""What a Dask worker runs for a study: one case, whole, on the worker's machine, and its row back.

`run_case` is the task (an importable function: a worker imports it from its own UTSim).
It refuses a case of another code version than its own, since the case id names the code
that makes the row. Otherwise the case runs in a folder of this attempt's own,
``<worker dir>/<study>/.<case id>-<6 hex>`` (a case rescheduled after its worker died may
run again at once on another worker that shares the same disk), by `cli.studies.case_run`,
as on the client's machine; `utsim run` starts every service of the case on this machine's
loopback. Then, for ``fetch``, the folder's files come back with the row and the folder is
removed; for ``keep``, the folder becomes ``<worker dir>/<study>/<case id>`` (an earlier one
replaced) and the row's ``recording`` column says ``HOST:PATH`` of its run.mcap.

Dask cannot stop a task's thread, so the task watches its own state while its run goes on:
cancelled (the client cancelled it on Ctrl-C, or the client is gone) or the worker closing,
it stops the run, SIGTERM to its process group then SIGKILL after processes.STOP_GRACE_S.
A worker killed outright takes its run with it (processes.Runs: the parent-death signal).
"""

from __future__ import annotations

import re
import secrets
import shutil
import socket
import threading
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cli.studies import cases
from cli.studies.case_run import CaseRun, Row, run_in
from cli.studies.processes import STOP_GRACE_S, Runs
from cli.studies.running import RECORDING

FETCH, KEEP = "fetch", "keep"
RECORDINGS = (FETCH, KEEP)
DEFAULT_WORKER_DIR = "~/utsim-studies"
"""Where a worker runs its cases unless told: under its user's home (`~` is the worker's, not the client's)."""
WATCH_S = 0.5
"""How often a running task looks whether it was cancelled: a Ctrl-C stops the runs within this much."""


@dataclass(frozen=True)
class CaseTask:
    """The task's argument: small and picklable, the same whichever worker takes it."""

    run: CaseRun
    study: str
    """The study's name: the folder of its cases under the worker dir."""
    recordings: str
    """FETCH or KEEP."""
    worker_dir: str
    """As the user gave it (`~` expands on the worker)."""
    code: Mapping[str, str]
    """The code version of the plan (cli.studies.cases.code_version on the client)."""


@dataclass(frozen=True)
class CaseResult:
    row: Row | None
    """None: not run (another code version) or stopped (cancelled)."""
    host: str
    code: Mapping[str, str]
    """The worker's own code version."""
    files: Mapping[str, bytes] = field(default_factory=dict)
    """FETCH: every file of the case's folder, by its path in the folder ('run.mcap', 'logs/world.log', ...)."""


def study_dir(worker_dir: str, study: str) -> Path:
    """`<worker dir>/<study>` on this machine (the name made safe as one folder name)."""
    return Path(worker_dir).expanduser().resolve() / (re.sub(r"[^A-Za-z0-9_.-]", "-", study).lstrip(".") or "study")


def folder_files(folder: Path) -> dict[str, bytes]:
    return {path.relative_to(folder).as_posix(): path.read_bytes() for path in sorted(folder.rglob("*"))
            if path.is_file()}


def _cancelled() -> Callable[[], bool]:
    """Whether the task running in this thread was cancelled or its worker is closing (never, outside a worker)."""
    from distributed import get_worker
    from distributed.core import Status

    try:
        worker = get_worker()
        key = worker.get_current_task()
    except (ValueError, KeyError):
        return lambda: False

    def cancelled() -> bool:
        # read from another thread than the worker's event loop: one dict look-up and one attribute, each atomic
        task = worker.state.tasks.get(key)
        return worker.status in (Status.closing, Status.closed, Status.failed) or task is None or \
            task.state == "cancelled"

    return cancelled


def _watch(runs: Runs, cancelled: Callable[[], bool], done: threading.Event) -> None:
    while not done.wait(WATCH_S):
        if cancelled():
            runs.stop_all()
            if not done.wait(STOP_GRACE_S):
                runs.kill_all()
            return


@contextmanager
def _stopped_when_cancelled(runs: Runs) -> Iterator[None]:
    done = threading.Event()
    watcher = threading.Thread(target=_watch, args=(runs, _cancelled(), done), name="utsim-case-watch", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        done.set()
        watcher.join()


def run_case(task: CaseTask) -> CaseResult:
    """The Dask task: run the case on this machine (see the module's docstring)."""
    host = socket.gethostname()
    code = dict(cases.code_version())
    if code != dict(task.code):
        return CaseResult(None, host, code)
    place = study_dir(task.worker_dir, task.study)
    attempt = place / f".{task.run.case_id}-{secrets.token_hex(3)}"
    runs = Runs()
    # the run is started from this thread, the worker's executor thread, which waits for it: its parent-death
    # signal (PR_SET_PDEATHSIG follows the forking thread) comes when the worker process dies
    with _stopped_when_cancelled(runs):
        row = run_in(attempt, task.run, runs)
    if row is None:
        shutil.rmtree(attempt, ignore_errors=True)
        return CaseResult(None, host, code)
    if task.recordings == FETCH:
        files = folder_files(attempt)
        shutil.rmtree(attempt, ignore_errors=True)
        return CaseResult(row, host, code, files)
    kept = place / task.run.case_id
    shutil.rmtree(kept, ignore_errors=True)
    attempt.rename(kept)
    recording = kept / "run.mcap"
    out: dict[str, Any] = {**row, RECORDING: f"{host}:{recording}" if recording.is_file() else ""}
    return CaseResult(out, host, code)
