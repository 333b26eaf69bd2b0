"""The install: a core that runs and records scenarios, extras for what only some commands need."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib

import pytest

from conftest import ROOT

HEAVY = ("matplotlib", "websockets", "foxglove-sdk", "cryptography", "psutil", "pytest", "mavsdk", "mavproxy",
         "selenium", "hypothesis", "opencv", "vtk")


def _name(requirement: str) -> str:
    return re.split(r"[<>=!~\[; ]", requirement, maxsplit=1)[0].lower()


def test_the_core_install_carries_no_extra_test_or_ground_control_package() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    core = {_name(r) for r in project["dependencies"]}
    assert not core & set(HEAVY), core & set(HEAVY)
    extras = project["optional-dependencies"]
    assert {_name(r) for r in extras["report"]} == {"matplotlib"}
    assert {_name(r) for r in extras["view"]} == {"websockets", "foxglove-sdk"}
    assert extras["all"] == ["utsim[report,view,secure,bench]"] and "utsim[all]" in extras["test"]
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
               f"from utsim.cli import main\nsys.exit(main({args!r}))")
    done = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert done.returncode == 2, done.stderr
    assert f"needs the {missing} package: pip install 'utsim[{extra}]'" in done.stderr
    assert "Traceback" not in done.stderr and not (ROOT / "x").exists()
