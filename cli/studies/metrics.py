"""A finished case in numbers: its row of results.csv, from its summary.json, its recording and its run.log.

The run metrics are `utsim sweep`'s: ``readers.summary.sweep_row`` of the summary (collisions
and messages), `flight_times` of the recording, and the run's sim time, wall time and exit
code. Then every key of the summary's ``safety`` dict (the world's safety metrics), in
SAFETY_METRICS's order and any other key after them, sorted; a safety value that is not a
number or a string is written as JSON.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from readers.safety import USPACE_KEYS
from readers.summary import sweep_row
from utsim.messages import EventBatch, EventKind
from utsim.recording import records
from utsim.scenario import Move, Scenario, SetSpeed

RUN_METRICS = ("collided", "percent_collided", "periodic_messages", "sent_messages", "received_messages",
               "total_messages", "flight_time_overhead", "finished", "advisories", "sim_time_s", "wall_s")
SAFETY_METRICS = ("los", "los_time_s", "los_severity_mean", "los_severity_max", "nmac", "conflicts",
                  "conflict_time_s", "min_separation_m")
"""The keys of summary.json's ``safety`` (losses of separation, NMACs, conflicts), in the order of the columns."""
METRICS = (*RUN_METRICS, *SAFETY_METRICS, "infringements", *USPACE_KEYS, "exit_code")
"""Every metric a study's [metrics] may choose (`exit_code` and `error` are always in the table)."""
EXCEPTION_LINE = re.compile(r"^[A-Za-z_][\w.]*(Error|Exception|Interrupt|Exit)\b.*")
"""The last line of a Python traceback: what went wrong, in one line."""
COMMAND_ERROR = re.compile(r"^utsim \w+: .*(error|failed|exited with code|no recording|cannot|no such|took)",
                           re.IGNORECASE)
"""What `utsim run` itself says of a failure (its own messages start with "utsim run: ")."""
ERROR_WORDS = re.compile(r"\berror\b|exception|failed|exited with code|cannot", re.IGNORECASE)
ERROR_CHARS = 300


def flight_times(mcap_path: str | os.PathLike[str], scenario: Scenario) -> dict[str, Any]:
    """finished, flight_time_overhead and advisories of a run, from its recording.

    A UAV's flight time runs from its first take-off (from the start when it starts in the air) to its plan's
    end; its ideal is the straight legs of its plan's moves, from its start, at its first setSpeed (5 m/s without
    one). The overhead is their mean ratio over the UAVs that finished; UAVs that collided or landed in an
    emergency did not.
    """
    ideal = {}
    for uav in scenario.uavs:
        speed = next((a.speed_mps for a in uav.actions if isinstance(a, SetSpeed)), 5.0)
        points = [uav.position, *(a.target for a in uav.actions if isinstance(a, Move))]
        if len(points) > 1 and speed > 0:
            ideal[uav.id] = float(np.linalg.norm(np.diff(np.asarray(points, float), axis=0), axis=1).sum()) / speed
    done_s: dict[int, float] = {}
    took_off_s: dict[int, float] = {}
    not_flown: set[int] = set()
    advisories = 0
    for record in records(mcap_path, ["EventBatch"]):
        batch = record.decode_as(EventBatch)
        for event in batch.events:
            if event.kind == EventKind.EVENT_PLAN_DONE:
                done_s.setdefault(int(event.uav), batch.sim_time_ns * 1e-9)
            elif event.kind == EventKind.EVENT_TOOK_OFF:
                took_off_s.setdefault(int(event.uav), (event.sim_time_ns or batch.sim_time_ns) * 1e-9)
            elif event.kind in (EventKind.EVENT_COLLIDED, EventKind.EVENT_EMERGENCY):
                not_flown.add(int(event.uav))  # a crash or an emergency landing did not fly the plan
            elif event.kind == EventKind.EVENT_AVOIDANCE:
                advisories += 1
    ratios = [(t - took_off_s.get(u, 0.0)) / ideal[u] for u, t in done_s.items()
              if u not in not_flown and ideal.get(u, 0) > 0]
    return {"finished": len(ratios), "flight_time_overhead": round(float(np.mean(ratios)), 4) if ratios else None,
            "advisories": advisories}


def _cell(value: object) -> object:
    return value if value is None or isinstance(value, int | float | str) else json.dumps(value, sort_keys=True)


def case_metrics(folder: Path, scenario: Scenario, exit_code: int, wall_s: float) -> dict[str, Any]:
    """The metrics of the run in `folder` (its summary.json, run.mcap, run.log) and `error` (empty: none).

    A run that left no summary has only its wall time, exit code and error.
    """
    row: dict[str, Any] = {"wall_s": round(wall_s, 3), "exit_code": exit_code, "error": ""}
    summary_path = folder / "summary.json"
    try:
        summary = json.loads(summary_path.read_text())
    except (OSError, ValueError):
        row["error"] = last_error(folder / "run.log") if exit_code else "the run left no readable summary.json"
        return row
    row.update({k: v for k, v in sweep_row(summary).items() if k != "uavs"})
    if (folder / "run.mcap").is_file():
        row.update(flight_times(folder / "run.mcap", scenario))
    row["sim_time_s"] = round(float(summary.get("sim_time_s", 0.0)), 3)
    safety = summary.get("safety")
    if isinstance(safety, dict):
        row.update({str(k): _cell(v) for k, v in safety.items()})
    if exit_code:
        row["error"] = last_error(folder / "run.log")
    return row


def failed(row: Mapping[str, object]) -> bool:
    """Whether a row (as computed, or as read back from results.csv) is of a case that did not finish cleanly."""
    return str(row.get("exit_code", "")) != "0" or bool(row.get("error"))


def last_error(log_path: Path) -> str:
    """The line of a run's log that says best why it failed, cut to ERROR_CHARS: the last exception (a
    traceback's last line), else `utsim run`'s last message of a failure, else the last line naming an error,
    else the last line."""
    try:
        lines = [line.strip() for line in log_path.read_text(errors="replace").splitlines() if line.strip()]
    except OSError:
        return f"no {log_path.name}"
    if not lines:
        return f"{log_path.name} is empty"
    for pattern in (EXCEPTION_LINE, COMMAND_ERROR, ERROR_WORDS):
        found = next((line for line in reversed(lines) if pattern.search(line)), None)
        if found is not None:
            return found[:ERROR_CHARS]
    return lines[-1][:ERROR_CHARS]


def metric_columns(chosen: Iterable[str] | None, rows: Iterable[Mapping[str, object]], known: Iterable[str]) -> list[str]:
    """The metric columns of results.csv: `chosen` ones, or every run metric then every safety key any row has
    (SAFETY_METRICS's order, then the others sorted); `known`: the other columns (case id, factors, ...)."""
    if chosen is not None:
        return [c for c in chosen if c != "exit_code"]
    others = set(known) | {*RUN_METRICS, "exit_code", "error", "case_id"}
    seen = {key for row in rows for key in row if key not in others}
    return [*RUN_METRICS, *(k for k in SAFETY_METRICS if k in seen), *sorted(seen - set(SAFETY_METRICS))]
