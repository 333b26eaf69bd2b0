"""`utsim constraint` and `utsim remote-id`: ask a run's U-space service (docs/uspace.md)."""

from __future__ import annotations

import argparse
import json
import sys
import time

from cli.options import Subcommands, positive
from utsim import zconfig
from utsim.errors import UtsimError
from utsim.keys import Keys

ASK_TIMEOUT_S = 10.0
ASK_AGAIN_S = 1.0
"""How long one query waits for its answer before it is asked again."""


def _ask(args: argparse.Namespace, key: str, payload: bytes | None = None, parameters: str = "") -> str:
    """The service's one answer to a query on `key` (UtsimError: it refused, or nobody answered).

    The session connects to the endpoints given (the world's, usually) and learns the service's from them: until
    it has linked to the service a query reaches nobody, so it is asked again until `args.timeout`."""
    session = zconfig.open_session(zconfig.options_from_args(args))
    deadline = time.monotonic() + args.timeout
    try:
        selector = f"{key}?{parameters}" if parameters else key
        while time.monotonic() < deadline:
            for reply in session.get(selector, payload=payload, timeout=min(ASK_AGAIN_S, args.timeout)):
                if reply.ok is not None:
                    return reply.ok.payload.to_bytes().decode()
                why = reply.err.payload.to_bytes().decode() if reply.err is not None else "no reason given"
                raise UtsimError(f"the U-space service refused: {why}")
            time.sleep(0.2)
    finally:
        session.close()
    raise UtsimError(f"no U-space service answered on {key} within {args.timeout:g} s (is the run on, and is "
                     "--connect one of its services' endpoints?)")


def _numbers(text: str, count: int | None, what: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise UtsimError(f"{what} {text!r}: give numbers separated by commas") from None
    if count is not None and len(values) != count:
        raise UtsimError(f"{what} {text!r}: give {count} numbers")
    return values


def _cmd_constraint(args: argparse.Namespace) -> int:
    if args.withdraw:
        asked: dict[str, object] = {"withdraw": args.withdraw}
    else:
        if not args.name or (args.circle is None) == (args.polygon is None):
            raise UtsimError("give --name and one of --circle X,Z,RADIUS or --polygon X,Z;X,Z;... (or --withdraw)")
        asked = {"name": args.name, "kind": args.kind, "floor": args.floor, "ceiling": args.ceiling}
        if args.circle is not None:
            asked["circle"] = _numbers(args.circle, 3, "--circle")
        else:
            asked["polygon"] = [_numbers(corner, 2, "--polygon corner") for corner in args.polygon.split(";")]
        if args.until is not None:
            asked["until"] = args.until
    print(_ask(args, Keys(args.run_id).uspace_constrain(args.service), json.dumps(asked).encode()))
    return 0


def _cmd_remote_id(args: argparse.Namespace) -> int:
    area = ""
    if args.area:
        _numbers(args.area, 4, "--area")
        area = f"area={args.area}"
    flights = json.loads(_ask(args, Keys(args.run_id).uspace_remote_id(args.service), parameters=area))
    if args.json:
        print(json.dumps(flights))
        return 0
    for flight in flights:
        x, y, z = flight["position"]
        print(f"{flight['uas_id']}\tuav {flight['uav']}\tt={flight['time_s']:g} s\t({x:g}, {y:g}, {z:g})\t"
              f"operator {tuple(flight['operator'])}")
    print(f"{len(flights)} flights", file=sys.stderr)
    return 0


def register(sub: Subcommands) -> None:
    """constraint, remote-id"""
    constraint = sub.add_parser("constraint", help="push a no-fly (or restricted, keep-in) zone to a run's U-space "
                                                   "service, in force from its next tick, or withdraw one")
    constraint.add_argument("--name", help="the zone's name (not one of the scenario's)")
    constraint.add_argument("--kind", default="no-fly", choices=("no-fly", "restricted", "keep-in"),
                            help="what the zone is (default no-fly)")
    constraint.add_argument("--circle", metavar="X,Z,RADIUS", help="a circle, in the file's x and z (metres)")
    constraint.add_argument("--polygon", metavar="X,Z;X,Z;...", help="a polygon's corners, in the file's x and z")
    constraint.add_argument("--floor", type=float, default=0.0, metavar="M", help="its floor (default 0)")
    constraint.add_argument("--ceiling", type=positive, default=120.0, metavar="M", help="its ceiling (default 120)")
    constraint.add_argument("--until", type=positive, default=None, metavar="S",
                            help="in force until this sim time (default: until withdrawn)")
    constraint.add_argument("--withdraw", default=None, metavar="NAME", help="withdraw the constraint pushed as NAME")
    constraint.set_defaults(handler=_cmd_constraint)
    remote = sub.add_parser("remote-id", help="the network Remote ID of a run's flights, in an area")
    remote.add_argument("--area", default=None, metavar="X0,Z0,X1,Z1", help="a box in the file's x and z (default all)")
    remote.add_argument("--json", action="store_true", help="the records as one JSON list")
    remote.set_defaults(handler=_cmd_remote_id)
    for p in (constraint, remote):
        p.add_argument("--run-id", required=True, help="the run's id: the zenoh keys utsim/<RUN_ID>/... it uses")
        p.add_argument("--service", default="uspace", metavar="NAME", help="the U-space service's name (default uspace)")
        p.add_argument("--timeout", type=positive, default=ASK_TIMEOUT_S, metavar="SECONDS",
                       help=f"wait this long for its answer (default {ASK_TIMEOUT_S:g})")
        zconfig.add_arguments(p)
