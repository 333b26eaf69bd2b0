"""The `utsim` command: `run` a scenario end to end, or start one service by hand.

Each service sub-command is a thin layer over that service's typed ``main(config, zenoh_options)``.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence

import zenoh

from cli.commands import recordings, runs, scenarios, secure, service, studies, uspace
from cli.options import Subcommands
from utsim import zconfig
from utsim.errors import EXIT_LISTENER_TAKEN, ListenerTaken, UtsimError
from utsim.service import EXIT_INTERRUPTED

log = logging.getLogger("utsim")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("utsim")
    except PackageNotFoundError:
        return "unknown (not installed)"


def _describe(sub: Subcommands) -> None:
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
    for group in (scenarios, runs, service, recordings, studies, secure, uspace):
        group.register(sub)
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
