"""`utsim sweep`: the paper's third scenario over fleet sizes, sense-and-avoid algorithms and seeds.

A sweep is a study (docs/studies.md) made from its options: the preset's generator, the
factors ``uavs``, ``avoid`` and ``seed`` (1..K), run by the study's local runner into DIR.
The preset says which scenario: ``random`` (``utsim generate random``: N basicDrones at
random starts flying to random targets at one altitude in a square, default 1 km) or
``paper3`` (``utsim generate paper3``: the same with the UAV size calibrated to the paper's
stated points, over the paper's fleet sizes unless ``--uavs`` gives others). Each run
(``DIR/cases/<id>/``, also reached as ``DIR/runs/n<N>-<algorithm>-s<seed>/``) is its own
``utsim run`` (own run id, own ports), up to ``jobs`` at once; a sweep run again into its
folder runs only what is missing, and a different sweep replaces it. Each run that left a
summary gives one row of ``DIR/sweep.csv``:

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

import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cli.studies.cases import Plan, plan
from cli.studies.factors import FACTORS
from cli.studies.folder import StudyFolder, csv_text, write_atomically
from cli.studies.local import run_plan
from cli.studies.metrics import flight_times
from cli.studies.scenarios import GENERATORS, GeneratedScenario
from cli.studies.study_file import Levels, Study
from cli.studies.values import ValueRejected
from utsim.errors import RunError, UtsimError
from utsim.scenario.catalogue import BUILTIN
from utsim.scenario.generate import PAPER3_FLEETS, PAPER3_UAV_SIZE_M

__all__ = ["COLUMNS", "PRESETS", "SweepOptions", "flight_times", "sweep", "sweep_study", "write_csv"]

COLUMNS = ("uavs", "avoid", "seed", "collided", "percent_collided", "periodic_messages", "sent_messages",
           "received_messages", "total_messages", "flight_time_overhead", "finished", "advisories", "sim_time_s",
           "wall_s", "exit_code", "preset", "area_m", "uav_size_m")
PRESETS = ("random", "paper3")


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

    @property
    def size_m(self) -> float:
        """The UAVs' size across, as the preset makes them."""
        if self.uav_size_m is not None:
            return self.uav_size_m
        return PAPER3_UAV_SIZE_M if self.preset == "paper3" else 2 * BUILTIN.radius_m


def sweep_study(options: SweepOptions) -> Study:
    """The study a sweep is: the preset's generator over uavs x avoid x seed (1..seeds)."""
    if options.seeds < 1:
        raise UtsimError("--seeds must be at least 1")
    if options.preset not in PRESETS:
        raise UtsimError(f"unknown sweep preset {options.preset!r} (known: {', '.join(PRESETS)})")
    for name in options.avoid:
        try:
            FACTORS["avoid"].value(name)
        except ValueRejected as exc:
            raise UtsimError(f"--avoid {name}: {exc}") from None
    given: dict[str, Any] = {"area_m": float(options.area_m), "uav_size_m": options.uav_size_m}
    if options.preset == "random":
        given["altitude_m"] = float(options.altitude_m)
    else:
        given["uav_size_m"] = options.size_m
    factors = (Levels("uavs", tuple(options.uavs)), Levels("avoid", tuple(options.avoid)),
               Levels("seed", tuple(range(1, options.seeds + 1))))
    defaults = {k: a.default for k, a in GENERATORS[options.preset].arguments.items()
                if k not in {lv.name for lv in factors}}
    return Study(name="sweep", path="<sweep>", scenario=GeneratedScenario(options.preset, {**defaults, **given}),
                 factors=factors, until_s=options.until_s)


def _run_name(values: Mapping[str, object]) -> str:
    return f"n{values['uavs']}-{values['avoid']}-s{values['seed']}"


def _link_runs(the_plan: Plan, out: Path) -> None:
    """DIR/runs/n<N>-<avoid>-s<seed> -> ../cases/<id>: each run by the name it has always had."""
    runs = out / "runs"
    if runs.exists():
        shutil.rmtree(runs)  # an earlier sweep's names (or its run folders) are replaced, as its runs are
    runs.mkdir(parents=True)
    for case in the_plan.cases:
        (runs / _run_name(dict(case.values))).symlink_to(Path("..") / "cases" / case.id, target_is_directory=True)


def sweep(options: SweepOptions) -> list[dict[str, Any]]:
    """Run the sweep; writes and returns the rows of DIR/sweep.csv (in plan order).

    DIR/sweep.csv is rewritten as each run finishes. SIGINT or SIGTERM (Ctrl-C reaches only
    the sweep: each run has its own process group) stops the runs in progress, keeps the rows
    of those that finished, and raises KeyboardInterrupt. A run that left no summary is not a
    row: the sweep ends with RunError naming it.
    """
    the_plan = plan(sweep_study(options))
    out = Path(options.out_dir)
    extra = {"preset": options.preset, "area_m": options.area_m, "uav_size_m": round(options.size_m, 4)}

    def rows_of(results: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
        return [{**r, **extra} for r in results if r.get("sim_time_s") not in (None, "")]

    def written(results: Sequence[Mapping[str, Any]]) -> None:
        write_csv(out / "sweep.csv", rows_of(results))

    another = StudyFolder(out).held_identity() not in (None, the_plan.identity)
    _link_runs(the_plan, out)
    outcome = run_plan(the_plan, out, jobs=options.jobs, force=another, log_level=options.log_level,
                       label="utsim sweep", noun="runs", on_rows=written)
    lost = [r for r in outcome.rows if r.get("sim_time_s") in (None, "")]
    if lost:
        first = lost[0]
        raise RunError(f"{len(lost)} of {len(the_plan.cases)} sweep runs failed (the others are in sweep.csv): "
                       f"run n={first['uavs']} avoid={first['avoid']} seed={first['seed']} left no summary.json "
                       f"(exit {first['exit_code']}: {first['error']}); see {out / 'runs' / _run_name(first)}/run.log")
    return rows_of(outcome.rows)


def write_csv(path: Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(path, csv_text(COLUMNS, rows))
    return path
