"""The `utsim` command: `run` a scenario end to end, or start one service by hand.

Each service sub-command is a thin layer over that service's typed ``main(config, zenoh_options)``.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from utsim import zconfig
from utsim.errors import UtsimError

log = logging.getLogger("utsim")


def _expect(text: str) -> tuple[str, int]:
    role, _, count = text.partition(":")
    try:
        return role, int(count or 1)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected ROLE[:COUNT], got {text!r}") from None


def _share(text: str) -> tuple[int, int]:
    index, _, count = text.partition("/")
    try:
        i, k = int(index), int(count)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected I/K (host I of K, 0-based), got {text!r}") from None
    if not 0 <= i < k:
        raise argparse.ArgumentTypeError(f"share {text!r}: need 0 <= I < K")
    return i, k


def _positive(text: str) -> float:
    value = float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def _cmd_run(args: argparse.Namespace) -> int:
    from utsim.run import RunOptions, run

    return run(RunOptions(scenario=args.scenario, out_dir=args.out, seed=args.seed, until_s=args.until,
                          realtime=args.realtime or args.speed is not None, speed=args.speed or 1.0,
                          run_id=args.run_id, answer_timeout_s=args.timeout, log_level=args.log_level))


def _cmd_world(args: argparse.Namespace) -> int:
    from world.service import WorldConfig, main as world_main

    config = WorldConfig(scenario_path=args.scenario, run_id=args.run_id, seed=args.seed, until_s=args.until,
                         realtime=args.realtime or args.speed is not None, speed=args.speed or 1.0,
                         expect=tuple(args.expect), answer_timeout_s=args.timeout,
                         start_timeout_s=args.start_timeout)
    return world_main(config, zconfig.options_from_args(args))


def _cmd_agents(args: argparse.Namespace) -> int:
    from agents.host import AgentHostConfig, main as agents_main

    index, count = args.share or (0, 0)
    config = AgentHostConfig(run_id=args.run_id, name=args.name, share_index=index, share_count=count,
                             join_timeout_s=args.join_timeout)
    return agents_main(config, zconfig.options_from_args(args))


def _cmd_medium(args: argparse.Namespace) -> int:
    from medium.service import MediumConfig, main as medium_main

    config = MediumConfig(run_id=args.run_id, name=args.name, join_timeout_s=args.join_timeout)
    return medium_main(config, zconfig.options_from_args(args))


def _cmd_recorder(args: argparse.Namespace) -> int:
    from recorder.service import RecorderConfig, main as recorder_main

    config = RecorderConfig(run_id=args.run_id, out_path=args.out, name=args.name,
                            join_timeout_s=args.join_timeout, command_line=tuple(sys.argv))
    return recorder_main(config, zconfig.options_from_args(args))


def _pacing(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's)")
    parser.add_argument("--until", type=_positive, default=None, metavar="SECONDS",
                        help="stop at this sim time (default: when every UAV is done)")
    parser.add_argument("--realtime", action="store_true", help="pace ticks to the wall clock")
    parser.add_argument("--speed", type=_positive, default=None, metavar="X",
                        help="real-time pacing at X sim seconds per wall second (implies --realtime)")
    parser.add_argument("--timeout", type=_positive, default=5.0, metavar="SECONDS",
                        help="declare a participant lost after this long without an answer (default 5)")


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="utsim", description="UAV air-traffic co-simulator")
    top.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    sub = top.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run a scenario: world, medium, agents and recorder on this machine")
    run.add_argument("scenario", help="UTSim scenario XML file")
    run.add_argument("--out", required=True, metavar="DIR", help="directory for run.mcap, summary.json, logs/")
    run.add_argument("--run-id", default=None, help="zenoh run id (default: derived from the scenario name)")
    _pacing(run)
    run.set_defaults(handler=_cmd_run)

    world = sub.add_parser("world", help="the world service alone")
    world.add_argument("scenario", help="UTSim scenario XML file")
    world.add_argument("--run-id", required=True)
    world.add_argument("--expect", type=_expect, action="append", default=[], metavar="ROLE[:COUNT]",
                       help="wait for these participants before the first tick (repeatable)")
    world.add_argument("--start-timeout", type=_positive, default=60.0, metavar="SECONDS")
    _pacing(world)
    zconfig.add_arguments(world)
    world.set_defaults(handler=_cmd_world)

    for name, handler, what in (("agents", _cmd_agents, "an agent host (autopilots)"),
                                ("medium", _cmd_medium, "the communication medium"),
                                ("recorder", _cmd_recorder, "the MCAP recorder")):
        p = sub.add_parser(name, help=f"{what} alone")
        p.add_argument("--run-id", required=True)
        p.add_argument("--name", default=name, help=f"participant name, unique among {name} (default {name})")
        p.add_argument("--join-timeout", type=_positive, default=30.0, metavar="SECONDS")
        if name == "agents":
            p.add_argument("--share", type=_share, default=None, metavar="I/K",
                           help="fly share I of K of the fleet (UAVs with (id-1) %% K == I)")
        if name == "recorder":
            p.add_argument("--out", required=True, metavar="FILE", help="the .mcap file to write")
        zconfig.add_arguments(p)
        p.set_defaults(handler=handler)
    return top


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(asctime)s %(name)s %(levelname)s %(message)s",
                        stream=sys.stderr)
    try:
        return int(args.handler(args))
    except UtsimError as exc:
        print(f"utsim {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
