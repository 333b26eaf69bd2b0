"""The local runner: the cases of a plan still to run, each by its own `utsim run` on this machine, `jobs` at once.

A case still to run is one without a row in results.csv, whose row says it failed, or whose
folder lacks its recording or summary; the others' rows are kept as they are. Each case runs
in ``DIR/cases/<id>/`` (its scenario.xml, its case.json, `utsim run --force` into the folder,
the run's output in run.log); results.csv and summary.csv are rewritten, atomically, as each
case finishes. SIGINT or SIGTERM stops the runs in progress (their rows are not written),
keeps every finished row and raises KeyboardInterrupt.
"""

from __future__ import annotations

import logging
import os
import re
import secrets
import signal
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cli.studies import processes
from cli.studies.aggregate import summarise, summary_columns
from cli.studies.cases import Case, Plan
from cli.studies.folder import StudyFolder, csv_text, write_atomically
from cli.studies.metrics import case_metrics, failed, metric_columns
from cli.studies.processes import Runs
from cli.studies.study_file import to_toml
from readers.progress import ProgressLine, duration
from utsim.scenario import dumps
from utsim.signals import handled

log = logging.getLogger(__name__)

Row = Mapping[str, Any]


@dataclass(frozen=True)
class Outcome:
    rows: list[Row]
    """results.csv's rows, in plan order."""
    ran: int
    """Cases run this time."""
    kept: int
    """Cases that had finished before and were not run again."""
    failed: int
    """Rows of cases that did not finish cleanly."""


def default_jobs() -> int:
    """Half the cores, at least 1: each run is four processes (world, medium, agents, recorder)."""
    return max(1, (os.cpu_count() or 2) // 2)


def results_columns(plan: Plan, rows: Sequence[Row]) -> list[str]:
    factors = list(plan.study.factor_names)
    return ["case_id", *factors, *metric_columns(plan.study.metrics, rows, factors), "exit_code", "error"]


def _finished(row: Row | None, case_dir: Path) -> bool:
    return (row is not None and not failed(row) and (case_dir / "run.mcap").is_file()
            and (case_dir / "summary.json").is_file())


def _run_id_stem(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]", "-", name)[:24] or "study"


class _Running:
    """One run of a plan into its folder: the rows so far, the tables written from them."""

    def __init__(self, plan: Plan, folder: StudyFolder, log_level: str,
                 on_rows: Callable[[list[Row]], None] | None) -> None:
        self.plan = plan
        self.folder = folder
        self.log_level = log_level
        self.on_rows = on_rows
        self.runs = Runs()
        self.run_id_stem = f"{_run_id_stem(plan.study.name)}-{secrets.token_hex(3)}"
        held = folder.rows()
        self.rows: dict[str, Row] = {c.id: held[c.id] for c in plan.cases if c.id in held}
        self.to_run = [c for c in plan.cases if not _finished(held.get(c.id), folder.case(c.id))]

    def ordered(self) -> list[Row]:
        return [self.rows[c.id] for c in self.plan.cases if c.id in self.rows]

    def write_tables(self) -> None:
        rows = self.ordered()
        columns = results_columns(self.plan, rows)
        write_atomically(self.folder.results, csv_text(columns, rows))
        metrics = [c for c in columns[1 + len(self.plan.study.factors):] if c not in ("exit_code", "error")]
        factors = self.plan.study.factor_names
        write_atomically(self.folder.summary, csv_text(summary_columns(factors), summarise(rows, factors, metrics)))
        if self.on_rows is not None:
            self.on_rows(rows)

    def run_case(self, case: Case) -> Row | None:
        """The case's row; None when the study was stopped before or during its run."""
        if self.runs.stopping.is_set():
            return None
        case_dir = self.folder.case(case.id)
        case_dir.mkdir(parents=True, exist_ok=True)
        scenario = self.plan.scenario(case)
        (case_dir / "scenario.xml").write_bytes(dumps(scenario))
        self.folder.write_json(case_dir / "case.json", {"case_id": case.id, "factors": dict(case.values),
                                                        "parameters": case.parameters})
        command = [sys.executable, "-m", "utsim", "--log-level", self.log_level, "run", str(case_dir / "scenario.xml"),
                   "--out", str(case_dir), "--force",  # the case's own folder: an earlier attempt is replaced
                   "--run-id", f"{self.run_id_stem}-{case.id}", *self.plan.run_options(case)]
        started = time.monotonic()
        problem = ""
        try:
            code = processes.run(command, case_dir / "run.log", self.runs)
        except processes.TookTooLong as exc:
            code, problem = exc.exit_code, str(exc)
        if code is None:
            return None
        row = {"case_id": case.id, **dict(case.values),
               **case_metrics(case_dir, scenario, code, time.monotonic() - started)}
        if problem:
            row["error"] = problem
        return row


def run_plan(plan: Plan, out_dir: str | os.PathLike[str], *, jobs: int | None = None, force: bool = False,
             log_level: str = "WARNING", label: str = "utsim study", noun: str = "cases",
             on_rows: Callable[[list[Row]], None] | None = None) -> Outcome:
    """Run the cases of `plan` not finished yet in `out_dir` (UtsimError: it holds another study, without `force`).

    `label` and `noun` make the progress line ("utsim study: 3/12 cases done ..."); `on_rows` is given
    results.csv's rows each time they are written.
    """
    folder = StudyFolder(Path(out_dir))
    study = plan.study
    folder.take(plan.identity, study.name, force)
    write_atomically(folder.path / "study.toml", study.text if study.text is not None else to_toml(study))
    folder.write_json(folder.identity_file, {
        "name": study.name, "identity": plan.identity, "cases": [c.id for c in plan.cases],
        "metrics": list(study.metrics) if study.metrics is not None else "all", "code": dict(plan.code),
        "scenario": study.scenario.identity(), "factors": {lv.name: list(lv.values) for lv in study.factors},
        "until_s": study.until_s})
    state = _Running(plan, folder, log_level, on_rows)
    state.write_tables()
    total, to_run = len(plan.cases), state.to_run
    kept = total - len(to_run)
    jobs = max(1, jobs or default_jobs())
    log.info("%s: %d %s, %d finished before, %d to run, %d at once, into %s", label, total, noun, kept, len(to_run),
             jobs, folder.path)
    line = ProgressLine(f"{label}: ")
    ran = failures = 0
    started = time.monotonic()

    def progress() -> str:
        text = f"{kept + ran}/{total} {noun} done ({failures} failed), {state.runs.running} running"
        if ran:
            elapsed = time.monotonic() - started
            text += f", {duration(elapsed)} so far, about {duration(elapsed / ran * (len(to_run) - ran))} left"
        return text

    pool = ThreadPoolExecutor(max_workers=jobs)
    line.show(progress(), force=True)
    with handled(processes.on_signal):
        try:
            pending: set[Future[Row | None]] = {pool.submit(state.run_case, case) for case in to_run}
            while pending:
                done, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
                for future in done:
                    row = future.result()
                    if row is None:
                        continue
                    state.rows[str(row["case_id"])] = row
                    ran += 1
                    failures += failed(row)
                    state.write_tables()
                    log.info("%s: case %s done%s in %.1f s", label, row["case_id"],
                             f" (exit {row['exit_code']}: {row['error']})" if failed(row) else "", row["wall_s"])
                line.show(progress(), force=bool(done))
        except processes.Interrupted as stop:
            with handled(signal.SIG_IGN):  # already stopping: a second signal changes nothing
                log.warning("%s: %s: stopping the runs in progress; %d finished %s are in %s", label, stop,
                            kept + ran, noun, folder.results)
                state.runs.stop_all()
                pool.shutdown(wait=True, cancel_futures=True)
            raise KeyboardInterrupt from None
        except BaseException:
            state.runs.stop_all()  # a fault of the study itself: no run goes on without it
            raise
        finally:
            line.end()
            pool.shutdown(wait=True, cancel_futures=True)
    rows = state.ordered()
    return Outcome(rows, ran, kept, sum(failed(r) for r in rows))
