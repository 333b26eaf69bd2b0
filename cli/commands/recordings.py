"""`utsim recover`, `replay`, `logs` and `report`: the recording tools."""

from __future__ import annotations

import argparse
import sys

from cli.extras import require
from cli.options import (
    Subcommands,
    out_folder,
    positive,
)
from utsim import zconfig
from utsim.errors import UtsimError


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
    written = write_logs(args.recording, out_folder(args.out, "logs"), args.trajectory_period)
    print(f"utsim logs: {len(written.counts)} logs (CSV and JSON Lines) in {args.out}", file=sys.stderr)
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    require("report")
    from readers.report import report

    figures = report(args.source, out_folder(args.out, "the report's figures"))
    print(f"utsim report: {len(figures)} figures and index.html in {args.out}", file=sys.stderr)
    return 0


def register(sub: Subcommands) -> None:
    """recover, replay, logs, report"""
    p = sub.add_parser("recover", help="rewrite a cut recording into a complete, indexed MCAP file")
    p.add_argument("recording", metavar="BROKEN.mcap", help="a recording its recorder did not finish")
    p.add_argument("--out", required=True, metavar="FIXED.mcap", help="the recovered recording to write")
    p.set_defaults(handler=_cmd_recover)

    p = sub.add_parser("replay", help="republish a recording over zenoh on its original keys and timing")
    p.add_argument("recording", metavar="RUN.mcap", help="the recording to replay")
    p.add_argument("--speed", type=positive, default=1.0, metavar="X", help="sim seconds per wall second (default 1)")
    p.add_argument("--start", type=float, default=None, metavar="T", help="from sim time T seconds")
    p.add_argument("--end", type=float, default=None, metavar="T", help="up to sim time T seconds")
    p.add_argument("--topics", action="append", default=[], metavar="GLOB",
                   help="only keys matching GLOB, e.g. 'world/*' (repeatable; default every UTSim key)")
    p.add_argument("--loop", action="store_true", help="start again at the end")
    p.add_argument("--run-id", default=None, help="run id of the replayed keys (default: the recorded one)")
    p.add_argument("--expect-recorders", type=int, default=0, metavar="N",
                   help="wait for N recorders to join before replaying")
    p.add_argument("--start-timeout", type=positive, default=30.0, metavar="SECONDS",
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
