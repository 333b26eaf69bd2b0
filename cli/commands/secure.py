"""`utsim secure-config`: zenoh TLS, credential and access-control files for a run."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cli.extras import require
from cli.options import (
    Subcommands,
)
from utsim.errors import UtsimError


def _cmd_secure_config(args: argparse.Namespace) -> int:
    require("secure")
    from cli import security
    from utsim.scenario import load

    def names(text: str) -> list[str]:
        return [n for n in text.split(",") if n]

    addresses = {}
    for item in args.address:
        name, sep, address = item.partition("=")
        if not sep or not name or not address:
            raise UtsimError(f"--address expects NAME=ADDRESS, got {item!r}")
        addresses[name] = address
    hosts = names(args.hosts)
    sysids = None
    if args.scenario:
        sysids = security.fleet_split([u.id for u in load(args.scenario).uavs], hosts)
    authority = None
    if args.ca or args.ca_key:
        if not (args.ca and args.ca_key):
            raise UtsimError("--ca and --ca-key go together (the authority's certificate and private key)")
        authority = security.load_authority(Path(args.ca), Path(args.ca_key))
    written = security.write_run_configs(args.out, args.run_id, hosts, mediums=names(args.mediums),
                                         recorders=names(args.recorders), bridges=names(args.bridges),
                                         uspaces=names(args.uspaces), addresses=addresses,
                                         world_endpoint=args.world_endpoint, authority=authority, sysids=sysids, access=not args.no_access_control)
    for name, path in written.items():
        print(f"{name}\t{path}")
    if addresses:  # a run across machines: a service without an address listens where no other machine reaches
        for name in (n for n in written if n not in addresses and n not in names(args.bridges)):
            print(f"utsim secure-config: warning: {name} has no --address: it listens on tls/127.0.0.1:0, "
                  "which only its own machine reaches", file=sys.stderr)
    return 0


def register(sub: Subcommands) -> None:
    """secure-config"""
    p = sub.add_parser("secure-config", help="write zenoh TLS, credential and access-control files for a run")
    p.add_argument("--out", required=True, metavar="DIR", help="directory for the authority and one folder per service (certificate, key, config)")
    p.add_argument("--run-id", required=True, help="the run's id: the zenoh keys utsim/<RUN_ID>/... it uses")
    p.add_argument("--hosts", required=True, metavar="A,B,...", help="agent host names (host i flies share i/K)")
    p.add_argument("--mediums", default="medium", metavar="NAMES", help="medium names (default medium)")
    p.add_argument("--recorders", default="recorder", metavar="NAMES", help="recorder names (default recorder)")
    p.add_argument("--bridges", default="", metavar="NAMES", help="mavlink-bridge names (default none)")
    p.add_argument("--uspaces", default="", metavar="NAMES",
                   help="U-space service names, for a scenario with one (default none; its usual name: uspace)")
    p.add_argument("--address", action="append", default=[], metavar="NAME=ADDRESS",
                   help="address a service listens on, named in its certificate (default 127.0.0.1; repeatable)")
    p.add_argument("--world-endpoint", default=None, metavar="tls/HOST:PORT",
                   help="where the world listens and the others connect (default tls/<world address>:7447)")
    p.add_argument("--ca", default=None, metavar="CA.pem", help="reuse this certificate authority (with --ca-key)")
    p.add_argument("--ca-key", default=None, metavar="CA-KEY.pem",
                   help="the authority's private key, with --ca: sign this run's certificates with a kept authority")
    p.add_argument("--scenario", default=None, metavar="FILE",
                   help="limit each host's MAVLink keys to the vehicles it flies in this scenario")
    p.add_argument("--no-access-control", action="store_true", help="TLS and credentials only")
    p.set_defaults(handler=_cmd_secure_config)
