"""One case run in a folder: its scenario.xml and case.json written, its `utsim run`, its row of results.csv.

The local runner runs a case in ``DIR/cases/<id>/``, a Dask worker in a folder of its own
(cli.studies.worker); both go through `run_in`, so a case's row is the same wherever it ran
(its wall time aside). What a run needs is a `CaseRun`: small, picklable, the same on every
machine (the scenario travels as its XML, not as a path).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cli.studies import processes
from cli.studies.cases import Case, Plan
from cli.studies.folder import write_atomically
from cli.studies.metrics import case_metrics
from cli.studies.processes import Runs
from cli.studies.values import FactorValue
from utsim.scenario import dumps, load

Row = Mapping[str, Any]


@dataclass(frozen=True)
class CaseRun:
    """Everything one case's `utsim run` needs, none of it a path on the machine that planned it."""

    case_id: str
    values: tuple[tuple[str, FactorValue], ...]
    """Each factor's value, in the study's order (the row's factor columns)."""
    parameters: Mapping[str, Any]
    """What the case id hashes (case.json)."""
    scenario_xml: bytes
    """The case's scenario, written out (its scenario.xml)."""
    run_options: tuple[str, ...]
    """`utsim run` options beyond the scenario and the folder (--seed, --until)."""
    run_id: str
    log_level: str


def case_run(plan: Plan, case: Case, run_id: str, log_level: str) -> CaseRun:
    return CaseRun(case.id, case.values, case.parameters, dumps(plan.scenario(case)),
                   tuple(plan.run_options(case)), run_id, log_level)


def command(run: CaseRun, folder: Path) -> list[str]:
    """The case's `utsim run`, into `folder` (--force: an earlier attempt there is replaced)."""
    return [sys.executable, "-m", "utsim", "--log-level", run.log_level, "run", str(folder / "scenario.xml"),
            "--out", str(folder), "--force", "--run-id", run.run_id, *run.run_options]


def run_in(folder: Path, run: CaseRun, runs: Runs) -> Row | None:
    """Run the case in `folder` (made if need be) and give its row; None when `runs` was stopped before or during
    the run (the folder then holds what the run left)."""
    if runs.stopping.is_set():
        return None
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "scenario.xml").write_bytes(run.scenario_xml)
    write_atomically(folder / "case.json", json.dumps({"case_id": run.case_id, "factors": dict(run.values),
                                                       "parameters": run.parameters}, indent=2) + "\n")
    started = time.monotonic()
    problem = ""
    try:
        code = processes.run(command(run, folder), folder / "run.log", runs)
    except processes.TookTooLong as exc:
        code, problem = exc.exit_code, str(exc)
    if code is None:
        return None
    # the scenario read back from the file the run was given, as on any machine: the row is of what ran
    row = {"case_id": run.case_id, **dict(run.values),
           **case_metrics(folder, load(folder / "scenario.xml"), code, time.monotonic() - started)}
    if problem:
        row["error"] = problem
    return row
