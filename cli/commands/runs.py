"""`utsim run`, `utsim view` and `utsim bench`: a scenario run end to end, watched, measured."""

from __future__ import annotations

import argparse
import sys

from cli import services
from cli.extras import require
from cli.options import (
    Subcommands,
    avoid_option,
    count,
    mavlink_options,
    pacing,
    positive,
    seed,
    zstd_level_option,
)
from utsim import zconfig
from utsim.errors import RunError, UtsimError


def _cmd_bench(args: argparse.Namespace) -> int:
    require("bench")
    from cli.bench import BenchCase
    from cli.bench import main as bench_main

    if (args.uavs is None) == (args.scenario is None):
        raise RunError("utsim bench needs --uavs N (a generated fleet) or --scenario FILE, one of the two")
    duration = args.duration if args.duration is not None else (20.0 if args.scenario is None else None)
    return bench_main(BenchCase(args.uavs or 0, duration, args.area, args.agent_hosts, args.seed, args.scenario,
                                args.control_period), args.out)


def _cmd_run(args: argparse.Namespace) -> int:
    from cli.run import RunOptions, run

    viewed = args.view is not None or args.foxglove_port is not None
    if viewed:
        require("view", "--view" if args.foxglove_port is None else "--foxglove-port",
                ("websockets", *(("foxglove",) if args.foxglove_port is not None else ())))
    return run(RunOptions(scenario=args.scenario, out_dir=args.out, seed=args.seed, until_s=args.until,
                          control_period_s=args.control_period, realtime=args.realtime or args.speed is not None, speed=args.speed or 1.0,
                          pace=args.pace, run_id=args.run_id, answer_timeout_s=args.timeout, log_level=args.log_level,
                          agent_hosts=args.agent_hosts, avoid=args.avoid,
                          mavlink=services.mavlink_config(args),
                          view_port=args.view, view_foxglove_port=args.foxglove_port, zstd_level=args.zstd_level,
                          replace=args.force, keep_view=viewed and sys.stderr.isatty()))


def _connect_to_a_local_run(args: argparse.Namespace) -> None:
    """No endpoint given: connect to the run `utsim run` has going on this machine (the one, or --run-id's)."""
    from cli import local_runs

    runs = [r for r in local_runs.running() if args.run_id in (None, r.run_id)]
    if len(runs) == 1:
        args.connect, args.run_id = [runs[0].world_endpoint], runs[0].run_id
        print(f"utsim view: run {runs[0].run_id} on this machine, world on {runs[0].world_endpoint}", file=sys.stderr)
    elif len(runs) > 1:
        raise UtsimError(f"{len(runs)} runs on this machine ({', '.join(r.run_id for r in runs)}): "
                         "choose one with --run-id")


def _cmd_view(args: argparse.Namespace) -> int:
    require("view", "", ("websockets", *(("foxglove",) if args.foxglove_port is not None else ())))
    from viewer.service import main as view_main

    if not args.connect and not args.listen and not args.zenoh_config:
        _connect_to_a_local_run(args)
    return view_main(services.viewer_config(args), zconfig.options_from_args(args))


def register(sub: Subcommands) -> None:
    """run, view, bench"""
    run = sub.add_parser("run", help="run a scenario: world, medium, agents and recorder on this machine")
    run.add_argument("scenario", help="UTSim scenario XML file")
    run.add_argument("--out", required=True, metavar="DIR", help="directory for run.mcap, summary.json, logs/")
    run.add_argument("--force", action="store_true",
                     help="replace an earlier run in --out (its run.mcap, summary.json, logs/, utsim-logs/, report/)")
    run.add_argument("--run-id", default=None, help="zenoh run id (default: derived from the scenario name)")
    run.add_argument("--agent-hosts", type=count, default=1, metavar="K",
                     help="agent host processes sharing the fleet (default 1)")
    pacing(run)
    avoid_option(run)
    run.add_argument("--view", type=int, nargs="?", const=8080, default=None, metavar="PORT",
                     help="also serve the live view on http://127.0.0.1:PORT/ (default port 8080); on a terminal "
                          "it stays up after the run, showing its end, until Ctrl-C")
    run.add_argument("--foxglove-port", type=int, default=None, metavar="PORT",
                     help="also serve Foxglove live on ws://127.0.0.1:PORT (starts the view)")
    mavlink_options(run)
    zstd_level_option(run)
    run.set_defaults(handler=_cmd_run)
    p = sub.add_parser("view", help="watch a run (or a replay) live in the browser, and in Foxglove")
    p.add_argument("--run-id", default=None, help="the run to watch (default: the one run found on the network)")
    p.add_argument("--host", default="127.0.0.1", help="address the page (and Foxglove) listen on")
    p.add_argument("--port", type=int, default=8080, help="web page port (default 8080; 0: any free port)")
    p.add_argument("--foxglove-port", type=int, default=None, metavar="PORT",
                   help="also serve the Foxglove WebSocket protocol on PORT (e.g. 8765)")
    p.add_argument("--rate", type=positive, default=15.0, metavar="HZ",
                   help="updates per second to the page at most (default 15)")
    p.add_argument("--scenario", default=None, metavar="FILE",
                   help="read the scene from FILE instead of asking the run")
    p.add_argument("--join-timeout", type=positive, default=60.0, metavar="SECONDS",
                   help="how long to look for the run and its scenario (default 60)")
    p.add_argument("--exit-on-end", action="store_true", help="stop when the run ends")
    zconfig.add_arguments(p)
    p.set_defaults(handler=_cmd_view)
    bench = sub.add_parser("bench", help="measure the full pipeline on a generated fleet (JSON on the last line)")
    bench.add_argument("--uavs", type=count, default=None, metavar="N", help="a generated fleet of N UAVs")
    bench.add_argument("--scenario", default=None, metavar="FILE", help="or this scenario, run to its end")
    bench.add_argument("--duration", type=positive, default=None, metavar="SIM_SECONDS",
                       help="sim time to run (default: 20 s of a generated fleet, a scenario to its end)")
    bench.add_argument("--control-period", type=float, default=None, metavar="SECONDS",
                       help="the control period (default: the scenario's, 0.1 s)")
    bench.add_argument("--area", type=positive, default=None, metavar="M",
                       help="side of the square (default: the paper's density, 1,500 UAVs per km2)")
    bench.add_argument("--agent-hosts", type=count, default=1, metavar="K",
                       help="agent host processes sharing the fleet (default 1)")
    bench.add_argument("--seed", type=seed, default=1, help="the generated fleet's seed (default 1)")
    bench.add_argument("--out", default=None, metavar="DIR",
                       help="keep the run here, replacing an earlier one (default: a temporary folder)")
    bench.set_defaults(handler=_cmd_bench)
