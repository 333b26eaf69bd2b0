"""The plan of a study: every case (a combination of the factors' values), its resolved parameters and its id.

A case's parameters are the study's scenario (its file's hash, or its generator and
arguments), the case's factor values, the run options and the code version; its id is the
first 12 hex digits of the SHA-256 of their canonical JSON (sorted keys, no spaces), so the
same case has the same id on every machine and in every plan, and a changed parameter or a
changed line of code gives another. The study's identity is the same hash of its sorted case
ids and its metric columns.

The code version is the installed version of utsim and the SHA-256 of the Python sources of
the packages a run goes through (CODE_PACKAGES), so an edited checkout, committed or not,
is another code version.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import itertools
import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from cli.studies.factors import FACTORS, SEPARATION_FACTORS, separation_problem
from cli.studies.scenarios import GENERATORS, FileScenario, GeneratedScenario
from cli.studies.study_file import Study, StudyError, toml_value
from cli.studies.values import FactorValue, ValueRejected
from utsim.errors import ScenarioError, UtsimError
from utsim.scenario import Scenario

CODE_PACKAGES = ("utsim", "world", "agents", "medium", "recorder", "readers", "cli")
"""The packages whose sources make a run's results (the viewer's do not)."""
ID_CHARS = 12


def canonical_json(value: object) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def digest(value: object) -> str:
    """The short id of a JSON value: the first ID_CHARS hex digits of the SHA-256 of its canonical JSON."""
    return hashlib.sha256(canonical_json(value).encode()).hexdigest()[:ID_CHARS]


@functools.cache
def code_version() -> dict[str, str]:
    """{"utsim": the installed version, "sources_sha256": the hash of CODE_PACKAGES' .py files (names and bytes)}."""
    try:
        installed = version("utsim")
    except PackageNotFoundError:
        installed = "unknown"
    sources = hashlib.sha256()
    for package in CODE_PACKAGES:
        spec = importlib.util.find_spec(package)
        for folder in (spec.submodule_search_locations or []) if spec else []:
            for path in sorted(Path(folder).rglob("*.py")):
                sources.update(f"{package}/{path.relative_to(folder).as_posix()}\0".encode())
                sources.update(path.read_bytes())
    return {"utsim": installed, "sources_sha256": sources.hexdigest()[:16]}


@dataclass(frozen=True)
class Case:
    index: int
    """Its place in the plan (the cartesian product of the factors, the first factor varying slowest)."""
    id: str
    values: tuple[tuple[str, FactorValue], ...]
    """Each factor's value, in the study's order."""
    parameters: Mapping[str, Any] = field(compare=False)
    """What the id hashes (written to the case's case.json)."""

    def value(self, name: str) -> FactorValue | None:
        return dict(self.values).get(name)

    def describe(self) -> str:
        return " ".join(f"{k}={toml_value(v)}" for k, v in self.values) or "the one case"


@dataclass(frozen=True)
class Plan:
    study: Study
    cases: tuple[Case, ...]
    code: Mapping[str, str]
    identity: str

    def scenario(self, case: Case) -> Scenario:
        return build(self.study, case.values)

    def run_options(self, case: Case) -> list[str]:
        """The `utsim run` options of the case beyond its scenario and folder."""
        options = [arg for name, value in case.values if (flag := FACTORS[name].run_option)
                   for arg in (flag, str(value))]
        if self.study.until_s is not None:
            options += ["--until", repr(self.study.until_s)]
        return options


def study_identity(case_ids: Sequence[str], metrics: Sequence[str] | None) -> str:
    return digest({"cases": sorted(case_ids), "metrics": list(metrics) if metrics is not None else "all"})


def plan(study: Study) -> Plan:
    """Every case of `study`, each scenario built once to check it (StudyError naming the factor's line)."""
    code = code_version()
    names = study.factor_names
    cases = []
    for index, combination in enumerate(itertools.product(*(levels.values for levels in study.factors))):
        values = tuple(zip(names, combination))
        build(study, values)
        parameters = {"scenario": study.scenario.identity(), "factors": dict(values),
                      "run": {"until_s": study.until_s}, "code": code}
        cases.append(Case(index, digest(parameters), values, parameters))
    return Plan(study, tuple(cases), code, study_identity([c.id for c in cases], study.metrics))


def _rejected(study: Study, name: str, value: FactorValue, problem: str) -> StudyError:
    levels = study.levels(name)
    return StudyError(study.path, levels.line if levels else None, f"[factors] {name} = {toml_value(value)}: {problem}")


def _generated(study: Study, scenario: GeneratedScenario, values: Sequence[tuple[str, FactorValue]]) -> Scenario:
    """The generator's scenario, its arguments those of [scenario] and the values of the generator factors."""
    arguments = GENERATORS[scenario.generator].arguments
    fed = {name: value for name, value in values if FACTORS[name].generator_argument and name in arguments}
    try:
        return scenario.make(fed)
    except UtsimError as exc:
        given = ", ".join(f"{k} = {toml_value(v)}" for k, v in fed.items())
        line = next((lv.line for lv in study.factors if lv.name in fed), study.scenario_line)
        where = f"[factors] {given}" if given else f"[scenario] generator = {toml_value(scenario.generator)}"
        why = re.sub(r"^--[a-z-]+ \S+: ", "", str(exc))  # its messages name `utsim generate`'s options
        raise StudyError(study.path, line, f"{where}: {why}") from None


def build(study: Study, values: Sequence[tuple[str, FactorValue]]) -> Scenario:
    """The case's scenario: the study's (a file's, or its generator's with the generator factors' values), then
    every factor that changes a scenario, in the study's order."""
    base = study.scenario
    scenario = base.scenario if isinstance(base, FileScenario) else _generated(study, base, values)
    for name, value in values:
        change = FACTORS[name].scenario
        if change is None:
            continue
        try:
            scenario = change(scenario, value)
        except (ValueRejected, ScenarioError) as exc:
            raise _rejected(study, name, value, str(exc)) from None
    problem = separation_problem(scenario)
    if problem:
        factor = next((n for n, _ in values if n in SEPARATION_FACTORS), None)
        if factor is None:
            raise StudyError(study.path, study.scenario_line, f"{base.describe()}: {problem}")
        raise _rejected(study, factor, dict(values)[factor], problem)
    return scenario
