"""The local runner: the cases of a plan still to run, each by its own `utsim run` on this machine, `jobs` at once.

Each case runs in ``DIR/cases/<id>/`` (cli.studies.case_run: its scenario.xml, its case.json,
`utsim run --force` into the folder, the run's output in run.log); which cases run, the
tables, the progress line and interrupts are cli.studies.running's, as for a Dask cluster.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait

from cli.studies.case_run import case_run, run_in
from cli.studies.cases import Case, Plan
from cli.studies.folder import StudyFolder
from cli.studies.processes import Runs
from cli.studies.running import Outcome, Row, results_columns, run_cases

__all__ = ["LocalRunner", "Outcome", "default_jobs", "results_columns", "run_plan"]


def default_jobs() -> int:
    """Half the cores, at least 1: each run is four processes (world, medium, agents, recorder)."""
    return max(1, (os.cpu_count() or 2) // 2)


class LocalRunner:
    """`jobs` cases at once, each in a thread of this process that starts its `utsim run` and waits for it."""

    def __init__(self, jobs: int | None, log_level: str) -> None:
        self.jobs = max(1, jobs or default_jobs())
        self.log_level = log_level
        self.runs = Runs()
        self.pool = ThreadPoolExecutor(max_workers=self.jobs)
        self._pending: set[Future[Row | None]] = set()

    def describe(self) -> str:
        return f"{self.jobs} at once"

    def start(self, plan: Plan, folder: StudyFolder, cases: Sequence[Case], run_id_stem: str) -> None:
        for case in cases:
            run = case_run(plan, case, f"{run_id_stem}-{case.id}", self.log_level)
            self._pending.add(self.pool.submit(run_in, folder.case(case.id), run, self.runs))

    def finished(self, timeout_s: float) -> list[Row]:
        done, self._pending = wait(self._pending, timeout=timeout_s, return_when=FIRST_COMPLETED)
        return [row for future in done if (row := future.result()) is not None]

    @property
    def pending(self) -> int:
        return len(self._pending)

    def running(self) -> str:
        return f"{self.runs.running} running"

    def stop(self) -> None:
        """SIGTERM to every run in progress (each keeps its recording), then wait for them to end."""
        self.runs.stop_all()
        self.pool.shutdown(wait=True, cancel_futures=True)

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


def run_plan(plan: Plan, out_dir: str | os.PathLike[str], *, jobs: int | None = None, force: bool = False,
             log_level: str = "WARNING", label: str = "utsim study", noun: str = "cases",
             on_rows: Callable[[list[Row]], None] | None = None) -> Outcome:
    """Run the cases of `plan` not finished yet in `out_dir`, `jobs` at once on this machine (UtsimError: it
    holds another study, without `force`). `label`, `noun` and `on_rows` are cli.studies.running.run_cases'."""
    return run_cases(plan, out_dir, LocalRunner(jobs, log_level), force=force, label=label, noun=noun,
                     on_rows=on_rows)
