"""The layers the folders show, enforced by reading every module's imports (also those inside functions).

    cli/                          the `utsim` command: may import everything below
    readers/                      offline readers of a recording: the contract only
    world/ agents/ medium/ recorder/ viewer/    the services: the contract and themselves
    utsim/                        the contract every service shares: nothing above it
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONTRACT = "utsim"
SERVICES = ("world", "agents", "medium", "recorder", "viewer")
READERS = "readers"
CLI = "cli"
FIRST_PARTY = (CONTRACT, *SERVICES, READERS, CLI)
ENTRY_POINTS = {Path("utsim/__main__.py")}
"""`python -m utsim`: run, never imported; it starts the command line."""


def allowed(package: str) -> set[str]:
    """The first-party packages a module of `package` may import."""
    if package == CLI:
        return set(FIRST_PARTY)
    return {CONTRACT, package}  # a service, the readers, the contract: itself and the contract


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, top-level package) of every absolute import in `path`."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name.split(".")[0]) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module.split(".")[0]))
    return out


def test_every_module_imports_only_its_own_layer_and_those_below() -> None:
    wrong = []
    for package in FIRST_PARTY:
        for path in sorted((ROOT / package).rglob("*.py")):
            relative = path.relative_to(ROOT)
            if relative in ENTRY_POINTS:
                continue
            for line, imported in imports(path):
                if imported in FIRST_PARTY and imported not in allowed(package):
                    wrong.append(f"{relative}:{line} imports {imported}")
    assert wrong == []


def test_the_layer_check_sees_an_import_that_crosses_a_layer(tmp_path: Path) -> None:
    module = tmp_path / "late.py"
    module.write_text("def f():\n    from medium.service import main\n    import readers.logs\n")
    assert imports(module) == [(2, "medium"), (3, "readers")]
    assert "medium" not in allowed("agents") and "readers" not in allowed(CONTRACT) and CLI not in allowed(READERS)


@pytest.mark.parametrize("module, absent", [
    ("utsim.geo", ("lxml", "zenoh", "mcap")),        # geodesy needs numpy only
    ("utsim.messages", ("lxml", "zenoh", "mcap")),   # the wire format: protobuf and numpy
    ("cli.sweep", ("matplotlib",)),                  # figures only for `utsim report`
])
def test_a_light_module_does_not_pull_in_heavy_dependencies(module: str, absent: tuple[str, ...]) -> None:
    code = f"import sys, {module}; print(','.join(m for m in {absent!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == ""
