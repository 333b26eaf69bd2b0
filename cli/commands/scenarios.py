"""`utsim check` and `utsim generate`: a scenario validated and described, or generated."""

from __future__ import annotations

import argparse
import sys

from cli.options import (
    Subcommands,
    count,
    non_negative,
    out_file,
    positive,
    seed,
)
from utsim.errors import UtsimError

CHECK_WARNINGS_SHOWN = 20


def _cmd_check(args: argparse.Namespace) -> int:
    from utsim.scenario import load
    from utsim.scenario.airspace import plan_warnings
    from utsim.scenario.estimate import describe
    from world.starts import start_warnings

    scenario = load(args.scenario)
    print(describe(scenario))
    warnings = start_warnings(scenario) + plan_warnings(scenario)
    for line in warnings[:CHECK_WARNINGS_SHOWN]:
        print(f"warning: {args.scenario}: {line}", file=sys.stderr)
    if len(warnings) > CHECK_WARNINGS_SHOWN:
        print(f"warning: {args.scenario}: and {len(warnings) - CHECK_WARNINGS_SHOWN} more", file=sys.stderr)
    return 0


def _cmd_generate(args: argparse.Namespace) -> int:
    from utsim.scenario import dumps
    from utsim.scenario.catalogue import BUILTIN
    from utsim.scenario.generate import PAPER3_UAV_SIZE_M, paper3_scenario, random_scenario, sized

    if args.kind == "paper3":
        scenario = paper3_scenario(args.uavs, args.seed, args.uav_size or PAPER3_UAV_SIZE_M)
        args.area, args.altitude = 1000.0, 50.0
    elif args.kind == "city":
        from utsim.scenario.city import city_scenario

        scenario = city_scenario(args.uavs, args.seed, args.area, args.blocks, args.departures, args.cruise)
    else:
        uav_type = BUILTIN if args.uav_size is None else sized(BUILTIN, args.uav_size)
        scenario = random_scenario(args.uavs, args.area, args.altitude, args.seed, args.cruise, args.period, uav_type)
    data = dumps(scenario)
    if args.out:
        out = out_file(args.out, args.force)
        try:
            out.write_bytes(data)
        except OSError as exc:
            raise UtsimError(f"--out {out}: cannot write it ({exc.strerror})") from exc
        size = 2 * scenario.uavs[0].type.radius_m
        where = f"at {args.altitude:g} m" if args.kind != "city" else \
            f"leaving over {args.departures:g} s, {len(scenario.objects)} buildings"
        print(f"wrote {args.out}: {args.uavs} UAVs {size:g} m across in {args.area:g} m x {args.area:g} m {where}",
              file=sys.stderr)
    else:
        sys.stdout.buffer.write(data)
    return 0


def register(sub: Subcommands) -> None:
    """check, generate"""
    check = sub.add_parser("check", help="validate a scenario without running it and describe it")
    check.add_argument("scenario", help="UTSim scenario XML file")
    check.set_defaults(handler=_cmd_check)

    generate = sub.add_parser("generate", help="write a generated scenario")
    kinds = generate.add_subparsers(dest="kind", required=True)
    rand = kinds.add_parser("random", help="the paper's third scenario: N UAVs, random start and target, "
                                           "one altitude, no avoidance")
    rand.add_argument("--uavs", type=count, required=True, metavar="N", help="how many UAVs")
    rand.add_argument("--area", type=positive, default=1000.0, metavar="M", help="side of the square (default 1000)")
    rand.add_argument("--altitude", type=positive, default=50.0, metavar="M", help="flight altitude (default 50)")
    rand.add_argument("--seed", type=seed, default=0, help="random starts and targets from this seed (default 0)")
    rand.add_argument("--cruise", type=positive, default=5.0, metavar="MPS", help="cruise speed (default 5)")
    rand.add_argument("--period", type=positive, default=1.0, metavar="S",
                      help="periodic message period (default 1)")
    rand.add_argument("--uav-size", type=positive, default=None, metavar="M",
                      help="the UAVs' size across, their collision sphere's diameter (default: basicDrone's 0.6)")
    paper3 = kinds.add_parser("paper3", help="the paper's third scenario as published: N UAVs in 1 km x 1 km at 50 m, "
                                             "5 m/s, the UAV size calibrated to the paper's collisions")
    paper3.add_argument("--uavs", type=count, required=True, metavar="N", help="how many UAVs")
    paper3.add_argument("--seed", type=seed, default=0, help="random starts and targets from this seed (default 0)")
    paper3.add_argument("--uav-size", type=positive, default=None, metavar="M",
                        help="the UAVs' size across (default: the size calibrated in docs/paper3.md)")
    city = kinds.add_parser("city", help="deliveries in a city under U-space: buildings, no-fly zones around a "
                                         "hospital and an airport, altitude layers, corridors, 4 depots "
                                         "(scenarios/uspace/)")
    city.add_argument("--uavs", type=count, required=True, metavar="N", help="how many deliveries (one UAV each)")
    city.add_argument("--seed", type=seed, default=0, help="buildings, departures and destinations (default 0)")
    city.add_argument("--area", type=positive, default=2000.0, metavar="M", help="side of the city (default 2000)")
    city.add_argument("--blocks", type=count, default=8, metavar="N", help="N x N city blocks (default 8)")
    city.add_argument("--departures", type=non_negative, default=600.0, metavar="S",
                      help="departures spread over this long (default 600)")
    city.add_argument("--cruise", type=positive, default=10.0, metavar="MPS", help="cruise speed (default 10)")
    for kind in (rand, paper3, city):
        kind.add_argument("--out", default=None, metavar="FILE",
                          help="output file, its folders made (default: standard output)")
        kind.add_argument("--force", action="store_true", help="replace --out if it exists")
        kind.set_defaults(handler=_cmd_generate)
