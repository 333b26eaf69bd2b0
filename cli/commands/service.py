"""`utsim world`, `agents`, `medium`, `uspace`, `recorder` and `mavlink-bridge`: one service started by hand."""

from __future__ import annotations

import argparse

from cli import services
from cli.options import (
    Subcommands,
    avoid_option,
    expect,
    mavlink_options,
    pacing,
    positive,
    share,
    zstd_level_option,
)
from utsim import zconfig


def _cmd_world(args: argparse.Namespace) -> int:
    from world.service import main as world_main

    return world_main(services.world_config(args), zconfig.options_from_args(args))


def _cmd_agents(args: argparse.Namespace) -> int:
    from agents.host import main as agents_main

    return agents_main(services.agents_config(args), zconfig.options_from_args(args))


def _cmd_medium(args: argparse.Namespace) -> int:
    from medium.service import main as medium_main

    return medium_main(services.medium_config(args), zconfig.options_from_args(args))


def _cmd_uspace(args: argparse.Namespace) -> int:
    from uspace.service import main as uspace_main

    return uspace_main(services.uspace_config(args), zconfig.options_from_args(args))


def _cmd_recorder(args: argparse.Namespace) -> int:
    from recorder.service import main as recorder_main

    return recorder_main(services.recorder_config(args), zconfig.options_from_args(args))


def _cmd_mavlink_bridge(args: argparse.Namespace) -> int:
    from agents.mavlink.bridge import BridgeConfig
    from agents.mavlink.bridge import main as bridge_main

    config = BridgeConfig(run_id=args.run_id, udp_target=args.udp_target, select=args.sysids,
                          base_port=args.base_port, gcs_port=args.gcs_port)
    return bridge_main(config, zconfig.options_from_args(args))


def register(sub: Subcommands) -> None:
    """world, agents, medium, uspace, recorder, mavlink-bridge"""
    world = sub.add_parser("world", help="the world service alone")
    world.add_argument("scenario", help="UTSim scenario XML file")
    world.add_argument("--run-id", required=True, help="the run's id: the zenoh keys utsim/<RUN_ID>/... it uses")
    world.add_argument("--expect", type=expect, action="append", default=[], metavar="ROLE[:COUNT]",
                       help="wait for these participants before the first tick (repeatable)")
    world.add_argument("--start-timeout", type=positive, default=60.0, metavar="SECONDS",
                       help="wait this long for the --expect participants (default 60)")
    world.add_argument("--stats", default=None, metavar="FILE", help="write the tick loop's stage timing (JSON)")
    world.add_argument("--progress", default=None, metavar="FILE",
                       help="keep the run's progress in FILE (JSON: tick, sim_time_s, wall_s, uavs, done; every second)")
    pacing(world)
    zconfig.add_arguments(world)
    world.set_defaults(handler=_cmd_world)

    for name, handler, what in (("agents", _cmd_agents, "an agent host (autopilots)"),
                                ("medium", _cmd_medium, "the communication medium"),
                                ("uspace", _cmd_uspace, "the U-space service (flight authorisation, conformance, "
                                                        "constraints, network Remote ID)"),
                                ("recorder", _cmd_recorder, "the MCAP recorder")):
        p = sub.add_parser(name, help=f"{what} alone")
        p.add_argument("--run-id", required=True, help="the run's id: the zenoh keys utsim/<RUN_ID>/... it uses")
        p.add_argument("--name", default=name, help=f"participant name, unique among {name} (default {name})")
        p.add_argument("--join-timeout", type=positive, default=30.0, metavar="SECONDS",
                       help="give up when no world admits it within this long (default 30)")
        p.add_argument("--stats", default=None, metavar="FILE", help="write the tick loop's stage timing (JSON)")
        if name == "agents":
            p.add_argument("--share", type=share, default=None, metavar="I/K",
                           help="fly share I of K of the fleet (UAVs with (id-1) %% K == I)")
            mavlink_options(p)
            p.add_argument("--mavlink-ports-file", default=None, metavar="FILE",
                           help="write the MAVLink endpoints opened (JSON) to FILE")
            avoid_option(p)
        if name == "recorder":
            p.add_argument("--out", required=True, metavar="FILE", help="the .mcap file to write")
            zstd_level_option(p)
        zconfig.add_arguments(p)
        p.set_defaults(handler=handler)
    bridge = sub.add_parser("mavlink-bridge",
                            help="turn a run's MAVLink streams on zenoh into UDP endpoints on this machine")
    bridge.add_argument("--run-id", required=True, help="the run's id: the zenoh keys utsim/<RUN_ID>/... it uses")
    bridge.add_argument("--udp-target", default="127.0.0.1", metavar="HOST",
                        help="send vehicle i to HOST:14540+i and HOST:14550 (default 127.0.0.1)")
    bridge.add_argument("--base-port", type=int, default=14540, metavar="PORT",
                        help="vehicle i is sent to --udp-target:PORT+i (default 14540)")
    bridge.add_argument("--gcs-port", type=int, default=14550, metavar="PORT",
                        help="and to --udp-target:PORT (default 14550)")
    bridge.add_argument("--sysids", default="all", metavar="all|LIST",
                        help="MAVLink system ids to bridge (a vehicle's index + 1, unlike the 0-based vehicle "
                             "indexes of run --mavlink): all (default) or a comma-separated list / ranges A-B")
    zconfig.add_arguments(bridge)
    bridge.set_defaults(handler=_cmd_mavlink_bridge)
