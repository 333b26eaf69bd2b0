"""Zenoh session configuration shared by every service.

Defaults suit one machine: peer mode, multicast scouting off, explicit endpoints.
A zenoh JSON5 configuration file (TLS, credentials, access control, mode, scouting) may
be given instead or in addition: what it sets stands, except that explicit --listen and
--connect endpoints replace its lists and an explicit --mode its mode.
"""

from __future__ import annotations

import argparse
import json
import random
import socket
from collections.abc import Sequence
from dataclasses import dataclass

import zenoh

from utsim.errors import ListenerTaken, UtsimError
from utsim.seal import SEALED_BYTES

SIM_TIME_BYTES = 8


@dataclass(frozen=True)
class ZenohOptions:
    """How a service reaches the zenoh network."""

    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    mode: str | None = None
    """peer or client; None: the configuration file's, else peer."""
    config_file: str | None = None

    def to_args(self) -> list[str]:
        """Command-line arguments that reproduce these options in a child process."""
        args: list[str] = []
        for endpoint in self.listen:
            args += ["--listen", endpoint]
        for endpoint in self.connect:
            args += ["--connect", endpoint]
        if self.mode:
            args += ["--mode", self.mode]
        if self.config_file:
            args += ["--zenoh-config", self.config_file]
        return args


def add_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("zenoh")
    group.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                       help="zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)")
    group.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                       help="zenoh endpoint to connect to, e.g. tcp/10.0.0.5:7447 (repeatable)")
    group.add_argument("--mode", choices=("peer", "client"), default=None,
                       help="zenoh session mode (default: the --zenoh-config file's, else peer)")
    group.add_argument("--zenoh-config", metavar="FILE", default=None,
                       help="zenoh JSON5 configuration file (TLS, credentials, access control)")


def options_from_args(args: argparse.Namespace) -> ZenohOptions:
    return ZenohOptions(listen=tuple(args.listen), connect=tuple(args.connect), mode=args.mode,
                        config_file=args.zenoh_config)


def make_config(options: ZenohOptions) -> zenoh.Config:
    try:
        config = zenoh.Config.from_file(options.config_file) if options.config_file else zenoh.Config()
        if options.mode or not options.config_file:
            config.insert_json5("mode", json.dumps(options.mode or "peer"))
        if not options.config_file:  # zenoh's default scouts by multicast: on one machine, explicit endpoints only
            config.insert_json5("scouting/multicast/enabled", "false")
        if options.listen:
            config.insert_json5("listen/endpoints", json.dumps(list(options.listen)))
        if options.connect:
            config.insert_json5("connect/endpoints", json.dumps(list(options.connect)))
        _check_protocols(config, options)
    except zenoh.ZError as exc:
        raise UtsimError(f"bad zenoh configuration: {exc}") from exc
    return config


def _check_protocols(config: zenoh.Config, options: ZenohOptions) -> None:
    """Explicit endpoints must use a link protocol the configuration allows (a TLS-only file needs tls/HOST:PORT)."""
    allowed = json.loads(config.get_json("transport/link/protocols"))
    if not allowed:
        return
    for endpoint in (*options.listen, *options.connect):
        protocol = endpoint.split("/", 1)[0]
        if protocol not in allowed:
            raise UtsimError(f"endpoint {endpoint!r} uses {protocol!r} but {options.config_file or 'the configuration'} "
                             f"allows only {allowed}: write it as {allowed[0]}/{endpoint.split('/', 1)[-1]}")


ONE_THREAD_RUNTIME = ("(app: (worker_threads: 1), rx: (handover: app), tx: (handover: app), "
                      "net: (handover: app), acc: (handover: app))")
"""zenoh's runtimes (receive, transmit, links, accept) on one thread per process.

A service's tick is a few samples in and out; by default zenoh spreads them over five
threads, and every hand-over between them is a wake-up. On one thread the 1,500-UAV
pipeline does about 30% fewer context switches and runs about 9% faster (2 cores).
The `utsim` command sets it for its process (zenoh reads it once, when it starts its
runtimes), unless ZENOH_RUNTIME is set in the environment already.
"""


def open_session(options: ZenohOptions) -> zenoh.Session:
    try:
        return zenoh.open(make_config(options))
    except zenoh.ZError as exc:
        if "Address already in use" in str(exc):
            raise ListenerTaken(f"a listen endpoint is taken ({', '.join(options.listen)}): {exc}") from exc
        raise UtsimError(f"cannot open zenoh session ({options.listen=}, {options.connect=}): {exc}") from exc


EPHEMERAL_PORTS = "/proc/sys/net/ipv4/ip_local_port_range"
LISTEN_PORTS_FROM = 10000


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago on `host`, below the kernel's ephemeral range.

    Outgoing connections (zenoh's among them) take their local ports from the ephemeral
    range, so a port below it cannot be taken by one between this pick and the listener's
    bind; another program picking ports at the same moment still can (see ListenerTaken).
    """
    try:
        with open(EPHEMERAL_PORTS) as ports:
            first_ephemeral = int(ports.read().split()[0])
    except (OSError, ValueError, IndexError):
        first_ephemeral = 32768
    for _ in range(64):
        port = random.randrange(LISTEN_PORTS_FROM, max(first_ephemeral, LISTEN_PORTS_FROM + 1))
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
            try:
                sock.bind((host, port))
            except OSError:
                continue
            return port
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])


def loopback_endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def sim_time_attachment(sim_time_ns: int) -> bytes:
    """Every UTSim sample carries its simulated time as an 8-byte little-endian attachment."""
    return int(sim_time_ns).to_bytes(SIM_TIME_BYTES, "little")


def read_sim_time(sample: zenoh.Sample) -> int | None:
    """The sim time a sample's attachment says (plain, or followed by a run's seal: utsim.seal); None if neither."""
    data = attachment_bytes(sample)
    if data is None or len(data) not in (SIM_TIME_BYTES, SEALED_BYTES):
        return None
    return int.from_bytes(data[:SIM_TIME_BYTES], "little")


def attachment_bytes(sample: zenoh.Sample) -> bytes | None:
    attachment = sample.attachment
    return None if attachment is None else attachment.to_bytes()


def publisher(session: zenoh.Session, key: str, type_name: str | None = None) -> zenoh.Publisher:
    """A reliable publisher that blocks rather than drops when a reader falls behind."""
    encoding = zenoh.Encoding(f"application/protobuf;{type_name}") if type_name else None
    return session.declare_publisher(key, encoding=encoding,
                                     congestion_control=zenoh.CongestionControl.BLOCK,
                                     reliability=zenoh.Reliability.RELIABLE)


def endpoints(values: Sequence[str]) -> tuple[str, ...]:
    return tuple(v for v in values if v)
