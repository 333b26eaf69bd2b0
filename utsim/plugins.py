"""Finding plug-ins: by name among Python entry points, or from a file the scenario names.

Entry-point groups: ``utsim.avoidance`` (sense-and-avoid), ``utsim.planners`` (path planning)
and ``utsim.dynamics`` (the vehicles' model). Each entry point names a factory (usually a
class); the scenario element's extra attributes are passed to it as keyword arguments
(numbers and true/false converted), after the arguments its group gives every one (the
dynamics: the fleet, the physics step, the wind), and it returns the plug-in. A scenario may
instead name ``file="my_avoid.py" class="MyAvoid"``: the file (relative to the scenario's
folder) is imported as a module of its own and ``MyAvoid`` taken from it; a class is
instantiated with the parameters, any other callable is the plug-in itself.
"""

from __future__ import annotations

import importlib.util
import inspect
import logging
import sys
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from utsim.errors import ScenarioError
from utsim.scenario.model import AlgorithmRef

log = logging.getLogger(__name__)

AVOIDANCE_GROUP = "utsim.avoidance"
PLANNER_GROUP = "utsim.planners"
DYNAMICS_GROUP = "utsim.dynamics"
BUILTINS = {
    AVOIDANCE_GROUP: {"none": "agents.avoidance.none:NoAvoidance", "tcas": "agents.avoidance.tcas:Tcas",
                      "mvp": "agents.avoidance.mvp:Mvp"},
    PLANNER_GROUP: {"astar": "agents.planning.astar:AStar"},
    DYNAMICS_GROUP: {"pointMass": "world.flight:Flight"},
}
"""The built-ins, as pyproject.toml registers them (used as well when the installed metadata is older); only the
service that uses a group imports its entries."""
PROTOCOLS = {AVOIDANCE_GROUP: "Avoidance (docs/avoidance.md)", PLANNER_GROUP: "Planner (docs/avoidance.md)",
             DYNAMICS_GROUP: "VehicleDynamics (docs/architecture.md)"}


def names(group: str) -> list[str]:
    """Every algorithm name registered in `group`."""
    return sorted({ep.name for ep in entry_points(group=group)} | set(BUILTINS.get(group, {})))


def _param(value: str) -> Any:
    text = value.strip()
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _by_name(ref: AlgorithmRef, group: str) -> Any:
    found = [ep for ep in entry_points(group=group) if ep.name == ref.name]
    try:
        if found:
            return found[0].load()
        target = BUILTINS.get(group, {}).get(ref.name)
        if target is None:
            raise ScenarioError(ref.source.path, ref.source.line,
                                f"unknown algorithm {ref.name!r} in entry-point group {group} "
                                f"(known: {', '.join(names(group)) or 'none'})")
        module, _, attr = target.partition(":")
        return getattr(importlib.import_module(module), attr)
    except ScenarioError:
        raise
    except Exception as exc:  # an installed plug-in that fails to import: say which
        raise ScenarioError(ref.source.path, ref.source.line,
                            f"algorithm {ref.name!r} ({group}) failed to load: {type(exc).__name__}: {exc}") from exc


def _from_file(ref: AlgorithmRef, scenario_dir: str | Path | None) -> Any:
    path = Path(ref.file)
    if not path.is_absolute():
        if scenario_dir is None or str(scenario_dir) == "":
            raise ScenarioError(ref.source.path, ref.source.line,
                                f"{ref.file!r} is relative, but the scenario's folder is not known")
        path = Path(scenario_dir) / path
    if not path.is_file():
        raise ScenarioError(ref.source.path, ref.source.line, f"algorithm file {str(path)!r}: no such file")
    module_name = f"utsim_plugin_{abs(hash(str(path.resolve()))):x}"
    spec = importlib.util.spec_from_file_location(module_name, path)
    if spec is None or spec.loader is None:
        raise ScenarioError(ref.source.path, ref.source.line, f"{str(path)!r} cannot be imported as Python")
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[module_name]
        raise ScenarioError(ref.source.path, ref.source.line,
                            f"importing {str(path)!r} failed: {type(exc).__name__}: {exc}") from exc
    obj = getattr(module, ref.class_name, None)
    if obj is None:
        known = [n for n, v in vars(module).items() if callable(v) and not n.startswith("_")
                 and getattr(v, "__module__", None) == module_name]
        raise ScenarioError(ref.source.path, ref.source.line,
                            f"{str(path)!r} has no {ref.class_name!r} (it defines: {', '.join(known) or 'nothing'})")
    return obj


def load(ref: AlgorithmRef, group: str, scenario_dir: str | Path | None = None, given: tuple[Any, ...] = ()) -> Any:
    """The plug-in `ref` names, made (a class: with the `given` arguments of its group, then the scenario's
    parameters); ScenarioError naming the scenario line when it cannot be."""
    target = _by_name(ref, group) if ref.name else _from_file(ref, scenario_dir)
    params = {k: _param(v) for k, v in ref.params}
    what = ref.describe()
    if inspect.isclass(target):
        try:
            algorithm = target(*given, **params)
        except (TypeError, ValueError) as exc:
            raise ScenarioError(ref.source.path, ref.source.line, f"{what}: bad parameters {params}: {exc}") from exc
    elif callable(target):
        if params:
            raise ScenarioError(ref.source.path, ref.source.line,
                                f"{what} is a plain function: it takes no parameters (given: {', '.join(params)})")
        algorithm = target(*given) if given else target  # a factory of the group's arguments, or the plug-in
    else:
        raise ScenarioError(ref.source.path, ref.source.line,
                            f"{what} is a {type(target).__name__}, not a class or a callable")
    kind = type(algorithm).__name__
    if group == DYNAMICS_GROUP and not callable(getattr(algorithm, "fly", None)):
        raise ScenarioError(ref.source.path, ref.source.line, f"{what}: {kind} objects have no fly method, so they do "
                                                              f"not satisfy the {PROTOCOLS[group]} protocol")
    if group != DYNAMICS_GROUP and not callable(algorithm):
        protocol, _, doc = PROTOCOLS.get(group, group).partition(" (")
        raise ScenarioError(ref.source.path, ref.source.line,
                            f"{what}: {kind} objects are not callable, so they do not satisfy the {protocol} protocol "
                            f"({doc.rstrip(')')}: define __call__)")
    return algorithm
