"""The Dask runner: the cases of a plan still to run, each a task of an existing Dask distributed cluster.

The client (this process) connects to the cluster's scheduler, checks that every worker
runs the plan's code version (the case ids name it), and submits one task per case
(cli.studies.worker.run_case: the case's `utsim run`, whole, on one worker). Dask decides
where each runs; a worker that dies with a case is the scheduler's to handle: it runs the
task again on another worker (up to its ``distributed.scheduler.allowed-failures``, 3 by
default, after which the case is a failed row naming it). Each row comes back as its case
ends, with the case folder's files for ``--recordings fetch`` (written into
``DIR/cases/<id>/`` as a local run leaves them) or, for ``keep``, the ``recording`` column
naming where the worker kept them. Which cases run, the tables, the progress line and
interrupts are cli.studies.running's, as for the local runner; an interrupt cancels the
tasks, which stop their runs (cli.studies.worker).
"""

from __future__ import annotations

import logging
import os
import shutil
from collections.abc import Mapping, Sequence
from concurrent.futures import CancelledError
from pathlib import Path, PurePosixPath
from typing import Any

from cli.studies.case_run import case_run
from cli.studies.cases import Case, Plan, code_version
from cli.studies.folder import StudyFolder
from cli.studies.metrics import ERROR_CHARS
from cli.studies.running import Outcome, Row, run_cases
from cli.studies.worker import DEFAULT_WORKER_DIR, FETCH, RECORDINGS, CaseResult, CaseTask, run_case
from utsim.errors import UtsimError

log = logging.getLogger(__name__)

CONNECT_TIMEOUT_S = 5.0
"""How long the client tries to reach the scheduler before it gives up (a study then exits with code 2)."""
CLOSE_TIMEOUT_S = 10.0
KEY_PREFIX = "utsim-case"
"""Dask keys are `utsim-case-<run id>`: one prefix groups a study's tasks in Dask's dashboard."""


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _code(code: Mapping[str, str]) -> str:
    return f"utsim {code.get('utsim', '?')}, sources {code.get('sources_sha256', '?')}"


def connect(address: str) -> Any:
    """A distributed.Client of the scheduler at `address` (UtsimError naming it when it cannot be reached within
    CONNECT_TIMEOUT_S)."""
    import distributed

    try:
        return distributed.Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)  # type: ignore[no-untyped-call]
    except (OSError, ValueError, TypeError) as exc:  # refused, timed out, or not an address
        raise UtsimError(f"cannot reach the Dask scheduler {address}: {_one_line(exc) or type(exc).__name__}") \
            from None


def _another_code(worker: str, theirs: Mapping[str, str] | BaseException, ours: Mapping[str, str]) -> str | None:
    """Why `worker` cannot run the plan's cases (None: it can): it runs another code version, or no UTSim."""
    if isinstance(theirs, BaseException):
        return f"worker {worker} cannot run UTSim's cases ({type(theirs).__name__}: {_one_line(theirs)})"
    if dict(theirs) != dict(ours):
        return (f"worker {worker} runs another code version ({_code(theirs)}; this study's is {_code(ours)}): "
                "a case's id names its code, so every worker needs the same UTSim as the client")
    return None


def _host(worker: str) -> str:
    """`tcp://10.0.0.2:40123` -> `10.0.0.2`."""
    return worker.split("://", 1)[-1].rsplit(":", 1)[0]


def _safe_path(name: str) -> PurePosixPath:
    path = PurePosixPath(name)
    if path.is_absolute() or ".." in path.parts or not path.parts:
        raise UtsimError(f"a worker sent a case file named {name!r}: not a path inside the case's folder")
    return path


def write_case_folder(folder: StudyFolder, case_id: str, files: Mapping[str, bytes]) -> None:
    """The fetched files as `DIR/cases/<id>/`, replacing what was there: written beside it, then renamed."""
    final = folder.case(case_id)
    staging = folder.cases / f".{case_id}.part"
    shutil.rmtree(staging, ignore_errors=True)
    for name, data in files.items():
        path = staging / _safe_path(name)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    staging.mkdir(parents=True, exist_ok=True)
    if final.is_dir() and not final.is_symlink():
        shutil.rmtree(final)
    elif final.exists() or final.is_symlink():
        final.unlink()
    os.replace(staging, final)


class ClusterRunner:
    """One task per case on the cluster `client` is connected to."""

    def __init__(self, client: Any, address: str, recordings: str, worker_dir: str, log_level: str) -> None:
        self.client = client
        self.address = address
        self.recordings = recordings
        self.worker_dir = worker_dir
        self.log_level = log_level
        self.folder: StudyFolder | None = None
        self.code: Mapping[str, str] = {}
        self._cases: dict[str, Case] = {}
        """By Dask key."""
        self._futures: dict[str, Any] = {}
        """The tasks not given back yet, by Dask key."""

    def check_workers(self, code: Mapping[str, str]) -> None:
        """UtsimError naming the first worker that runs another code version than `code` (or cannot run UTSim)."""
        answers = self.client.run(code_version, on_error="return")
        for worker, theirs in sorted(answers.items()):
            problem = _another_code(worker, theirs, code)
            if problem:
                raise UtsimError(problem)
        if not answers:
            log.warning("no Dask worker is connected to %s yet: the cases wait for one", self.address)

    def describe(self) -> str:
        threads = self.client.nthreads()
        return (f"on the Dask cluster at {self.address} (workers now: {len(threads)}, {sum(threads.values())} "
                f"threads), recordings {'fetched' if self.recordings == FETCH else 'kept on the workers'}")

    def start(self, plan: Plan, folder: StudyFolder, cases: Sequence[Case], run_id_stem: str) -> None:
        self.folder, self.code = folder, dict(plan.code)
        for case in cases:
            run_id = f"{run_id_stem}-{case.id}"
            task = CaseTask(case_run(plan, case, run_id, self.log_level), plan.study.name, self.recordings,
                            self.worker_dir, self.code)
            key = f"{KEY_PREFIX}-{run_id}"
            # pure=False and a key of this run of the study: a case is run again whenever a study is
            self._cases[key] = case
            self._futures[key] = self.client.submit(run_case, task, key=key, pure=False)

    def finished(self, timeout_s: float) -> list[Row]:
        import distributed

        try:
            with self.client.as_current():  # distributed.wait asks for the current client: this one, not a global
                distributed.wait(list(self._futures.values()), timeout=timeout_s,  # type: ignore[no-untyped-call]
                                 return_when="FIRST_COMPLETED")
        except (TimeoutError, CancelledError):  # none finished; or some cancelled, as seen below
            pass
        if any(future.status == "cancelled" for future in self._futures.values()):  # not by this client: it
            # cancels only on its way out
            raise UtsimError(f"lost the Dask scheduler {self.address} (or it dropped this study's cases): "
                             f"{len(self._futures)} cases not finished; run the study again to finish them")
        rows = []
        for key, future in list(self._futures.items()):
            if not future.done():
                continue
            del self._futures[key]
            row = self._row(self._cases[key], future)
            future.release()
            if row is not None:
                rows.append(row)
        return rows

    def _row(self, case: Case, future: Any) -> Row | None:
        if future.status == "error":  # the task raised, or every worker that took it died (KilledWorker)
            exc = future.exception()
            return self._not_run(case, f"on the Dask cluster: {type(exc).__name__}: {_one_line(exc)}")
        result: CaseResult = future.result()
        problem = _another_code(result.host, result.code, self.code)
        if problem:
            return self._not_run(case, problem)
        if result.row is None:
            return None
        if result.files and self.folder is not None:
            write_case_folder(self.folder, case.id, result.files)
        return result.row

    @staticmethod
    def _not_run(case: Case, why: str) -> Row:
        return {"case_id": case.id, **dict(case.values), "exit_code": None, "error": why[:ERROR_CHARS]}

    @property
    def pending(self) -> int:
        return len(self._futures)

    def running(self) -> str:
        """The cases the workers hold (each at most as many as it has threads), by host."""
        try:
            processing, threads = self.client.processing(), self.client.nthreads()
        except (OSError, TimeoutError):  # the scheduler did not answer: the progress line says less
            return "? running"
        by_host: dict[str, int] = {}
        for worker, keys in processing.items():
            ours = min(sum(key in self._futures for key in keys), threads.get(worker, 1))
            if ours:
                by_host[_host(worker)] = by_host.get(_host(worker), 0) + ours
        total = sum(by_host.values())
        return f"{total} running" + (f" ({', '.join(f'{h} {n}' for h, n in sorted(by_host.items()))})" if total else "")

    def stop(self) -> None:
        """Cancel every task not given back: each stops its run (SIGTERM, then SIGKILL after a grace period)."""
        futures, self._futures = list(self._futures.values()), {}
        try:
            self.client.cancel(futures, force=True)
        except (OSError, TimeoutError, CancelledError) as exc:  # a scheduler lost cancels them itself
            log.debug("cancelling the study's tasks: %s", exc)

    def close(self) -> None:
        self.client.close(timeout=CLOSE_TIMEOUT_S)


def run_plan_on_cluster(plan: Plan, out_dir: str | os.PathLike[str], scheduler: str, *, recordings: str = FETCH,
                        worker_dir: str = DEFAULT_WORKER_DIR, force: bool = False,
                        log_level: str = "WARNING") -> Outcome:
    """Run the cases of `plan` not finished yet in `out_dir` on the Dask cluster at `scheduler` (UtsimError: the
    scheduler cannot be reached, a worker runs another code version, `out_dir` holds another study)."""
    if recordings not in RECORDINGS:
        raise UtsimError(f"--recordings {recordings}: give one of {', '.join(RECORDINGS)}")
    client = connect(scheduler)
    runner = ClusterRunner(client, scheduler, recordings, worker_dir, log_level)
    try:
        runner.check_workers(plan.code)
    except BaseException:
        runner.close()
        raise
    return run_cases(plan, Path(out_dir), runner, force=force)
