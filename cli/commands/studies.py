"""`utsim sweep` and `utsim study run`: many runs over factors, on this machine or a Dask cluster."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cli.extras import require
from cli.options import (
    Subcommands,
    count,
    int_list,
    name_list,
    positive,
)
from utsim.errors import UtsimError


def _cmd_sweep(args: argparse.Namespace) -> int:
    from cli.sweep import SweepOptions, sweep
    from utsim.scenario.generate import PAPER3_FLEETS

    if args.uavs is None and args.preset != "paper3":
        raise UtsimError("--uavs N1,N2,... is needed (only --preset paper3 has the paper's fleet sizes)")
    rows = sweep(SweepOptions(uavs=tuple(args.uavs or PAPER3_FLEETS), avoid=tuple(args.avoid), seeds=args.seeds,
                              jobs=args.jobs, out_dir=args.out, area_m=args.area, altitude_m=args.altitude,
                              until_s=args.until, log_level=args.log_level, preset=args.preset,
                              uav_size_m=args.uav_size))
    print(f"utsim sweep: {len(rows)} runs -> {args.out}/sweep.csv", file=sys.stderr)
    return 0


def _cmd_study_run(args: argparse.Namespace) -> int:
    from cli.studies.cases import plan
    from cli.studies.study_file import read_study

    if args.scheduler is None:
        from cli.studies.local import run_plan

        for given, option in ((args.recordings, "--recordings"), (args.worker_dir, "--worker-dir")):
            if given is not None:
                raise UtsimError(f"{option} is for a study on a Dask cluster (--scheduler); on this machine every "
                                 "case is in DIR/cases/<id>")
        outcome = run_plan(plan(read_study(args.study)), args.out, jobs=args.jobs, force=args.force,
                           log_level=args.log_level)
    else:
        if args.jobs is not None:
            raise UtsimError("--jobs is for a study on this machine: on a Dask cluster each worker runs as many "
                             "cases at once as it has threads (dask worker --nthreads)")
        require("cluster", "--scheduler")
        from cli.studies.cluster import run_plan_on_cluster
        from cli.studies.worker import DEFAULT_WORKER_DIR, FETCH

        outcome = run_plan_on_cluster(plan(read_study(args.study)), args.out, args.scheduler,
                                      recordings=args.recordings or FETCH,
                                      worker_dir=args.worker_dir or DEFAULT_WORKER_DIR, force=args.force,
                                      log_level=args.log_level)
    print(f"utsim study: {len(outcome.rows)} cases ({outcome.ran} run now, {outcome.kept} finished before, "
          f"{outcome.failed} failed) -> {Path(args.out) / 'results.csv'}, summary.csv", file=sys.stderr)
    return 1 if outcome.failed else 0


def register(sub: Subcommands) -> None:
    """sweep, study"""
    p = sub.add_parser("sweep", help="the paper's third scenario for several fleet sizes, algorithms and seeds "
                                     "(one `utsim run` each) into sweep.csv")
    p.add_argument("--preset", choices=("random", "paper3"), default="random",
                   help="random: `utsim generate random`'s scenario (default); paper3: `utsim generate paper3`'s")
    p.add_argument("--uavs", type=int_list, default=None, metavar="N1,N2,...",
                   help="fleet sizes (paper3's default: the paper's 20,40,...,1500)")
    p.add_argument("--uav-size", type=positive, default=None, metavar="M",
                   help="the UAVs' size across (default: the preset's, 0.6 m or paper3's calibrated size)")
    p.add_argument("--avoid", type=name_list, default=["none"], metavar="A1,A2,...",
                   help="sense-and-avoid algorithms (default none)")
    p.add_argument("--seeds", type=count, default=1, metavar="K", help="seeds 1..K per fleet size (default 1)")
    p.add_argument("--jobs", type=count, default=None, metavar="J",
                   help="runs at once (default: cores / 2, at least 1)")
    p.add_argument("--area", type=positive, default=1000.0, metavar="M", help="side of the square (default 1000)")
    p.add_argument("--altitude", type=positive, default=50.0, metavar="M",
                   help="flight altitude of the random preset (default 50)")
    p.add_argument("--until", type=positive, default=None, metavar="SECONDS",
                   help="stop each run at this sim time (default: when every UAV is done)")
    p.add_argument("--out", required=True, metavar="DIR", help="sweep.csv and one folder per run")
    p.set_defaults(handler=_cmd_sweep)

    p = sub.add_parser("study", help="many runs of one scenario family over factors (docs/studies.md)")
    kinds = p.add_subparsers(dest="kind", required=True)
    run = kinds.add_parser("run", help="run a study file's cases not finished yet, on this machine or a Dask "
                                       "cluster, into results.csv and summary.csv")
    run.add_argument("study", metavar="STUDY.toml", help="the study file")
    run.add_argument("--out", required=True, metavar="DIR",
                     help="results.csv, summary.csv, study.toml, study.json and one folder per case (cases/<id>)")
    run.add_argument("--jobs", type=count, default=None, metavar="J",
                     help="cases at once (default: cores / 2, at least 1)")
    run.add_argument("--force", action="store_true",
                     help="clear DIR's study outputs first and run every case (needed when DIR holds another study)")
    run.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                     help="run the cases on this Dask distributed cluster, one case whole on one worker (needs "
                          "pip install 'utsim[cluster]'; docs/studies.md)")
    run.add_argument("--recordings", choices=("fetch", "keep"), default=None,
                     help="with --scheduler: fetch each case's folder into DIR/cases/<id> (default), or keep it on "
                          "its worker (the row's recording column says HOST:PATH)")
    run.add_argument("--worker-dir", default=None, metavar="DIR",
                     help="with --scheduler: where each worker runs its cases, DIR/<study name>/ (default "
                          "~/utsim-studies, in the worker's home)")
    run.set_defaults(handler=_cmd_study_run)
