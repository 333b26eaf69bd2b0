"""UTSim actions (the `cmdList` strings), parsed once into typed records.

=====================  ======================================================
``setSpeed V``         cruise speed for later moves, metres per second
``move xX yY zZ``      go to a point (file coordinates: y is up)
``takeoff ALT``        climb vertically to ALT metres above the ground
``land``               descend vertically to the ground
``wait S``             hold position for S seconds
``powerOn``            start the motors
``powerOff``           stop the motors (in the air: the UAV falls)
``gotoStation NAME``   fly to a named station (at cruise altitude, then land)
``setAltitude ALT``    change the altitude of the current/next leg, metres
``setHeading DEG``     fly on along a compass heading (0 north, 90 east)
``recharge``           at a station: battery back to full over its charge time
``refuel``             at a station: fuel back to full
=====================  ======================================================

``goto X Y Z`` (positional, file coordinates) is an alias of ``move``. A UAV starts
powered, unless its list switches it on with ``powerOn`` before its first flight command
(so ``wait 30``, ``powerOn``, ``takeoff 20`` keeps it off, and silent, for 30 s).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from utsim.errors import ScenarioError
from utsim.scenario.frames import unity_to_world
from utsim.scenario.values import Source, Vec, coordinate_problem


@dataclass(frozen=True)
class Action:
    text: str
    source: Source = field(compare=False)


@dataclass(frozen=True)
class SetSpeed(Action):
    speed_mps: float


@dataclass(frozen=True)
class Move(Action):
    target: Vec
    """World frame, metres."""


@dataclass(frozen=True)
class TakeOff(Action):
    altitude_m: float


@dataclass(frozen=True)
class Land(Action):
    pass


@dataclass(frozen=True)
class Wait(Action):
    seconds: float


@dataclass(frozen=True)
class PowerOn(Action):
    pass


@dataclass(frozen=True)
class PowerOff(Action):
    pass


@dataclass(frozen=True)
class GotoStation(Action):
    station: str


@dataclass(frozen=True)
class SetAltitude(Action):
    altitude_m: float
    """World z, metres above the ground."""


@dataclass(frozen=True)
class SetHeading(Action):
    heading_deg: float
    """Compass heading in the world frame: 0 north (+y), 90 east (+x)."""


@dataclass(frozen=True)
class Recharge(Action):
    pass


@dataclass(frozen=True)
class Refuel(Action):
    pass


_AXIS = re.compile(r"^([xyz])(.+)$", re.IGNORECASE)


def _number(text: str, source: Source, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ScenarioError(source.path, source.line, f"{what}: expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise ScenarioError(source.path, source.line, f"{what}: expected a finite number, got {text!r}")
    return value


def _one_number(args: list[str], text: str, source: Source, minimum: float) -> float:
    if len(args) != 1:
        raise ScenarioError(source.path, source.line, f"{text!r}: expected one number")
    value = _number(args[0], source, text)
    if value < minimum:
        raise ScenarioError(source.path, source.line, f"{text!r}: must be at least {minimum}")
    return value


def _no_args(args: list[str], text: str, source: Source) -> None:
    if args:
        raise ScenarioError(source.path, source.line, f"{text!r}: takes no arguments")


def _coordinate(text: str, source: Source, what: str) -> float:
    value = _number(text, source, what)
    problem = coordinate_problem(value, what)
    if problem:
        raise ScenarioError(source.path, source.line, problem)
    return value


def _move(args: list[str], text: str, source: Source) -> Move:
    if len(args) == 3 and not any(_AXIS.match(a) for a in args):
        x, y, z = (_coordinate(a, source, text) for a in args)
        return Move(text, source, unity_to_world((x, y, z)))
    coords: dict[str, float] = {}
    for arg in args:
        match = _AXIS.match(arg)
        if not match:
            raise ScenarioError(source.path, source.line, f"{text!r}: expected x<num> y<num> z<num>, got {arg!r}")
        axis = match.group(1).lower()
        if axis in coords:
            raise ScenarioError(source.path, source.line, f"{text!r}: {axis} given twice")
        coords[axis] = _coordinate(match.group(2), source, f"{text!r} {axis}")
    missing = [a for a in "xyz" if a not in coords]
    if missing:
        raise ScenarioError(source.path, source.line, f"{text!r}: missing {', '.join(missing)}")
    return Move(text, source, unity_to_world((coords["x"], coords["y"], coords["z"])))


def parse_action(text: str, source: Source) -> Action:
    """One `cmdList` string into its action; raises ScenarioError naming the line."""
    words = text.split()
    if not words:
        raise ScenarioError(source.path, source.line, "empty command")
    verb, args = words[0].lower(), words[1:]
    match verb:
        case "setspeed":
            return SetSpeed(text, source, _one_number(args, text, source, 0.0))
        case "move" | "goto":
            return _move(args, text, source)
        case "takeoff":
            return TakeOff(text, source, _one_number(args, text, source, 0.0))
        case "land":
            _no_args(args, text, source)
            return Land(text, source)
        case "wait":
            return Wait(text, source, _one_number(args, text, source, 0.0))
        case "poweron":
            _no_args(args, text, source)
            return PowerOn(text, source)
        case "poweroff":
            _no_args(args, text, source)
            return PowerOff(text, source)
        case "gotostation":
            if len(args) != 1:
                raise ScenarioError(source.path, source.line, f"{text!r}: expected one station name")
            return GotoStation(text, source, args[0])
        case "setaltitude":
            return SetAltitude(text, source, _one_number(args, text, source, 0.0))
        case "setheading":
            heading = _one_number(args, text, source, -360.0)
            if heading > 360.0:
                raise ScenarioError(source.path, source.line, f"{text!r}: heading must be within -360..360")
            return SetHeading(text, source, heading % 360.0)
        case "recharge":
            _no_args(args, text, source)
            return Recharge(text, source)
        case "refuel":
            _no_args(args, text, source)
            return Refuel(text, source)
    known = ("setSpeed, move (goto), takeoff, land, wait, powerOn, powerOff, gotoStation, setAltitude, "
             "setHeading, recharge, refuel")
    raise ScenarioError(source.path, source.line, f"unknown command {words[0]!r} (known: {known})")
