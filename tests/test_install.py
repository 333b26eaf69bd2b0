"""The install: a core that runs and records scenarios, extras for what only some commands need."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib

import pytest
from helpers.commands import ROOT

HEAVY = ("matplotlib", "websockets", "foxglove-sdk", "cryptography", "psutil", "pytest", "mavsdk", "mavproxy",
         "selenium", "hypothesis", "opencv", "vtk", "dask", "distributed")


def _name(requirement: str) -> str:
    return re.split(r"[<>=!~\[; ]", requirement, maxsplit=1)[0].lower()


def test_the_core_install_carries_no_extra_test_or_ground_control_package() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    core = {_name(r) for r in project["dependencies"]}
    assert not core & set(HEAVY), core & set(HEAVY)
    extras = project["optional-dependencies"]
    assert {_name(r) for r in extras["report"]} == {"matplotlib"}
    assert {_name(r) for r in extras["view"]} == {"websockets", "foxglove-sdk"}
    assert extras["all"] == ["utsim[report,view,secure,bench,cluster]"] and "utsim[all]" in extras["test"]
    assert {_name(r) for r in extras["cluster"]} == {"dask"}
    # make demo installs the core alone; make test everything
    makefile = (ROOT / "Makefile").read_text()
    assert re.search(r"^demo: \$\(CORE\)$", makefile, re.M)
    core_recipe = makefile.split("$(CORE): ", 1)[1].split("\n\n", 1)[0]
    assert "pip install --quiet -e .\n" in core_recipe


@pytest.mark.parametrize(("missing", "args", "extra"), [
    ("matplotlib", ["report", "runs/none", "--out", "x"], "report"),
    ("websockets", ["view", "--run-id", "x"], "view"),
    ("websockets", ["run", "scenarios/paper/basic.xml", "--out", "x", "--view", "8099"], "view"),
    ("psutil", ["bench", "--uavs", "3"], "bench"),
    ("cryptography", ["secure-config", "--out", "x", "--run-id", "r", "--hosts", "h"], "secure"),
])
def test_a_command_whose_extra_is_missing_names_the_extra_to_install(missing: str, args: list[str],
                                                                     extra: str) -> None:
    program = (f"import sys; sys.modules[{missing!r}] = None\n"  # as if the package were not installed
               f"from cli.main import main\nsys.exit(main({args!r}))")
    done = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert done.returncode == 2, done.stderr
    assert f"needs the {missing} package: pip install 'utsim[{extra}]'" in done.stderr
    assert "Traceback" not in done.stderr and not (ROOT / "x").exists()


def _commands(parser, path=()):  # type: ignore[no-untyped-def]
    import argparse

    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                yield from _commands(child, (*path, name))


def test_every_command_says_what_it_does_and_every_option_has_help() -> None:
    import argparse

    from cli.main import parser

    missing = []
    for path, command in _commands(parser()):
        if path and not command.description:
            missing.append(f"utsim {' '.join(path)}: no description")
        for action in command._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            if not action.help or action.help == argparse.SUPPRESS:
                missing.append(f"utsim {' '.join(path)} {'/'.join(action.option_strings) or action.dest}: no help")
    assert not missing, "\n".join(missing)


def test_version_and_a_misspelt_option_shows_its_commands_usage() -> None:
    done = subprocess.run([sys.executable, "-m", "utsim", "--version"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and re.fullmatch(r"utsim \d+\.\d+\.\d+\n", done.stdout)
    done = subprocess.run([sys.executable, "-m", "utsim", "generate", "paper3", "--uavs", "3", "--seeed", "2"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.startswith("usage: utsim generate paper3 ") and \
        "utsim generate paper3: error: unrecognized arguments: --seeed 2" in done.stderr
