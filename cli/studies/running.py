"""A plan run into its folder, wherever its cases run: the cases still to run, the tables, progress and interrupts.

A case still to run is one without a row in results.csv, whose row says it failed, or whose
recording is not known: its folder ``DIR/cases/<id>/`` lacks its run.mcap or summary.json
and its row's ``recording`` column (a recording kept on a Dask worker, ``HOST:PATH``) is
empty. The others' rows are kept as they are. A `CaseRunner` runs the cases, on this
machine (cli.studies.local) or on a Dask cluster (cli.studies.cluster), and gives back
each one's row as it finishes; results.csv and summary.csv are rewritten, atomically,
after every row. SIGINT or SIGTERM stops the runs in progress (their rows are not
written), keeps every finished row and raises KeyboardInterrupt.
"""

from __future__ import annotations

import logging
import os
import re
import secrets
import signal
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from cli.studies.aggregate import summarise, summary_columns
from cli.studies.cases import Case, Plan
from cli.studies.folder import StudyFolder, csv_text, write_atomically
from cli.studies.metrics import failed, metric_columns
from cli.studies.study_file import to_toml
from readers.progress import ProgressLine, duration
from utsim.signals import Caught

log = logging.getLogger(__name__)

Row = Mapping[str, Any]
RECORDING = "recording"
"""The column of a recording kept where its case ran (a Dask worker's HOST:PATH); absent when every recording is
in DIR/cases."""
WAIT_S = 1.0
"""How long the loop waits for a finished case before it refreshes the progress line."""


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


class CaseRunner(Protocol):
    """Where a study's cases run. `start` hands it the cases; `finished` gives back the rows of those that ended."""

    def describe(self) -> str:
        """Where and how many at once, for the log ("2 at once", "on the Dask cluster at ...")."""
        ...

    def start(self, plan: Plan, folder: StudyFolder, cases: Sequence[Case], run_id_stem: str) -> None:
        """Begin running `cases`; the run id of each is `<run_id_stem>-<case id>`."""
        ...

    def finished(self, timeout_s: float) -> list[Row]:
        """The rows of the cases that ended since the last call (their folders written), waiting up to
        `timeout_s` for one; a case stopped by `stop` gives none."""
        ...

    @property
    def pending(self) -> int:
        """Cases started and not given back yet."""
        ...

    def running(self) -> str:
        """What runs now, for the progress line ("2 running", "2 running (node-a 1, node-b 1)")."""
        ...

    def stop(self) -> None:
        """Stop every case in progress and start no other (an interrupt, or a fault of the study itself)."""
        ...

    def close(self) -> None:
        """Release what the runner holds (threads, a connection); called once, at the end."""
        ...


def results_columns(plan: Plan, rows: Sequence[Row]) -> list[str]:
    factors = list(plan.study.factor_names)
    kept_elsewhere = [RECORDING] if any(row.get(RECORDING) for row in rows) else []
    return ["case_id", *factors, *metric_columns(plan.study.metrics, rows, [*factors, RECORDING]), "exit_code",
            "error", *kept_elsewhere]


def finished_before(row: Row | None, case_dir: Path) -> bool:
    """Whether a case needs no run: its row says it finished cleanly and its recording is known (in its folder,
    or where its row's recording column says)."""
    if row is None or failed(row):
        return False
    return bool(row.get(RECORDING)) or ((case_dir / "run.mcap").is_file() and (case_dir / "summary.json").is_file())


def run_id_stem(name: str) -> str:
    """The start of every run id of one run of a study: its name (cut, safe in a zenoh key) and 6 random hex."""
    return f"{re.sub(r'[^A-Za-z0-9_-]', '-', name)[:24] or 'study'}-{secrets.token_hex(3)}"


class _Tables:
    """The rows so far, and results.csv and summary.csv written from them."""

    def __init__(self, plan: Plan, folder: StudyFolder, on_rows: Callable[[list[Row]], None] | None) -> None:
        self.plan = plan
        self.folder = folder
        self.on_rows = on_rows
        held = folder.rows()
        self.rows: dict[str, Row] = {c.id: held[c.id] for c in plan.cases if c.id in held}
        self.to_run = [c for c in plan.cases if not finished_before(held.get(c.id), folder.case(c.id))]

    def ordered(self) -> list[Row]:
        return [self.rows[c.id] for c in self.plan.cases if c.id in self.rows]

    def write(self) -> None:
        rows = self.ordered()
        columns = results_columns(self.plan, rows)
        write_atomically(self.folder.results, csv_text(columns, rows))
        metrics = [c for c in columns[1 + len(self.plan.study.factors):] if c not in ("exit_code", "error", RECORDING)]
        factors = self.plan.study.factor_names
        write_atomically(self.folder.summary, csv_text(summary_columns(factors), summarise(rows, factors, metrics)))
        if self.on_rows is not None:
            self.on_rows(rows)


def _take(plan: Plan, folder: StudyFolder, force: bool) -> None:
    """The folder made this study's: study.toml and study.json written (UtsimError: it holds another study)."""
    study = plan.study
    folder.take(plan.identity, study.name, force)
    write_atomically(folder.path / "study.toml", study.text if study.text is not None else to_toml(study))
    folder.write_json(folder.identity_file, {
        "name": study.name, "identity": plan.identity, "cases": [c.id for c in plan.cases],
        "metrics": list(study.metrics) if study.metrics is not None else "all", "code": dict(plan.code),
        "scenario": study.scenario.identity(), "factors": {lv.name: list(lv.values) for lv in study.factors},
        "until_s": study.until_s})


def run_cases(plan: Plan, out_dir: str | os.PathLike[str], runner: CaseRunner, *, force: bool = False,
              label: str = "utsim study", noun: str = "cases",
              on_rows: Callable[[list[Row]], None] | None = None) -> Outcome:
    """Run the cases of `plan` not finished yet in `out_dir` by `runner` (UtsimError: it holds another study,
    without `force`). `runner` is closed in the end, whatever happens.

    `label` and `noun` make the progress line ("utsim study: 3/12 cases done ..."); `on_rows` is given
    results.csv's rows each time they are written.
    """
    try:
        folder = StudyFolder(Path(out_dir))
        _take(plan, folder, force)
        tables = _Tables(plan, folder, on_rows)
        tables.write()
    except BaseException:
        runner.close()
        raise
    total, to_run = len(plan.cases), tables.to_run
    kept = total - len(to_run)
    log.info("%s: %d %s, %d finished before, %d to run, %s, into %s", label, total, noun, kept, len(to_run),
             runner.describe(), folder.path)
    line = ProgressLine(f"{label}: ")
    ran = failures = 0
    started = time.monotonic()

    def progress() -> str:
        text = f"{kept + ran}/{total} {noun} done ({failures} failed), {runner.running()}"
        if ran:
            elapsed = time.monotonic() - started
            text += f", {duration(elapsed)} so far, about {duration(elapsed / ran * (len(to_run) - ran))} left"
        return text

    caught = Caught()  # a flag, not an exception: a signal raised mid-import or mid-write would break either
    with caught.handling():
        try:
            runner.start(plan, folder, to_run, run_id_stem(plan.study.name))
            line.show(progress(), force=True)
            while runner.pending and not caught.stop.is_set():
                done = runner.finished(WAIT_S)
                for row in done:
                    tables.rows[str(row["case_id"])] = row
                    ran += 1
                    failures += failed(row)
                    tables.write()
                    log.info("%s: case %s done%s in %s s", label, row["case_id"],
                             f" (exit {row['exit_code']}: {row['error']})" if failed(row) else "",
                             row.get("wall_s", "?"))
                line.show(progress(), force=bool(done))
            if caught.stop.is_set():  # a second signal while stopping changes nothing
                log.warning("%s: %s: stopping the runs in progress; %d finished %s are in %s", label,
                            signal.Signals(caught.signal or signal.SIGINT).name, kept + ran, noun, folder.results)
                runner.stop()
                raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise
        except BaseException:
            runner.stop()  # a fault of the study itself: no run goes on without it
            raise
        finally:
            line.end()
            runner.close()
    rows = tables.ordered()
    return Outcome(rows, ran, kept, sum(failed(r) for r in rows))
