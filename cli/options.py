"""What several commands share: argument types, option groups, output paths."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING

from utsim.errors import UtsimError

if TYPE_CHECKING:
    Subcommands = argparse._SubParsersAction[argparse.ArgumentParser]
    """The sub-command group a command module adds its parsers to."""
else:
    Subcommands = argparse._SubParsersAction

def expect(text: str) -> tuple[str, int]:
    role, _, count = text.partition(":")
    try:
        return role, int(count or 1)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected ROLE[:COUNT], got {text!r}") from None


def share(text: str) -> tuple[int, int]:
    index, _, count = text.partition("/")
    try:
        i, k = int(index), int(count)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected I/K (host I of K, 0-based), got {text!r}") from None
    if not 0 <= i < k:
        raise argparse.ArgumentTypeError(f"share {text!r}: need 0 <= I < K")
    return i, k


def whole(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def seed(text: str) -> int:
    value = whole(text)
    if not 0 <= value < 2**63:
        raise argparse.ArgumentTypeError(f"a seed is a whole number from 0 to 2^63 - 1, got {text}")
    return value


def positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be a number at least 0, got {text}")
    return value


def port(text: str) -> int:
    value = whole(text)
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"a UDP port is a whole number from 1 to 65535, got {text}")
    return value


def count(text: str) -> int:
    value = whole(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text}")
    return value


def int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated whole numbers, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected fleet sizes of at least 1, got {text!r}")
    return values


def name_list(text: str) -> list[str]:
    values = [v.strip() for v in text.split(",") if v.strip()]
    if not values:
        raise argparse.ArgumentTypeError("expected comma-separated algorithm names")
    return values


def zstd_level(text: str) -> int:
    from utsim.recording import zstd_level_problem

    level = int(text)
    problem = zstd_level_problem(level)
    if problem:
        raise argparse.ArgumentTypeError(problem)
    return level


def out_file(path: str, force: bool) -> Path:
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


def out_folder(path: str, what: str) -> Path:
    """A folder to write `what` into: a file there, or on the way to it, is an error, not a traceback."""
    out = Path(path)
    for place in (out, *out.parents):
        if place.exists() and not place.is_dir():
            raise UtsimError(f"--out {out}: {place} is a file; {what} are written into a folder")
    return out


def pacing(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=seed, default=None, help="random seed (default: the scenario's)")
    parser.add_argument("--control-period", type=float, default=None, metavar="SECONDS",
                        help="sim time between two exchanges of the services: a whole number of physics steps "
                             "(default: the scenario's <controlPeriod>, else 0.1 s)")
    parser.add_argument("--until", type=positive, default=None, metavar="SECONDS",
                        help="stop at this sim time (default: when every UAV is done)")
    parser.add_argument("--realtime", action="store_true", help="pace ticks to the wall clock")
    parser.add_argument("--speed", type=positive, default=None, metavar="X",
                        help="real-time pacing at X sim seconds per wall second (implies --realtime)")
    parser.add_argument("--pace", type=positive, default=None, metavar="X",
                        help="lockstep still, but no faster than X sim seconds per wall second: a run watched "
                             "at a human pace records what an unpaced one does")
    parser.add_argument("--timeout", type=positive, default=5.0, metavar="SECONDS",
                        help="declare a participant lost after this long without an answer (default 5)")


def avoid_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--avoid", default=None, metavar="NAME",
                        help="sense-and-avoid algorithm (entry point of group utsim.avoidance: none, tcas, mvp, ...) "
                             "instead of the scenario's <avoidance>")


def mavlink_options(parser: argparse.ArgumentParser) -> None:
    """MAVLink endpoint options of `utsim run` and `utsim agents` (see agents.mavlink)."""
    group = parser.add_argument_group("MAVLink endpoints (PX4 SITL ports)")
    group.add_argument("--mavlink", default="none", metavar="all|none|LIST",
                       help="vehicles that get a MAVLink endpoint: all, none (default), or comma-separated "
                            "0-based indexes, ranges A-B or UAV names")
    group.add_argument("--mavlink-target", default="127.0.0.1", metavar="HOST",
                       help="send to HOST:14540+i (MAVSDK, MAVProxy) and HOST:14550 (QGroundControl)")
    group.add_argument("--mavlink-base-port", type=port, default=14540, metavar="PORT",
                       help="client mode: vehicle i sends to --mavlink-target:PORT+i (default 14540, PX4 SITL's); "
                            "a second run on the machine takes other ports")
    group.add_argument("--mavlink-gcs-port", type=port, default=14550, metavar="PORT",
                       help="client mode: and every vehicle to --mavlink-target:PORT (default 14550, QGroundControl's)")
    group.add_argument("--mavlink-server", type=int, default=None, metavar="PORT",
                       help="server mode: vehicle i listens on PORT+i and answers whoever talks to it")
    group.add_argument("--mavlink-bind", default="0.0.0.0", metavar="ADDR",
                       help="local address of the vehicles' sockets (default 0.0.0.0)")
    group.add_argument("--mavlink-key", default=None, metavar="KEY",
                       help="MAVLink 2 signing: 64 hex digits, or a passphrase (SHA-256, as MAVProxy)")


def zstd_level_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--zstd-level", type=zstd_level, default=None, metavar="L",
                        help="the recording's zstd compression level, 1-22 (default 1, the fastest; "
                             "3 makes files about a fifth smaller and compresses 1.5-2.5 times slower)")
