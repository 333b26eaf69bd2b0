"""A study's scenario: a scenario file, or a generator and its arguments (``[scenario]`` of the study file).

A file scenario is loaded once; its identity in a case id is the SHA-256 of its bytes (files it
refers to, such as a catalogue or an algorithm's Python file, are not hashed). A generated one
is `utsim generate`'s generator called with its arguments, defaults filled in; its identity is
the generator's name and those arguments.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from cli.studies import values
from utsim.scenario import Scenario, loads
from utsim.scenario.catalogue import BUILTIN
from utsim.scenario.city import city_scenario
from utsim.scenario.generate import PAPER3_AREA_M, PAPER3_UAV_SIZE_M, paper3_scenario, random_scenario, sized


@dataclass(frozen=True)
class Argument:
    """One argument of a generator: how a value is checked, and its default (`required`: none)."""

    check: Callable[[object], values.FactorValue]
    default: values.FactorValue | None = None
    required: bool = False


@dataclass(frozen=True)
class Generator:
    make: Callable[[Mapping[str, Any]], Scenario]
    """The scenario of a full set of arguments (every argument of `arguments`, defaults filled in)."""
    arguments: Mapping[str, Argument]


def _random(args: Mapping[str, Any]) -> Scenario:
    size_m = args["uav_size_m"]
    uav_type = BUILTIN if size_m is None else sized(BUILTIN, float(size_m))
    return random_scenario(int(args["uavs"]), float(args["area_m"]), float(args["altitude_m"]), int(args["seed"]),
                           float(args["speed_mps"]), float(args["period_s"]), uav_type)


def _city(args: Mapping[str, Any]) -> Scenario:
    return city_scenario(int(args["uavs"]), int(args["seed"]), float(args["area_m"]), int(args["blocks"]),
                         float(args["departures_s"]), float(args["speed_mps"]))


def _paper3(args: Mapping[str, Any]) -> Scenario:
    return paper3_scenario(int(args["uavs"]), int(args["seed"]), float(args["uav_size_m"]), float(args["area_m"]))


GENERATORS: dict[str, Generator] = {
    "random": Generator(_random, {
        "uavs": Argument(values.count, required=True), "area_m": Argument(values.positive, 1000.0),
        "altitude_m": Argument(values.positive, 50.0), "seed": Argument(values.seed, 0),
        "speed_mps": Argument(values.positive, 5.0), "period_s": Argument(values.positive, 1.0),
        "uav_size_m": Argument(values.positive, None)}),
    "paper3": Generator(_paper3, {
        "uavs": Argument(values.count, required=True), "seed": Argument(values.seed, 0),
        "uav_size_m": Argument(values.positive, PAPER3_UAV_SIZE_M), "area_m": Argument(values.positive, PAPER3_AREA_M)}),
    "city": Generator(_city, {
        "uavs": Argument(values.count, required=True), "seed": Argument(values.seed, 0),
        "area_m": Argument(values.positive, 2000.0), "blocks": Argument(values.count, 8),
        "departures_s": Argument(values.non_negative, 600.0), "speed_mps": Argument(values.positive, 10.0)}),
}
"""`utsim generate random`, `paper3` and `city`, by name; `uav_size_m` of random: None is basicDrone's size; `uavs`
of city: its deliveries."""


@dataclass(frozen=True)
class FileScenario:
    path: Path
    """Resolved."""
    sha256: str
    scenario: Scenario = field(compare=False)

    @classmethod
    def read(cls, path: Path) -> FileScenario:
        """The file loaded (ScenarioError naming its line when it cannot be), its algorithm files made absolute
        so that the copy each case writes in its own folder still finds them."""
        data = path.read_bytes()
        scenario = loads(data, str(path), path.parent)
        for key in ("avoidance", "planner"):
            ref = getattr(scenario, key)
            if ref is not None and ref.file and not Path(ref.file).is_absolute():
                scenario = replace(scenario, **{key: replace(ref, file=str((path.parent / ref.file).resolve()))})
        return cls(path, hashlib.sha256(data).hexdigest(), scenario)

    def identity(self) -> dict[str, Any]:
        return {"file_sha256": self.sha256}

    def describe(self) -> str:
        return str(self.path)


@dataclass(frozen=True)
class GeneratedScenario:
    generator: str
    arguments: Mapping[str, values.FactorValue | None]
    """Every argument the study's factors do not give, checked, defaults filled in."""

    def identity(self) -> dict[str, Any]:
        return {"generator": self.generator, "arguments": dict(self.arguments)}

    def make(self, factor_arguments: Mapping[str, values.FactorValue]) -> Scenario:
        return GENERATORS[self.generator].make({**self.arguments, **factor_arguments})

    def describe(self) -> str:
        return f"generator {self.generator}"


StudyScenario = FileScenario | GeneratedScenario
