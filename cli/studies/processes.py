"""The `utsim run` processes a study (or a sweep) has in progress, so that an interrupt stops every one of them.

Each run is started in a process group of its own, so Ctrl-C at a terminal reaches only
the study; the study then stops every run in progress with SIGTERM to its group (`utsim
run` stops its services and keeps its recording) and starts no other. A run also gets
SIGTERM when the process that started it dies, even by SIGKILL (cli.run.dies_with): a
study, or a Dask worker, killed leaves no run behind.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
from pathlib import Path

from cli.run import dies_with
from utsim.errors import RunError

RUN_TIMEOUT_S = 6 * 3600.0
STOP_GRACE_S = 30.0
"""How long a run stopped for taking too long has to end before it is killed."""


class Runs:
    """The `utsim run` processes in progress (each has its own process group)."""

    def __init__(self) -> None:
        self.stopping = threading.Event()
        self._lock = threading.Lock()
        self._live: set[subprocess.Popen[bytes]] = set()

    def start(self, command: list[str], log_path: Path) -> subprocess.Popen[bytes] | None:
        """`command` started with its output in `log_path`; None once stopping (no run starts then)."""
        with self._lock, open(log_path, "wb") as stream:
            if self.stopping.is_set():
                return None
            # PR_SET_PDEATHSIG follows the thread that forks, not the process: the run gets SIGTERM when this
            # thread ends. This thread then waits for the run (processes.run): a local runner's pool thread or a
            # Dask worker's executor thread, both long-lived, so the signal comes only when the process dies.
            proc = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=stream, stderr=subprocess.STDOUT,
                                    start_new_session=True, preexec_fn=dies_with(os.getpid()))
            self._live.add(proc)
            return proc

    def done(self, proc: subprocess.Popen[bytes]) -> None:
        with self._lock:
            self._live.discard(proc)

    @property
    def running(self) -> int:
        with self._lock:
            return len(self._live)

    def stop_all(self) -> None:
        """No new run starts; every run in progress gets SIGTERM (`utsim run` stops its services and
        keeps its recording)."""
        with self._lock:
            self.stopping.set()
            for proc in self._live:
                signal_group(proc, signal.SIGTERM)

    def kill_all(self) -> None:
        """SIGKILL to every run still in progress (one that outlived its SIGTERM's grace period)."""
        with self._lock:
            for proc in self._live:
                signal_group(proc, signal.SIGKILL)


def signal_group(proc: subprocess.Popen[bytes], signum: int) -> None:
    try:
        os.killpg(proc.pid, signum)
    except ProcessLookupError:
        pass


class TookTooLong(RunError):
    """A run went on past RUN_TIMEOUT_S and was stopped (`exit_code`: what it exited with then)."""

    def __init__(self, what: str, exit_code: int) -> None:
        super().__init__(what)
        self.exit_code = exit_code


def run(command: list[str], log_path: Path, runs: Runs, timeout_s: float = RUN_TIMEOUT_S) -> int | None:
    """Run `command` to its end: its exit code; None when the study was stopped before or during it.

    A run still going after `timeout_s` gets SIGTERM, then SIGKILL, and raises TookTooLong.
    """
    proc = runs.start(command, log_path)
    if proc is None:
        return None
    try:
        code = proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        signal_group(proc, signal.SIGTERM)
        try:
            proc.wait(STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            signal_group(proc, signal.SIGKILL)
            proc.wait()
        raise TookTooLong(f"took more than {timeout_s:.0f} s; stopped", proc.returncode) from None
    finally:
        runs.done(proc)
    return None if runs.stopping.is_set() else code
