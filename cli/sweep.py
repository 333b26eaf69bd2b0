"""`utsim sweep`: the paper's third scenario over fleet sizes, sense-and-avoid algorithms and seeds.

For every (N, algorithm, seed) the generated scenario is written with its
``<avoidance name=...>`` to ``DIR/runs/n<N>-<algorithm>-s<seed>/scenario.xml`` and run by its
own ``utsim run`` (own run id, own ports), up to ``jobs`` at once. The preset says which
scenario: ``random`` (``utsim generate random``: N basicDrones at random starts flying to
random targets at one altitude in a square, default 1 km) or ``paper3`` (``utsim generate
paper3``: the same with the UAV size calibrated to the paper's stated points, over the
paper's fleet sizes unless ``--uavs`` gives others). Each run's summary.json and recording
give one row of ``DIR/sweep.csv``:

``uavs, avoid, seed``        what was run
``collided``                 UAVs that collided; ``percent_collided`` = 100 * collided / uavs
``periodic_messages``        periodic messages transmitted (the paper's update messages)
``sent_messages``            messages transmitted, of every kind
``received_messages``        receptions: one per receiver a transmitted message reached
``total_messages``           sent + received: every message in the UAVs' logs (Figure 14's total)
``flight_time_overhead``     (empty when none finished) mean over the UAVs that finished (plan done, no collision,
                             no emergency) of
                             flight time / straight-line time (distance / cruise speed); 1 = ideal
``finished``                 UAVs that finished
``advisories``               EVENT_AVOIDANCE events recorded
``sim_time_s, wall_s``       sim time reached and wall time of the run
``exit_code``                of its `utsim run`
``preset, area_m, uav_size_m``  the scenario: its preset, the square's side, the UAVs' size across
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
import threading
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, replace
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from readers.progress import ProgressLine, duration
from readers.summary import sweep_row
from utsim.errors import RunError, UtsimError
from utsim.messages import EventBatch, EventKind
from utsim.recording import records
from utsim.scenario import Scenario, dumps
from utsim.scenario.actions import Move, SetSpeed
from utsim.scenario.catalogue import BUILTIN
from utsim.scenario.generate import PAPER3_FLEETS, PAPER3_UAV_SIZE_M, paper3_scenario, random_scenario, sized
from utsim.scenario.model import AlgorithmRef, Source
from utsim.signals import handled

log = logging.getLogger(__name__)

COLUMNS = ("uavs", "avoid", "seed", "collided", "percent_collided", "periodic_messages", "sent_messages",
           "received_messages", "total_messages", "flight_time_overhead", "finished", "advisories", "sim_time_s",
           "wall_s", "exit_code", "preset", "area_m", "uav_size_m")
PRESETS = ("random", "paper3")
RUN_TIMEOUT_S = 6 * 3600.0


@dataclass(frozen=True)
class SweepOptions:
    uavs: tuple[int, ...] = PAPER3_FLEETS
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
    preset: str = "random"
    """random: basicDrones (or `uav_size_m` ones) at `altitude_m`; paper3: the paper's calibrated UAVs at 50 m."""
    uav_size_m: float | None = None
    """The UAVs' size across (None: the preset's, 0.6 m for random, the calibrated size for paper3)."""

    def scenario(self, uavs: int, seed: int) -> Scenario:
        """The run's scenario, as `utsim generate <preset>` writes it."""
        if self.preset == "paper3":
            return paper3_scenario(uavs, seed, self.uav_size_m or PAPER3_UAV_SIZE_M, self.area_m)
        if self.preset != "random":
            raise UtsimError(f"unknown sweep preset {self.preset!r} (known: {', '.join(PRESETS)})")
        uav_type = BUILTIN if self.uav_size_m is None else sized(BUILTIN, self.uav_size_m)
        return random_scenario(uavs, self.area_m, self.altitude_m, seed, uav_type=uav_type)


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
                scenario = options.scenario(n, seed)
                if avoid != "none":
                    scenario = replace(scenario, avoidance=AlgorithmRef(name=avoid, source=Source("<sweep>", None)))
                folder = Path(options.out_dir) / "runs" / f"n{n}-{avoid}-s{seed}"
                folder.mkdir(parents=True, exist_ok=True)
                (folder / "scenario.xml").write_bytes(dumps(scenario))
                specs.append(RunSpec(n, avoid, seed, folder, scenario))
    return specs


class _Runs:
    """The `utsim run` processes in progress, so an interrupt stops them (each has its own process group)."""

    def __init__(self) -> None:
        self.stopping = threading.Event()
        self._lock = threading.Lock()
        self._live: set[subprocess.Popen[bytes]] = set()

    def start(self, command: list[str], log_path: Path) -> subprocess.Popen[bytes] | None:
        with self._lock, open(log_path, "wb") as stream:
            if self.stopping.is_set():
                return None
            proc = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=stream, stderr=subprocess.STDOUT,
                                    start_new_session=True)
            self._live.add(proc)
            return proc

    def done(self, proc: subprocess.Popen[bytes]) -> None:
        with self._lock:
            self._live.discard(proc)

    def stop_all(self) -> None:
        """No new run starts; every run in progress gets SIGTERM (`utsim run` stops its services and
        keeps its recording)."""
        with self._lock:
            self.stopping.set()
            for proc in self._live:
                _signal_group(proc, signal.SIGTERM)


def _signal_group(proc: subprocess.Popen[bytes], signum: int) -> None:
    try:
        os.killpg(proc.pid, signum)
    except ProcessLookupError:
        pass


class _Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM reached `utsim sweep`."""


def _on_signal(signum: int, frame: FrameType | None) -> None:
    raise _Interrupted(signal.Signals(signum).name)


def _run_one(spec: RunSpec, options: SweepOptions, tag: str, runs: _Runs) -> dict[str, Any] | None:
    """One run's row; None when the sweep was interrupted before or during it."""
    command = [sys.executable, "-m", "utsim", "--log-level", options.log_level, "run",
               str(spec.folder / "scenario.xml"), "--out", str(spec.folder), "--force",  # the sweep's own folder
               "--run-id", f"sweep-{tag}-n{spec.uavs}-{spec.avoid}-s{spec.seed}"]
    if options.until_s is not None:
        command += ["--until", str(options.until_s)]
    started = time.monotonic()
    proc = runs.start(command, spec.folder / "run.log")
    if proc is None:
        return None
    try:
        code = proc.wait(RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        _signal_group(proc, signal.SIGTERM)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            _signal_group(proc, signal.SIGKILL)
            proc.wait()
        raise RunError(f"run n={spec.uavs} avoid={spec.avoid} seed={spec.seed} took more than "
                       f"{RUN_TIMEOUT_S:.0f} s; stopped (see {spec.folder / 'run.log'})") from None
    finally:
        runs.done(proc)
    if runs.stopping.is_set():
        return None  # stopped part-way: not a row of the sweep
    wall_s = time.monotonic() - started
    summary_path = spec.folder / "summary.json"
    if not summary_path.is_file():
        raise RunError(f"run n={spec.uavs} avoid={spec.avoid} seed={spec.seed} left no summary.json "
                       f"(exit {code}); see {spec.folder / 'run.log'}")
    summary = json.loads(summary_path.read_text())
    row: dict[str, Any] = {**sweep_row(summary), "avoid": spec.avoid, "seed": spec.seed, "preset": options.preset,
                           "area_m": options.area_m, "uav_size_m": round(2 * spec.scenario.uavs[0].type.radius_m, 4)}
    row.update(flight_times(spec.folder / "run.mcap", spec.scenario))
    row.update(sim_time_s=round(float(summary.get("sim_time_s", 0.0)), 3), wall_s=round(wall_s, 3), exit_code=code)
    overhead = row["flight_time_overhead"]
    log.info("sweep: n=%d %s seed %d: %d collided, overhead %s, %.1f s", spec.uavs, spec.avoid, spec.seed,
             row["collided"], "none finished" if overhead is None else f"{overhead:.3f}", wall_s)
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
        batch = record.decode_as(EventBatch)
        for event in batch.events:
            if event.kind == EventKind.EVENT_PLAN_DONE:
                done_s.setdefault(int(event.uav), batch.sim_time_ns * 1e-9)
            elif event.kind in (EventKind.EVENT_COLLIDED, EventKind.EVENT_EMERGENCY):
                not_flown.add(int(event.uav))  # a crash or an emergency landing did not fly the plan
            elif event.kind == EventKind.EVENT_AVOIDANCE:
                advisories += 1
    ratios = [t / ideal[u] for u, t in done_s.items() if u not in not_flown and ideal.get(u, 0) > 0]
    return {"finished": len(ratios), "flight_time_overhead": round(float(np.mean(ratios)), 4) if ratios else None,
            "advisories": advisories}


def sweep(options: SweepOptions) -> list[dict[str, Any]]:
    """Run the sweep; writes and returns the rows of DIR/sweep.csv (in plan order).

    DIR/sweep.csv is rewritten as each run finishes. SIGINT or SIGTERM (Ctrl-C reaches only
    the sweep: each run has its own process group) stops the runs in progress, keeps the rows
    of those that finished, and raises KeyboardInterrupt.
    """
    specs = plan_runs(options)
    jobs = options.jobs or max(1, (os.cpu_count() or 2) // 2)
    tag = secrets.token_hex(3)
    csv_path = Path(options.out_dir) / "sweep.csv"
    log.info("sweep: %d runs, %d at once, into %s", len(specs), jobs, options.out_dir)
    runs = _Runs()
    finished: dict[int, dict[str, Any]] = {}
    failed: list[str] = []
    write_csv(csv_path, [])
    pool = ThreadPoolExecutor(max_workers=max(1, jobs))
    line = ProgressLine("utsim sweep: ")
    started = time.monotonic()
    line.show(f"0/{len(specs)} runs done", force=True)
    with handled(_on_signal):
        try:
            futures = {pool.submit(_run_one, s, options, tag, runs): i for i, s in enumerate(specs)}
            for future in as_completed(futures):
                try:
                    row = future.result()
                except RunError as exc:
                    log.error("sweep: %s", exc)
                    failed.append(str(exc))
                    continue
                if row is not None:
                    finished[futures[future]] = row
                    write_csv(csv_path, [finished[i] for i in sorted(finished)])
                done = len(finished) + len(failed)
                elapsed = time.monotonic() - started
                line.show(f"{done}/{len(specs)} runs done ({len(failed)} failed) in {duration(elapsed)}, "
                          f"about {duration(elapsed / done * (len(specs) - done))} left", force=True)
        except _Interrupted as stop:
            with handled(signal.SIG_IGN):  # already stopping: a second signal changes nothing
                log.warning("sweep: %s: stopping the runs in progress; %d finished runs are in %s", stop,
                            len(finished), csv_path)
                runs.stop_all()
                pool.shutdown(wait=True, cancel_futures=True)
            raise KeyboardInterrupt from None
        finally:
            line.end()
            pool.shutdown(wait=True, cancel_futures=True)
    rows = [finished[i] for i in sorted(finished)]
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
