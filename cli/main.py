"""The `utsim` command: `run` a scenario end to end, or start one service by hand.

Each service sub-command is a thin layer over that service's typed ``main(config, zenoh_options)``.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path

import zenoh

from cli import services
from cli.extras import require
from utsim import zconfig
from utsim.errors import EXIT_LISTENER_TAKEN, ListenerTaken, RunError, UtsimError
from utsim.service import EXIT_INTERRUPTED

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


def _whole(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def _seed(text: str) -> int:
    value = _whole(text)
    if not 0 <= value < 2**63:
        raise argparse.ArgumentTypeError(f"a seed is a whole number from 0 to 2^63 - 1, got {text}")
    return value


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _port(text: str) -> int:
    value = _whole(text)
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"a UDP port is a whole number from 1 to 65535, got {text}")
    return value


def _count(text: str) -> int:
    value = _whole(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text}")
    return value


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
    else:
        uav_type = BUILTIN if args.uav_size is None else sized(BUILTIN, args.uav_size)
        scenario = random_scenario(args.uavs, args.area, args.altitude, args.seed, args.cruise, args.period, uav_type)
    data = dumps(scenario)
    if args.out:
        out = _out_file(args.out, args.force)
        try:
            out.write_bytes(data)
        except OSError as exc:
            raise UtsimError(f"--out {out}: cannot write it ({exc.strerror})") from exc
        size = 2 * scenario.uavs[0].type.radius_m
        print(f"wrote {args.out}: {args.uavs} UAVs {size:g} m across in {args.area:g} m x {args.area:g} m "
              f"at {args.altitude:g} m", file=sys.stderr)
    else:
        sys.stdout.buffer.write(data)
    return 0


def _out_file(path: str, force: bool) -> Path:
    """A file to write, its folders made; an existing file only with `force`."""
    out = Path(path)
    if out.is_dir():
        raise UtsimError(f"--out {out}: is a folder; give the name of the file to write")
    if out.exists() and not force:
        raise UtsimError(f"--out {out}: the file exists; pass --force to replace it")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UtsimError(f"--out {out}: cannot make its folder {out.parent} ({exc.strerror})") from exc
    return out


def _out_folder(path: str, what: str) -> Path:
    """A folder to write `what` into: a file there, or on the way to it, is an error, not a traceback."""
    out = Path(path)
    for place in (out, *out.parents):
        if place.exists() and not place.is_dir():
            raise UtsimError(f"--out {out}: {place} is a file; {what} are written into a folder")
    return out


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


def _view_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("view", help="watch a run (or a replay) live in the browser, and in Foxglove")
    p.add_argument("--run-id", default=None, help="the run to watch (default: the one run found on the network)")
    p.add_argument("--host", default="127.0.0.1", help="address the page (and Foxglove) listen on")
    p.add_argument("--port", type=int, default=8080, help="web page port (default 8080; 0: any free port)")
    p.add_argument("--foxglove-port", type=int, default=None, metavar="PORT",
                   help="also serve the Foxglove WebSocket protocol on PORT (e.g. 8765)")
    p.add_argument("--rate", type=_positive, default=15.0, metavar="HZ",
                   help="updates per second to the page at most (default 15)")
    p.add_argument("--scenario", default=None, metavar="FILE",
                   help="read the scene from FILE instead of asking the run")
    p.add_argument("--join-timeout", type=_positive, default=60.0, metavar="SECONDS",
                   help="how long to look for the run and its scenario (default 60)")
    p.add_argument("--exit-on-end", action="store_true", help="stop when the run ends")
    zconfig.add_arguments(p)
    p.set_defaults(handler=_cmd_view)


def _mavlink_options(parser: argparse.ArgumentParser) -> None:
    """MAVLink endpoint options of `utsim run` and `utsim agents` (see agents.mavlink)."""
    group = parser.add_argument_group("MAVLink endpoints (PX4 SITL ports)")
    group.add_argument("--mavlink", default="none", metavar="all|none|LIST",
                       help="vehicles that get a MAVLink endpoint: all, none (default), or comma-separated "
                            "0-based indexes, ranges A-B or UAV names")
    group.add_argument("--mavlink-target", default="127.0.0.1", metavar="HOST",
                       help="send to HOST:14540+i (MAVSDK, MAVProxy) and HOST:14550 (QGroundControl)")
    group.add_argument("--mavlink-base-port", type=_port, default=14540, metavar="PORT",
                       help="client mode: vehicle i sends to --mavlink-target:PORT+i (default 14540, PX4 SITL's); "
                            "a second run on the machine takes other ports")
    group.add_argument("--mavlink-gcs-port", type=_port, default=14550, metavar="PORT",
                       help="client mode: and every vehicle to --mavlink-target:PORT (default 14550, QGroundControl's)")
    group.add_argument("--mavlink-server", type=int, default=None, metavar="PORT",
                       help="server mode: vehicle i listens on PORT+i and answers whoever talks to it")
    group.add_argument("--mavlink-bind", default="0.0.0.0", metavar="ADDR",
                       help="local address of the vehicles' sockets (default 0.0.0.0)")
    group.add_argument("--mavlink-key", default=None, metavar="KEY",
                       help="MAVLink 2 signing: 64 hex digits, or a passphrase (SHA-256, as MAVProxy)")


def _cmd_mavlink_bridge(args: argparse.Namespace) -> int:
    from agents.mavlink.bridge import BridgeConfig
    from agents.mavlink.bridge import main as bridge_main

    config = BridgeConfig(run_id=args.run_id, udp_target=args.udp_target, select=args.sysids,
                          base_port=args.base_port, gcs_port=args.gcs_port)
    return bridge_main(config, zconfig.options_from_args(args))


def _cmd_world(args: argparse.Namespace) -> int:
    from world.service import main as world_main

    return world_main(services.world_config(args), zconfig.options_from_args(args))


def _cmd_agents(args: argparse.Namespace) -> int:
    from agents.host import main as agents_main

    return agents_main(services.agents_config(args), zconfig.options_from_args(args))


def _cmd_medium(args: argparse.Namespace) -> int:
    from medium.service import main as medium_main

    return medium_main(services.medium_config(args), zconfig.options_from_args(args))


def _cmd_recorder(args: argparse.Namespace) -> int:
    from recorder.service import main as recorder_main

    return recorder_main(services.recorder_config(args), zconfig.options_from_args(args))


def _cmd_recover(args: argparse.Namespace) -> int:
    from recorder.recover import recover

    result = recover(args.recording, args.out)
    print(f"utsim recover: {result.messages} messages on {result.channels} channels, {result.attachments} "
          f"attachment(s), up to t={result.last_log_time_ns / 1e9:.2f} s -> {args.out}"
          + ("" if not result.source_complete else " (the source was complete)"), file=sys.stderr)
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from readers.replay import ReplayConfig
    from readers.replay import main as replay_main

    config = ReplayConfig(path=args.recording, speed=args.speed, start_s=args.start, end_s=args.end,
                          topics=tuple(args.topics), loop=args.loop, run_id=args.run_id,
                          expect_recorders=args.expect_recorders, start_timeout_s=args.start_timeout)
    shown = not args.quiet and sys.stderr.isatty()  # a progress line on a terminal, as every long command
    return replay_main(config, zconfig.options_from_args(args), progress=sys.stderr if shown else None)


def _cmd_logs(args: argparse.Namespace) -> int:
    from readers.logs import write_logs

    if args.trajectory_period < 0:
        raise UtsimError(f"--trajectory-period must not be negative, got {args.trajectory_period:g}")
    written = write_logs(args.recording, _out_folder(args.out, "logs"), args.trajectory_period)
    print(f"utsim logs: {len(written.counts)} logs (CSV and JSON Lines) in {args.out}", file=sys.stderr)
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    require("report")
    from readers.report import report

    figures = report(args.source, _out_folder(args.out, "the report's figures"))
    print(f"utsim report: {len(figures)} figures and index.html in {args.out}", file=sys.stderr)
    return 0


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
                                         addresses=addresses, world_endpoint=args.world_endpoint,
                                         authority=authority, sysids=sysids, access=not args.no_access_control)
    for name, path in written.items():
        print(f"{name}\t{path}")
    if addresses:  # a run across machines: a service without an address listens where no other machine reaches
        for name in (n for n in written if n not in addresses and n not in names(args.bridges)):
            print(f"utsim secure-config: warning: {name} has no --address: it listens on tls/127.0.0.1:0, "
                  "which only its own machine reaches", file=sys.stderr)
    return 0


def _secure(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("secure-config", help="write zenoh TLS, credential and access-control files for a run")
    p.add_argument("--out", required=True, metavar="DIR", help="directory for the authority and one folder per service (certificate, key, config)")
    p.add_argument("--run-id", required=True, help="the run's id: the zenoh keys utsim/<RUN_ID>/... it uses")
    p.add_argument("--hosts", required=True, metavar="A,B,...", help="agent host names (host i flies share i/K)")
    p.add_argument("--mediums", default="medium", metavar="NAMES", help="medium names (default medium)")
    p.add_argument("--recorders", default="recorder", metavar="NAMES", help="recorder names (default recorder)")
    p.add_argument("--bridges", default="", metavar="NAMES", help="mavlink-bridge names (default none)")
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


def _tools(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """The recording tools: recover, replay, logs, report."""
    p = sub.add_parser("recover", help="rewrite a cut recording into a complete, indexed MCAP file")
    p.add_argument("recording", metavar="BROKEN.mcap", help="a recording its recorder did not finish")
    p.add_argument("--out", required=True, metavar="FIXED.mcap", help="the recovered recording to write")
    p.set_defaults(handler=_cmd_recover)

    p = sub.add_parser("replay", help="republish a recording over zenoh on its original keys and timing")
    p.add_argument("recording", metavar="RUN.mcap", help="the recording to replay")
    p.add_argument("--speed", type=_positive, default=1.0, metavar="X", help="sim seconds per wall second (default 1)")
    p.add_argument("--start", type=float, default=None, metavar="T", help="from sim time T seconds")
    p.add_argument("--end", type=float, default=None, metavar="T", help="up to sim time T seconds")
    p.add_argument("--topics", action="append", default=[], metavar="GLOB",
                   help="only keys matching GLOB, e.g. 'world/*' (repeatable; default every UTSim key)")
    p.add_argument("--loop", action="store_true", help="start again at the end")
    p.add_argument("--run-id", default=None, help="run id of the replayed keys (default: the recorded one)")
    p.add_argument("--expect-recorders", type=int, default=0, metavar="N",
                   help="wait for N recorders to join before replaying")
    p.add_argument("--start-timeout", type=_positive, default=30.0, metavar="SECONDS",
                   help="wait this long for the expected recorders (default 30)")
    p.add_argument("--quiet", action="store_true", help="no progress line on stderr (there is none in a pipe either)")
    zconfig.add_arguments(p)
    p.set_defaults(handler=_cmd_replay)

    p = sub.add_parser("logs", help="the paper's logs (CSV and JSON Lines) derived from a recording")
    p.add_argument("recording", metavar="RUN.mcap", help="the recording to derive the logs from")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the logs (made if missing)")
    p.add_argument("--trajectory-period", type=float, default=1.0, metavar="SECONDS",
                   help="sim time between two rows of a UAV in trajectories.csv (default 1; 0: no trajectories)")
    p.set_defaults(handler=_cmd_logs)

    p = sub.add_parser("report", help="the paper's figures (PNG) and an index.html, from a run, a study or a sweep CSV")
    p.add_argument("source", metavar="RUN_OR_STUDY_DIR_OR_SWEEP_CSV",
                   help="a run's folder (or its run.mcap), a study's folder (utsim study run --out), or a sweep.csv")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the figures and index.html (made if missing)")
    p.set_defaults(handler=_cmd_report)


def _avoid_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--avoid", default=None, metavar="NAME",
                        help="sense-and-avoid algorithm (entry point of group utsim.avoidance: none, tcas, mvp, ...) "
                             "instead of the scenario's <avoidance>")


def _zstd_level(text: str) -> int:
    from utsim.recording import zstd_level_problem

    level = int(text)
    problem = zstd_level_problem(level)
    if problem:
        raise argparse.ArgumentTypeError(problem)
    return level


def _zstd_level_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--zstd-level", type=_zstd_level, default=None, metavar="L",
                        help="the recording's zstd compression level, 1-22 (default 1, the fastest; "
                             "3 makes files about a fifth smaller and compresses 1.5-2.5 times slower)")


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


def _int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated whole numbers, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected fleet sizes of at least 1, got {text!r}")
    return values


def _name_list(text: str) -> list[str]:
    values = [v.strip() for v in text.split(",") if v.strip()]
    if not values:
        raise argparse.ArgumentTypeError("expected comma-separated algorithm names")
    return values


def _sweep_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("sweep", help="the paper's third scenario for several fleet sizes, algorithms and seeds "
                                     "(one `utsim run` each) into sweep.csv")
    p.add_argument("--preset", choices=("random", "paper3"), default="random",
                   help="random: `utsim generate random`'s scenario (default); paper3: `utsim generate paper3`'s")
    p.add_argument("--uavs", type=_int_list, default=None, metavar="N1,N2,...",
                   help="fleet sizes (paper3's default: the paper's 20,40,...,1500)")
    p.add_argument("--uav-size", type=_positive, default=None, metavar="M",
                   help="the UAVs' size across (default: the preset's, 0.6 m or paper3's calibrated size)")
    p.add_argument("--avoid", type=_name_list, default=["none"], metavar="A1,A2,...",
                   help="sense-and-avoid algorithms (default none)")
    p.add_argument("--seeds", type=_count, default=1, metavar="K", help="seeds 1..K per fleet size (default 1)")
    p.add_argument("--jobs", type=_count, default=None, metavar="J",
                   help="runs at once (default: cores / 2, at least 1)")
    p.add_argument("--area", type=_positive, default=1000.0, metavar="M", help="side of the square (default 1000)")
    p.add_argument("--altitude", type=_positive, default=50.0, metavar="M",
                   help="flight altitude of the random preset (default 50)")
    p.add_argument("--until", type=_positive, default=None, metavar="SECONDS",
                   help="stop each run at this sim time (default: when every UAV is done)")
    p.add_argument("--out", required=True, metavar="DIR", help="sweep.csv and one folder per run")
    p.set_defaults(handler=_cmd_sweep)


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


def _study_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("study", help="many runs of one scenario family over factors (docs/studies.md)")
    kinds = p.add_subparsers(dest="kind", required=True)
    run = kinds.add_parser("run", help="run a study file's cases not finished yet, on this machine or a Dask "
                                       "cluster, into results.csv and summary.csv")
    run.add_argument("study", metavar="STUDY.toml", help="the study file")
    run.add_argument("--out", required=True, metavar="DIR",
                     help="results.csv, summary.csv, study.toml, study.json and one folder per case (cases/<id>)")
    run.add_argument("--jobs", type=_count, default=None, metavar="J",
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


def _pacing(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=_seed, default=None, help="random seed (default: the scenario's)")
    parser.add_argument("--control-period", type=float, default=None, metavar="SECONDS",
                        help="sim time between two exchanges of the services: a whole number of physics steps "
                             "(default: the scenario's <controlPeriod>, else 0.1 s)")
    parser.add_argument("--until", type=_positive, default=None, metavar="SECONDS",
                        help="stop at this sim time (default: when every UAV is done)")
    parser.add_argument("--realtime", action="store_true", help="pace ticks to the wall clock")
    parser.add_argument("--speed", type=_positive, default=None, metavar="X",
                        help="real-time pacing at X sim seconds per wall second (implies --realtime)")
    parser.add_argument("--pace", type=_positive, default=None, metavar="X",
                        help="lockstep still, but no faster than X sim seconds per wall second: a run watched "
                             "at a human pace records what an unpaced one does")
    parser.add_argument("--timeout", type=_positive, default=5.0, metavar="SECONDS",
                        help="declare a participant lost after this long without an answer (default 5)")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("utsim")
    except PackageNotFoundError:
        return "unknown (not installed)"


def _describe(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Each sub-command's --help starts with what the command does (its line in the list above it)."""
    for action in sub._choices_actions:
        command = sub.choices[action.dest]
        if command.description is None:
            command.description = action.help
        for nested in command._subparsers._group_actions if command._subparsers else ():
            if isinstance(nested, argparse._SubParsersAction):
                _describe(nested)


def _command_parser(top: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.ArgumentParser:
    """The parser of the (sub-)sub-command `args` was parsed by."""
    found = top
    for dest in ("command", "kind"):
        actions = [a for a in (found._subparsers._group_actions if found._subparsers else ())
                   if isinstance(a, argparse._SubParsersAction)]
        name = getattr(args, dest, None)
        if not actions or name not in actions[0].choices:
            break
        found = actions[0].choices[name]
    return found


def parse(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """The command line; a misspelt option is reported with the usage of the command it was given to."""
    top = parser()
    args, unknown = top.parse_known_args(argv)
    if unknown:
        _command_parser(top, args).error(f"unrecognized arguments: {' '.join(unknown)}")
    if getattr(args, "pace", None) is not None and (args.realtime or args.speed is not None):
        _command_parser(top, args).error("--pace paces a lockstep run: give it without --realtime and --speed")
    return args


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="utsim", description="UAV air-traffic co-simulator")
    top.add_argument("--version", action="version", version=f"utsim {_version()}")
    top.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"),
                     help="what the command and the services it starts log (default INFO)")
    sub = top.add_subparsers(dest="command", required=True)

    bench = sub.add_parser("bench", help="measure the full pipeline on a generated fleet (JSON on the last line)")
    bench.add_argument("--uavs", type=_count, default=None, metavar="N", help="a generated fleet of N UAVs")
    bench.add_argument("--scenario", default=None, metavar="FILE", help="or this scenario, run to its end")
    bench.add_argument("--duration", type=_positive, default=None, metavar="SIM_SECONDS",
                       help="sim time to run (default: 20 s of a generated fleet, a scenario to its end)")
    bench.add_argument("--control-period", type=float, default=None, metavar="SECONDS",
                       help="the control period (default: the scenario's, 0.1 s)")
    bench.add_argument("--area", type=_positive, default=None, metavar="M",
                       help="side of the square (default: the paper's density, 1,500 UAVs per km2)")
    bench.add_argument("--agent-hosts", type=_count, default=1, metavar="K",
                       help="agent host processes sharing the fleet (default 1)")
    bench.add_argument("--seed", type=_seed, default=1, help="the generated fleet's seed (default 1)")
    bench.add_argument("--out", default=None, metavar="DIR",
                       help="keep the run here, replacing an earlier one (default: a temporary folder)")
    bench.set_defaults(handler=_cmd_bench)

    check = sub.add_parser("check", help="validate a scenario without running it and describe it")
    check.add_argument("scenario", help="UTSim scenario XML file")
    check.set_defaults(handler=_cmd_check)

    generate = sub.add_parser("generate", help="write a generated scenario")
    kinds = generate.add_subparsers(dest="kind", required=True)
    rand = kinds.add_parser("random", help="the paper's third scenario: N UAVs, random start and target, "
                                           "one altitude, no avoidance")
    rand.add_argument("--uavs", type=_count, required=True, metavar="N", help="how many UAVs")
    rand.add_argument("--area", type=_positive, default=1000.0, metavar="M", help="side of the square (default 1000)")
    rand.add_argument("--altitude", type=_positive, default=50.0, metavar="M", help="flight altitude (default 50)")
    rand.add_argument("--seed", type=_seed, default=0, help="random starts and targets from this seed (default 0)")
    rand.add_argument("--cruise", type=_positive, default=5.0, metavar="MPS", help="cruise speed (default 5)")
    rand.add_argument("--period", type=_positive, default=1.0, metavar="S",
                      help="periodic message period (default 1)")
    rand.add_argument("--uav-size", type=_positive, default=None, metavar="M",
                      help="the UAVs' size across, their collision sphere's diameter (default: basicDrone's 0.6)")
    paper3 = kinds.add_parser("paper3", help="the paper's third scenario as published: N UAVs in 1 km x 1 km at 50 m, "
                                             "5 m/s, the UAV size calibrated to the paper's collisions")
    paper3.add_argument("--uavs", type=_count, required=True, metavar="N", help="how many UAVs")
    paper3.add_argument("--seed", type=_seed, default=0, help="random starts and targets from this seed (default 0)")
    paper3.add_argument("--uav-size", type=_positive, default=None, metavar="M",
                        help="the UAVs' size across (default: the size calibrated in docs/paper3.md)")
    for kind in (rand, paper3):
        kind.add_argument("--out", default=None, metavar="FILE",
                          help="output file, its folders made (default: standard output)")
        kind.add_argument("--force", action="store_true", help="replace --out if it exists")
        kind.set_defaults(handler=_cmd_generate)

    run = sub.add_parser("run", help="run a scenario: world, medium, agents and recorder on this machine")
    run.add_argument("scenario", help="UTSim scenario XML file")
    run.add_argument("--out", required=True, metavar="DIR", help="directory for run.mcap, summary.json, logs/")
    run.add_argument("--force", action="store_true",
                     help="replace an earlier run in --out (its run.mcap, summary.json, logs/, utsim-logs/, report/)")
    run.add_argument("--run-id", default=None, help="zenoh run id (default: derived from the scenario name)")
    run.add_argument("--agent-hosts", type=_count, default=1, metavar="K",
                     help="agent host processes sharing the fleet (default 1)")
    _pacing(run)
    _avoid_option(run)
    run.add_argument("--view", type=int, nargs="?", const=8080, default=None, metavar="PORT",
                     help="also serve the live view on http://127.0.0.1:PORT/ (default port 8080); on a terminal "
                          "it stays up after the run, showing its end, until Ctrl-C")
    run.add_argument("--foxglove-port", type=int, default=None, metavar="PORT",
                     help="also serve Foxglove live on ws://127.0.0.1:PORT (starts the view)")
    _mavlink_options(run)
    _zstd_level_option(run)
    run.set_defaults(handler=_cmd_run)
    _view_parser(sub)

    world = sub.add_parser("world", help="the world service alone")
    world.add_argument("scenario", help="UTSim scenario XML file")
    world.add_argument("--run-id", required=True, help="the run's id: the zenoh keys utsim/<RUN_ID>/... it uses")
    world.add_argument("--expect", type=_expect, action="append", default=[], metavar="ROLE[:COUNT]",
                       help="wait for these participants before the first tick (repeatable)")
    world.add_argument("--start-timeout", type=_positive, default=60.0, metavar="SECONDS",
                       help="wait this long for the --expect participants (default 60)")
    world.add_argument("--stats", default=None, metavar="FILE", help="write the tick loop's stage timing (JSON)")
    world.add_argument("--progress", default=None, metavar="FILE",
                       help="keep the run's progress in FILE (JSON: tick, sim_time_s, wall_s, uavs, done; every second)")
    _pacing(world)
    zconfig.add_arguments(world)
    world.set_defaults(handler=_cmd_world)

    for name, handler, what in (("agents", _cmd_agents, "an agent host (autopilots)"),
                                ("medium", _cmd_medium, "the communication medium"),
                                ("recorder", _cmd_recorder, "the MCAP recorder")):
        p = sub.add_parser(name, help=f"{what} alone")
        p.add_argument("--run-id", required=True, help="the run's id: the zenoh keys utsim/<RUN_ID>/... it uses")
        p.add_argument("--name", default=name, help=f"participant name, unique among {name} (default {name})")
        p.add_argument("--join-timeout", type=_positive, default=30.0, metavar="SECONDS",
                       help="give up when no world admits it within this long (default 30)")
        p.add_argument("--stats", default=None, metavar="FILE", help="write the tick loop's stage timing (JSON)")
        if name == "agents":
            p.add_argument("--share", type=_share, default=None, metavar="I/K",
                           help="fly share I of K of the fleet (UAVs with (id-1) %% K == I)")
            _mavlink_options(p)
            p.add_argument("--mavlink-ports-file", default=None, metavar="FILE",
                           help="write the MAVLink endpoints opened (JSON) to FILE")
            _avoid_option(p)
        if name == "recorder":
            p.add_argument("--out", required=True, metavar="FILE", help="the .mcap file to write")
            _zstd_level_option(p)
        zconfig.add_arguments(p)
        p.set_defaults(handler=handler)
    _tools(sub)
    _sweep_parser(sub)
    _study_parser(sub)
    _secure(sub)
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
    _describe(sub)
    return top


_ZENOH_LOG_LEVELS = {"DEBUG": "debug", "INFO": "warn", "WARNING": "warn", "ERROR": "error", "CRITICAL": "error"}
"""zenoh's log level for each of ours (zenoh's own info lines are its start-up chatter)."""


def main(argv: Sequence[str] | None = None) -> int:
    args = parse(argv)
    os.environ.setdefault("ZENOH_RUNTIME", zconfig.SERVICE_RUNTIME)  # before this process's first session
    logging.basicConfig(level=args.log_level, format="%(asctime)s %(name)s %(levelname)s %(message)s",
                        stream=sys.stderr)
    # zenoh's own log on stderr too (RUST_LOG overrides): refused TLS handshakes, failed authentication
    # and access-control denials are logged by zenoh alone
    if not sys.stderr.isatty():
        os.environ.setdefault("NO_COLOR", "1")  # plain text in log files
    zenoh.init_log_from_env_or(_ZENOH_LOG_LEVELS.get(args.log_level, "warn"))
    try:
        return int(args.handler(args))
    except ListenerTaken as exc:
        print(f"utsim {args.command}: {exc}", file=sys.stderr)
        return EXIT_LISTENER_TAKEN
    except UtsimError as exc:
        print(f"utsim {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
