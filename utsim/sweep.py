"""`utsim sweep`: the paper's third scenario over fleet sizes, sense-and-avoid algorithms and seeds.

For every (N, algorithm, seed) the generated scenario (``utsim generate random``: N UAVs at
random starts flying to random targets at one altitude in a square, default 1 km) is
written with its ``<avoidance name=...>`` to ``DIR/runs/n<N>-<algorithm>-s<seed>/scenario.xml``
and run by its own ``utsim run`` (own run id, own ports), up to ``jobs`` at once. Each
run's summary.json and recording give one row of ``DIR/sweep.csv``:

``uavs, avoid, seed``        what was run
``collided``                 UAVs that collided; ``percent_collided`` = 100 * collided / uavs
``periodic_messages``        periodic messages transmitted; ``total_messages``: of every type
``flight_time_overhead``     mean over the UAVs that finished (plan done, no collision, no emergency) of
                             flight time / straight-line time (distance / cruise speed); 1 = ideal
``finished``                 UAVs that finished
``advisories``               EVENT_AVOIDANCE events recorded
``sim_time_s, wall_s``       sim time reached and wall time of the run
``exit_code``                of its `utsim run`
"""

from __future__ import annotations

import csv
import json
import logging
import os
import secrets
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from utsim.errors import RunError, UtsimError
from utsim.messages import EventKind
from utsim.recording import records
from utsim.report import sweep_row
from utsim.scenario import Scenario, dumps
from utsim.scenario.actions import Move, SetSpeed
from utsim.scenario.generate import random_scenario
from utsim.scenario.model import AlgorithmRef, Source

log = logging.getLogger(__name__)

COLUMNS = ("uavs", "avoid", "seed", "collided", "percent_collided", "periodic_messages", "total_messages",
           "flight_time_overhead", "finished", "advisories", "sim_time_s", "wall_s", "exit_code")
RUN_TIMEOUT_S = 6 * 3600.0


@dataclass(frozen=True)
class SweepOptions:
    uavs: tuple[int, ...]
    avoid: tuple[str, ...] = ("none",)
    seeds: int = 1
    """Seeds 1..seeds for every fleet size and algorithm."""
    jobs: int | None = None
    """Runs at once (None: half the cores, at least 1: each run is four processes)."""
    out_dir: str = "sweep"
    area_m: float = 1000.0
    altitude_m: float = 50.0
    until_s: float | None = None
    log_level: str = "WARNING"


@dataclass(frozen=True)
class RunSpec:
    uavs: int
    avoid: str
    seed: int
    folder: Path
    scenario: Scenario


def plan_runs(options: SweepOptions) -> list[RunSpec]:
    """Every run of the sweep, its scenario written to its folder."""
    if options.seeds < 1:
        raise UtsimError("--seeds must be at least 1")
    from agents.avoidance.registry import AVOIDANCE_GROUP, names

    known = names(AVOIDANCE_GROUP)
    unknown = [a for a in options.avoid if a not in known]
    if unknown:
        raise UtsimError(f"unknown sense-and-avoid algorithm(s) {', '.join(unknown)} (known: {', '.join(known)})")
    specs = []
    for n in options.uavs:
        for avoid in options.avoid:
            for seed in range(1, options.seeds + 1):
                scenario = random_scenario(n, options.area_m, options.altitude_m, seed)
                if avoid != "none":
                    scenario = replace(scenario, avoidance=AlgorithmRef(name=avoid, source=Source("<sweep>", None)))
                folder = Path(options.out_dir) / "runs" / f"n{n}-{avoid}-s{seed}"
                folder.mkdir(parents=True, exist_ok=True)
                (folder / "scenario.xml").write_bytes(dumps(scenario))
                specs.append(RunSpec(n, avoid, seed, folder, scenario))
    return specs


def _run_one(spec: RunSpec, options: SweepOptions, tag: str) -> dict[str, Any]:
    command = [sys.executable, "-m", "utsim", "--log-level", options.log_level, "run",
               str(spec.folder / "scenario.xml"), "--out", str(spec.folder), "--force",  # the sweep's own folder
               "--run-id", f"sweep-{tag}-n{spec.uavs}-{spec.avoid}-s{spec.seed}"]
    if options.until_s is not None:
        command += ["--until", str(options.until_s)]
    started = time.monotonic()
    with open(spec.folder / "run.log", "wb") as stream:
        # its own process group, so a run that overstays is stopped with every service it started
        proc = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=stream, stderr=subprocess.STDOUT,
                                start_new_session=True)
        try:
            code = proc.wait(RUN_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            raise RunError(f"run n={spec.uavs} avoid={spec.avoid} seed={spec.seed} took more than "
                           f"{RUN_TIMEOUT_S:.0f} s; stopped (see {spec.folder / 'run.log'})") from None
    wall_s = time.monotonic() - started
    summary_path = spec.folder / "summary.json"
    if not summary_path.is_file():
        raise RunError(f"run n={spec.uavs} avoid={spec.avoid} seed={spec.seed} left no summary.json "
                       f"(exit {code}); see {spec.folder / 'run.log'}")
    summary = json.loads(summary_path.read_text())
    row: dict[str, Any] = {**sweep_row(summary), "avoid": spec.avoid, "seed": spec.seed}
    row.update(flight_times(spec.folder / "run.mcap", spec.scenario))
    row.update(sim_time_s=round(float(summary.get("sim_time_s", 0.0)), 3), wall_s=round(wall_s, 3), exit_code=code)
    log.info("sweep: n=%d %s seed %d: %d collided, overhead %.3f, %.1f s", spec.uavs, spec.avoid, spec.seed,
             row["collided"], row["flight_time_overhead"], wall_s)
    return row


def flight_times(mcap_path: str | os.PathLike[str], scenario: Scenario) -> dict[str, Any]:
    """finished, flight_time_overhead and advisories of a run of a generated scenario, from its recording.

    UAVs that collided or landed in an emergency are not counted as finished.
    """
    ideal = {}
    for uav in scenario.uavs:
        speed = next((a.speed_mps for a in uav.actions if isinstance(a, SetSpeed)), 5.0)
        target = next((a.target for a in uav.actions if isinstance(a, Move)), None)
        if target is not None and speed > 0:
            ideal[uav.id] = float(np.linalg.norm(np.subtract(target, uav.position))) / speed
    done_s: dict[int, float] = {}
    not_flown: set[int] = set()
    advisories = 0
    for record in records(mcap_path, ["EventBatch"]):
        batch = record.decode()
        for event in batch.events:
            if event.kind == EventKind.EVENT_PLAN_DONE:
                done_s.setdefault(int(event.uav), batch.sim_time_ns * 1e-9)
            elif event.kind in (EventKind.EVENT_COLLIDED, EventKind.EVENT_EMERGENCY):
                not_flown.add(int(event.uav))  # a crash or an emergency landing did not fly the plan
            elif event.kind == EventKind.EVENT_AVOIDANCE:
                advisories += 1
    ratios = [t / ideal[u] for u, t in done_s.items() if u not in not_flown and ideal.get(u, 0) > 0]
    return {"finished": len(ratios), "flight_time_overhead": round(float(np.mean(ratios)), 4) if ratios else 0.0,
            "advisories": advisories}


def sweep(options: SweepOptions) -> list[dict[str, Any]]:
    """Run the sweep; writes and returns the rows of DIR/sweep.csv (in plan order)."""
    specs = plan_runs(options)
    jobs = options.jobs or max(1, (os.cpu_count() or 2) // 2)
    tag = secrets.token_hex(3)
    log.info("sweep: %d runs, %d at once, into %s", len(specs), jobs, options.out_dir)
    rows, failed = [], []
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        futures = [pool.submit(_run_one, s, options, tag) for s in specs]
        for future in futures:
            try:
                rows.append(future.result())
            except RunError as exc:
                log.error("sweep: %s", exc)
                failed.append(str(exc))
    write_csv(Path(options.out_dir) / "sweep.csv", rows)  # the runs that finished are kept either way
    if failed:
        raise RunError(f"{len(failed)} of {len(specs)} sweep runs failed (the others are in sweep.csv): {failed[0]}")
    return rows


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    return path
