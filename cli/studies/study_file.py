"""The study file: TOML (read with tomllib), parsed once into a frozen Study; every error names file, line and key.

    [study]     name = "..."                    (default: the file's name without .toml)
    [scenario]  file = "x.xml"                  (relative to the study file's folder)
                or generator = "random"|"paper3"|"city" and its arguments (cli.studies.scenarios.GENERATORS)
    [factors]   NAME = [v1, v2, ...]            (cli.studies.factors.FACTORS; cases: their cartesian product)
    [run]       until_s = 60                    (optional: `utsim run --until`)
    [metrics]   columns = ["collided", ...]     (optional: the metric columns of results.csv; default all)

tomllib gives no positions for keys, so the line of a key is found by scanning the file's
text (`KeyLines`): a table header sets the table, a `key =` line names a key of it.
"""

from __future__ import annotations

import json
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cli.studies import values
from cli.studies.factors import FACTORS
from cli.studies.metrics import METRICS
from cli.studies.scenarios import GENERATORS, FileScenario, GeneratedScenario, StudyScenario
from cli.studies.values import FactorValue, ValueRejected
from utsim.errors import ScenarioError

TABLES = ("study", "scenario", "factors", "run", "metrics")


class StudyError(ScenarioError):
    """A study file that cannot be used: like a scenario file's error, it names the file, the line and what is wrong."""


@dataclass(frozen=True)
class Levels:
    """One factor of a study: its values, in the file's order, and the line that gave them."""

    name: str
    values: tuple[FactorValue, ...]
    line: int | None = None


@dataclass(frozen=True)
class Study:
    name: str
    path: str
    """The study file (in messages), or what made the study (`<sweep>`)."""
    scenario: StudyScenario
    factors: tuple[Levels, ...] = ()
    until_s: float | None = None
    metrics: tuple[str, ...] | None = None
    """The metric columns of results.csv, in this order (None: all, in the documented order)."""
    text: str | None = None
    """The study file's text (None: a study made in code; `to_toml` writes it)."""
    scenario_line: int | None = None
    """The line of [scenario]'s file or generator key."""

    @property
    def factor_names(self) -> tuple[str, ...]:
        return tuple(levels.name for levels in self.factors)

    def levels(self, name: str) -> Levels | None:
        return next((levels for levels in self.factors if levels.name == name), None)


class KeyLines:
    """The 1-based line of each `key =` of each table of a TOML text (the first, when a key repeats)."""

    _TABLE = re.compile(r"^\s*\[\s*([A-Za-z0-9_\-\"' .]+?)\s*\]")
    _KEY = re.compile(r"^\s*(\"[^\"]*\"|'[^']*'|[A-Za-z0-9_\-.]+)\s*=")

    def __init__(self, text: str) -> None:
        self.tables: dict[str, int] = {}
        self.keys: dict[tuple[str, str], int] = {}
        table = ""
        for number, line in enumerate(text.splitlines(), start=1):
            if found := self._TABLE.match(line):
                table = found.group(1).strip("\"'")
                self.tables.setdefault(table, number)
            elif found := self._KEY.match(line):
                key = found.group(1).strip("\"'")
                if table == "" and "." in key:  # a dotted key: factors.uavs = [...]
                    table, _, key = key.partition(".")
                    self.keys.setdefault((table, key), number)
                    table = ""
                else:
                    self.keys.setdefault((table, key), number)

    def line(self, table: str, key: str | None = None) -> int | None:
        """The key's line, else its table's header line (None: neither is found)."""
        if key is not None and (table, key) in self.keys:
            return self.keys[table, key]
        return self.tables.get(table)


def toml_value(value: object) -> str:
    """`value` (a string, a whole or real number, or a list of them) written as TOML."""
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a TOML basic string
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeError(f"not written as TOML: {value!r}")
    return repr(value)


class _Reader:
    """One study file being read: its path, its key lines and the errors that name them."""

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.lines = KeyLines(text)

    def error(self, table: str, key: str | None, what: str, *value: object) -> StudyError:
        """The error of `key` of `table` (and of its `value`, when one is given)."""
        where = f"[{table}] {key}" if key else f"[{table}]"
        where += f" = {toml_value_or_repr(value[0])}" if value else ""
        return StudyError(str(self.path), self.lines.line(table, key), f"{where}: {what}")

    def table(self, data: Mapping[str, Any], name: str, known: Sequence[str] | None = None) -> dict[str, Any]:
        table = data.get(name, {})
        if not isinstance(table, dict):
            raise self.error(name, None, f"must be a table ([{name}] and its keys), not a {type(table).__name__}")
        for key in table:
            if known is not None and key not in known:
                raise self.error(name, key, f"unknown key (known: {', '.join(known)})")
        return table

    def checked(self, table: str, key: str, value: object, check: Callable[[object], Any]) -> Any:
        try:
            return check(value)
        except ValueRejected as exc:
            raise self.error(table, key, str(exc), value) from None


def toml_value_or_repr(value: object) -> str:
    try:
        return toml_value(value)
    except TypeError:
        return repr(value)


def _not_toml(path: Path, text: str, exc: tomllib.TOMLDecodeError) -> StudyError:
    """tomllib's message ends with '(at line L, column C)' or '(at end of document)' (the last line); the key
    written on that line, if any, is named."""
    message = str(exc)
    found = re.search(r"\(at line (\d+), column \d+\)|\(at end of document\)", message)
    line = (int(found.group(1)) if found.group(1) else len(text.splitlines()) or None) if found else None
    what = message[:found.start()].strip() if found else message
    key = None
    if line is not None and line <= len(text.splitlines()):
        written = KeyLines._KEY.match(text.splitlines()[line - 1])
        key = written.group(1).strip("\"'") if written else None
    return StudyError(str(path), line, f"{key}: not valid TOML: {what}" if key else f"not valid TOML: {what}")


def read_study(path: str | Path) -> Study:
    """The study file at `path`, checked (StudyError names the file, the line and the key at fault)."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise StudyError(str(path), None, "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyError(str(path), None, f"cannot read it ({getattr(exc, 'strerror', None) or exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _not_toml(path, text, exc) from None
    reader = _Reader(path, text)
    for name in data:
        if name not in TABLES:
            raise reader.error(name, None, f"unknown table (known: {', '.join(f'[{t}]' for t in TABLES)})")
    about = reader.table(data, "study", ("name",))
    name = about.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise reader.error("study", "name", "must be a non-empty string")
    scenario_table = reader.table(data, "scenario")
    factors = _factors(reader, reader.table(data, "factors"), scenario_table)
    scenario, scenario_line = _scenario(reader, scenario_table, {levels.name for levels in factors})
    run = reader.table(data, "run", ("until_s",))
    until_s = reader.checked("run", "until_s", run["until_s"], values.positive) if "until_s" in run else None
    return Study(name=name, path=str(path), scenario=scenario, factors=factors, until_s=until_s,
                 metrics=_metrics(reader, reader.table(data, "metrics", ("columns",))), text=text,
                 scenario_line=scenario_line)


def _scenario(reader: _Reader, table: dict[str, Any], factor_names: set[str]) -> tuple[StudyScenario, int | None]:
    if ("file" in table) == ("generator" in table):
        generators = " or ".join(toml_value(g) for g in GENERATORS)
        raise reader.error("scenario", None, f"needs either file = \"scenario.xml\" or generator = {generators}, "
                                             f"not {'both' if 'file' in table else 'neither'}")
    if "file" in table:
        return _file_scenario(reader, table, factor_names), reader.lines.line("scenario", "file")
    generator = table["generator"]
    if generator not in GENERATORS:
        raise reader.error("scenario", "generator", f"unknown generator (known: {', '.join(GENERATORS)})",
                           generator)
    arguments = GENERATORS[generator].arguments
    given: dict[str, FactorValue | None] = {}
    for key, value in table.items():
        if key == "generator":
            continue
        if key not in arguments:
            raise reader.error("scenario", key, f"the {generator} generator has no such argument "
                                                f"(its arguments: {', '.join(arguments)})")
        if key in factor_names:
            raise reader.error("factors", key, f"is given in [scenario] too (line {reader.lines.line('scenario', key)})"
                                               ": give it in one place")
        given[key] = reader.checked("scenario", key, value, arguments[key].check)
    for key, argument in arguments.items():
        if key in given or key in factor_names:
            continue
        if argument.required:
            raise reader.error("scenario", "generator", f"the {generator} generator needs {key} "
                                                        "(in [scenario], or as a factor)")
        given[key] = argument.default
    for name in factor_names:
        if FACTORS[name].generator_argument and name not in arguments and FACTORS[name].scenario is None:
            raise reader.error("factors", name, f"the {generator} generator has no {name} argument "
                                                f"(its arguments: {', '.join(arguments)})")
    return GeneratedScenario(generator, given), reader.lines.line("scenario", "generator")


def _file_scenario(reader: _Reader, table: dict[str, Any], factor_names: set[str]) -> FileScenario:
    for key in table:
        if key != "file":
            raise reader.error("scenario", key, "a scenario file takes no generator arguments")
    given = table["file"]
    if not isinstance(given, str) or not given:
        raise reader.error("scenario", "file", "must be the scenario file's path (a string)")
    for name in sorted(factor_names):
        if FACTORS[name].scenario is None:
            raise reader.error("factors", name, "is an argument of a generator: a scenario file has none "
                                                "(not supported for a file scenario)")
    path = (reader.path.parent / given).resolve()
    if not path.is_file():
        raise reader.error("scenario", "file", f"{given!r}: no such file ({path})")
    try:
        return FileScenario.read(path)
    except ScenarioError as exc:
        if exc.line is not None:
            raise  # the scenario file's own line says more than the study's
        raise reader.error("scenario", "file", f"{given!r}: {exc.what}") from None
    except OSError as exc:
        raise reader.error("scenario", "file", f"{given!r}: cannot read it ({exc.strerror})") from None


def _factors(reader: _Reader, table: dict[str, Any], scenario_table: dict[str, Any]) -> tuple[Levels, ...]:
    out = []
    for name, given in table.items():
        if name not in FACTORS:
            raise reader.error("factors", name, f"unknown factor (known: {', '.join(FACTORS)})")
        if not isinstance(given, list):
            raise reader.error("factors", name, f"must be a list of values, e.g. {name} = "
                                                f"[{toml_value_or_repr(given)}]")
        if not given:
            raise reader.error("factors", name, "is an empty list: give it at least one value")
        checked = tuple(reader.checked("factors", name, value, FACTORS[name].value) for value in given)
        repeated = next((v for i, v in enumerate(checked) if v in checked[:i]), None)
        if repeated is not None:
            raise reader.error("factors", name, f"repeats {toml_value(repeated)}: each case would be run twice")
        out.append(Levels(name, checked, reader.lines.line("factors", name)))
    return tuple(out)


def _metrics(reader: _Reader, table: dict[str, Any]) -> tuple[str, ...] | None:
    if "columns" not in table:
        return None
    columns = table["columns"]
    if not isinstance(columns, list) or not columns or not all(isinstance(c, str) for c in columns):
        raise reader.error("metrics", "columns", "must be a non-empty list of metric names")
    for column in columns:
        if column not in METRICS:
            raise reader.error("metrics", "columns", f"unknown metric {column!r} (known: {', '.join(METRICS)})")
    return tuple(dict.fromkeys(columns))


def to_toml(study: Study) -> str:
    """A study file that reads back as `study` (what DIR/study.toml holds for a study made in code)."""
    out = ["[study]", f"name = {toml_value(study.name)}", "", "[scenario]"]
    if isinstance(study.scenario, FileScenario):
        out.append(f"file = {toml_value(str(study.scenario.path))}")
    else:
        out.append(f"generator = {toml_value(study.scenario.generator)}")
        out += [f"{k} = {toml_value(v)}" for k, v in study.scenario.arguments.items() if v is not None]
    out += ["", "[factors]", *(f"{levels.name} = {toml_value(list(levels.values))}" for levels in study.factors)]
    if study.until_s is not None:
        out += ["", "[run]", f"until_s = {toml_value(study.until_s)}"]
    if study.metrics is not None:
        out += ["", "[metrics]", f"columns = {toml_value(list(study.metrics))}"]
    return "\n".join(out) + "\n"
