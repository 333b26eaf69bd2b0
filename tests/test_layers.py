"""The layers the folders show, enforced by reading every module's imports (also those inside functions).

    cli/                          the `utsim` command: may import everything below
    readers/                      offline readers of a recording: the contract only
    world/ agents/ medium/ recorder/ viewer/ uspace/    the services: the contract and themselves
    utsim/                        the contract every service shares: nothing above it

Inside agents/ the same holds for its own layers (AGENTS_LAYERS, lowest first), and no
module anywhere is part of an import cycle.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONTRACT = "utsim"
SERVICES = ("world", "agents", "medium", "recorder", "viewer", "uspace")
READERS = "readers"
CLI = "cli"
FIRST_PARTY = (CONTRACT, *SERVICES, READERS, CLI)
AGENTS_LAYERS = ("errors", "core", "safety", "comms", "avoidance", "planning", "autopilot", "attach", "mavlink",
                 "config", "host")
"""agents/ from the bottom up: a module of one may import those before it (agents/__init__.py, the index, none)."""
ENTRY_POINTS = {Path("utsim/__main__.py")}
"""`python -m utsim`: run, never imported; it starts the command line."""


def allowed(package: str) -> set[str]:
    """The first-party packages a module of `package` may import."""
    if package == CLI:
        return set(FIRST_PARTY)
    return {CONTRACT, package}  # a service, the readers, the contract: itself and the contract


def imports(path: Path, depth: int = 1) -> list[tuple[int, str]]:
    """(line, module) of every absolute import in `path`, the module cut to its first `depth` parts
    (`from agents import nav` is agents.nav at depth 2)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, ".".join(alias.name.split(".")[:depth])) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            parts = node.module.split(".")
            if len(parts) < depth:
                out += [(node.lineno, ".".join([*parts, alias.name][:depth])) for alias in node.names]
            else:
                out.append((node.lineno, ".".join(parts[:depth])))
    return out


def module_name(path: Path) -> str:
    """agents/core/nav.py -> agents.core.nav; agents/core/__init__.py -> agents.core."""
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Every first-party module and the first-party modules it imports (at the top or inside a function, and
    those only type checkers read): `from a.b import c` is an arrow to a.b.c if that is a module, else to a.b."""
    paths = {module_name(p): p for package in FIRST_PARTY for p in (ROOT / package).rglob("*.py")}

    def known(name: str) -> str | None:
        while name and name not in paths:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for name, path in paths.items():
        arrows = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                arrows |= {known(alias.name) for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                arrows |= {known(f"{node.module}.{alias.name}") for alias in node.names}
        # a module's own packages run before it: an arrow to one of them is not a way back
        graph[name] = {a for a in arrows if a is not None and a != name and not name.startswith(a + ".")}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, arrows = work[-1]
            for nxt in arrows:
                if nxt not in graph:
                    continue
                if nxt not in index:
                    index[nxt] = low[nxt] = len(index)
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph[nxt]))))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
    return found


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


def test_agents_modules_import_only_their_own_layer_and_those_below() -> None:
    wrong = []
    for path in sorted((ROOT / "agents").rglob("*.py")):
        relative = path.relative_to(ROOT)
        if relative == Path("agents/__init__.py"):
            continue
        mine = relative.parts[1].removesuffix(".py")
        assert mine in AGENTS_LAYERS, f"{relative} is in no layer of AGENTS_LAYERS"
        for line, imported in imports(path, depth=2):
            layer = imported.partition(".")[2]
            if imported.startswith("agents.") and AGENTS_LAYERS.index(layer) > AGENTS_LAYERS.index(mine):
                wrong.append(f"{relative}:{line} ({mine}) imports {imported} ({layer})")
    assert wrong == []


def test_no_module_is_part_of_an_import_cycle() -> None:
    assert cycles(import_graph()) == []


def test_the_cycle_check_finds_a_cycle_and_only_the_cycle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"e"}}
    assert cycles(graph) == [["a", "b", "c"]]


def test_the_layer_check_sees_an_import_that_crosses_a_layer(tmp_path: Path) -> None:
    module = tmp_path / "late.py"
    module.write_text("def f():\n    from medium.service import main\n    import readers.logs\n")
    assert imports(module) == [(2, "medium"), (3, "readers")]
    module.write_text("from agents import nav\nfrom agents.core.cmd import Cmd\n")
    assert imports(module, depth=2) == [(1, "agents.nav"), (2, "agents.core")]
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
