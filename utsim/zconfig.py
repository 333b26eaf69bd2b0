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
from collections.abc import Callable
from dataclasses import dataclass

import zenoh
import zenoh.ext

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
    lease_s: float | None = None
    """How long a silent link lives before zenoh closes it (None: the --zenoh-config file's, if it sets one,
    else LEASE_S); see `lease_for`."""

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
        if self.lease_s is not None:
            args += ["--lease", f"{self.lease_s:g}"]
        return args

    @property
    def link_lease_s(self) -> float:
        return LEASE_S if self.lease_s is None else self.lease_s


LINGER_STALL_S = 10.0
"""How long closing a TCP link with data unsent holds up a process's zenoh (its links close with a
10 s SO_LINGER: eclipse-zenoh/zenoh#1101): a link cut longer than its lease is closed that way."""
ZENOH_LEASE_MS = 10_000
"""zenoh's own default lease: a configuration file that leaves it gets LEASE_S instead."""
LEASE_S = 12.0
"""The link lease every service uses unless told (zenoh's own is 10 s): a link silent this long is
closed (and its liveliness tokens go). Longer than LINGER_STALL_S, so that while one link's close
holds a process up, its other links (to the services beside it) live on."""
LEASE_OVER_TIMEOUT_S = 5.0
"""How much longer than the answer timeout `lease_for`'s lease is: a link back just before the timeout
carries traffic again (within a second, `lease_for`) before its lease would close it."""
RECONNECT_S = 1.0
"""How often a closed link to a --connect endpoint is tried again (zenoh's default backs off to 4 s)."""


def lease_for(timeout_s: float) -> float:
    """The link lease for a run whose world waits `timeout_s` for an answer: longer than the timeout.

    A cut shorter than the lease keeps its link: TCP retransmits what was sent into it once
    the link is back, and nothing is lost or fetched again. Its retransmissions back off up
    to `net.ipv4.tcp_rto_max_ms` (Linux; 120 s unless set): with it at 1000 ms traffic
    resumes within a second of the link's return, so every cut that ends within the timeout
    resumes unchanged, whatever the timeout. A link cut longer than the lease is closed (a
    fresh one opened when it returns, what the old one lost fetched from the publishers'
    caches), and its close holds up both ends for LINGER_STALL_S: hence never under LEASE_S.
    """
    return max(LEASE_S, timeout_s + LEASE_OVER_TIMEOUT_S)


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
    group.add_argument("--lease", type=float, default=None, metavar="S",
                       help=f"seconds a silent link lives before it is closed and opened again (default "
                            f"{LEASE_S:g}; give every service of a run the same: `utsim run` gives --timeout "
                            f"plus {LEASE_OVER_TIMEOUT_S:g} s, at least the default)")


def options_from_args(args: argparse.Namespace) -> ZenohOptions:
    lease = getattr(args, "lease", None)
    if lease is not None and not 0.5 <= lease <= 3600:
        raise UtsimError(f"--lease {lease:g}: give a lease between 0.5 and 3600 seconds")
    return ZenohOptions(listen=tuple(args.listen), connect=tuple(args.connect), mode=args.mode,
                        config_file=args.zenoh_config, lease_s=lease)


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
        if options.lease_s is not None or json.loads(config.get_json("transport/link/tx/lease")) == ZENOH_LEASE_MS:
            config.insert_json5("transport/link/tx/lease", str(round(options.link_lease_s * 1000)))
        if json.loads(config.get_json("connect/retry")) is None:
            ms = round(RECONNECT_S * 1000)
            config.insert_json5("connect/retry", json.dumps(
                {"period_init_ms": ms // 4, "period_max_ms": ms, "period_increase_factor": 2}))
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


SERVICE_RUNTIME = ("(app: (worker_threads: 1), rx: (worker_threads: 2), tx: (handover: app), "
                   "net: (handover: app), acc: (handover: app))")
"""zenoh's runtimes per process: two threads receiving, one for the rest (transmit, links, accept).

A service's tick is a few samples in and out; by default zenoh spreads them over more
threads, and every hand-over between them is a wake-up. Receiving keeps two threads of its
own: zenoh closes a TCP link with a 10 s SO_LINGER, so closing a cut link (its lease
expired with data unsent) blocks the thread that closes it for 10 s; on a thread shared
with everything else, every other link of the process stalled with it (and closed in turn
when their lease was shorter), and a caching publisher's put waited for the receiving work
(50 ms per tick at 1,500 UAVs).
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


EVENT_CACHE = 4
"""Event batches a publisher keeps for readers that missed them: the last few ticks' (a lockstep stall
publishes none, a real-time run one per tick with events)."""
HEARTBEAT_S = 0.5
"""How often a caching publisher says its latest sequence number (so a reader finds what it missed last)."""


def publisher(session: zenoh.Session, key: str, type_name: str | None = None) -> zenoh.Publisher:
    """A reliable publisher that blocks rather than drops when a reader falls behind."""
    return session.declare_publisher(key, encoding=_encoding(type_name),
                                     congestion_control=zenoh.CongestionControl.BLOCK,
                                     reliability=zenoh.Reliability.RELIABLE)


def cached_publisher(session: zenoh.Session, key: str, type_name: str | None = None,
                     cache: int = 1) -> zenoh.ext.AdvancedPublisher:
    """A `publisher` that keeps its last `cache` samples for the readers (`subscriber`) that missed them.

    Samples published into a link that was then closed (a cut longer than the lease) are
    fetched again when a new link comes up, in order and each once.
    """
    return zenoh.ext.declare_advanced_publisher(
        session, key, encoding=_encoding(type_name), congestion_control=zenoh.CongestionControl.BLOCK,
        reliability=zenoh.Reliability.RELIABLE, cache=zenoh.ext.CacheConfig(cache),
        sample_miss_detection=zenoh.ext.MissDetectionConfig(heartbeat=HEARTBEAT_S, sporadic_heartbeat=None),
        publisher_detection=True)


def subscriber(session: zenoh.Session, key_expr: str,
               callback: Callable[[zenoh.Sample], None]) -> zenoh.ext.AdvancedSubscriber[None]:
    """A subscriber that gets again, from the caches of `cached_publisher`s, what a closed link lost, and
    the newest sample of a publisher it finds late (a link back after a cut)."""
    return zenoh.ext.declare_advanced_subscriber(
        session, key_expr, callback, history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=1),
        recovery=zenoh.ext.RecoveryConfig(heartbeat=True, periodic_queries=None))


def _encoding(type_name: str | None) -> zenoh.Encoding | None:
    return zenoh.Encoding(f"application/protobuf;{type_name}") if type_name else None
