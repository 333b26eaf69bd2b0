"""Parse a UTSim scenario file (the paper's ``ArrayOfObjectState`` XML) with lxml.

Elements are read by name, never by position; every error names the file, the line
and what was expected. Coordinates in the file follow Unity (y up) and are converted
once, here, to the world frame.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from lxml import etree

from utsim.errors import ScenarioError
from utsim.scenario.actions import Action, GotoStation, Move, SetAltitude, SetSpeed, TakeOff, parse_action
from utsim.scenario.frames import (matrix_to_quat, unity_euler_to_matrix, unity_scale_to_world,
                                   unity_to_world, unity_yaw_to_world)
from utsim.scenario.model import PassiveObject, Scenario, Source, Station, Uav, UavType, Vec

XSI_TYPE = "{http://www.w3.org/2001/XMLSchema-instance}type"
ROOT_TAG = "ArrayOfObjectState"

BUILTIN_TYPES = {"basicDrone": UavType()}
SHAPES = ("Cube",)

# uavData keys (as UTSim users write them) to UavType fields.
UAV_DATA_KEYS = {
    "mass": "mass_kg",
    "radius": "radius_m",
    "sensingrange": "sensing_range_m",
    "txrange": "tx_range_m",
    "transmitrange": "tx_range_m",
    "maxspeed": "max_speed_mps",
    "maxelevation": "max_elevation_m",
    "maxthrustperweight": "max_thrust_per_weight",
    "drag": "drag_n_per_mps",
    "battery": "battery_wh",
    "batterycapacity": "battery_wh",
    "hoverpower": "hover_power_w",
    "priority": "priority",
}

ENVIRONMENT_KEYS = {"periodicmessageperiod": "periodic_period_s", "physicsstep": "step_s", "seed": "seed"}


def _local(el: etree._Element) -> str:
    return etree.QName(el).localname if isinstance(el.tag, str) else ""


def _children(el: etree._Element) -> list[etree._Element]:
    return [c for c in el if isinstance(c.tag, str)]


class _Reader:
    def __init__(self, path: str) -> None:
        self.path = path

    def error(self, el: etree._Element | None, what: str) -> ScenarioError:
        return ScenarioError(self.path, el.sourceline if el is not None else None, what)

    def source(self, el: etree._Element) -> Source:
        return Source(self.path, el.sourceline)

    def child(self, el: etree._Element, name: str, required: bool = True) -> etree._Element | None:
        found = [c for c in _children(el) if _local(c) == name]
        if len(found) > 1:
            raise self.error(found[1], f"<{name}> given twice in <{_local(el)}>")
        if not found and required:
            raise self.error(el, f"<{_local(el)}> needs a <{name}> element")
        return found[0] if found else None

    def text(self, el: etree._Element, name: str) -> str:
        node = self.child(el, name)
        assert node is not None
        value = (node.text or "").strip()
        if not value:
            raise self.error(node, f"<{name}> is empty")
        return value

    def number(self, el: etree._Element, what: str) -> float:
        raw = (el.text or "").strip()
        try:
            value = float(raw)
        except ValueError:
            raise self.error(el, f"{what}: expected a number, got {raw!r}") from None
        if not math.isfinite(value):
            raise self.error(el, f"{what}: expected a finite number, got {raw!r}")
        return value

    def vector(self, el: etree._Element, name: str, default: Vec | None = None) -> Vec:
        node = self.child(el, name, required=default is None)
        if node is None:
            assert default is not None
            return default
        axes = []
        for axis in "xyz":
            comp = self.child(node, axis)
            assert comp is not None
            axes.append(self.number(comp, f"<{name}><{axis}>"))
        return (axes[0], axes[1], axes[2])


def _uav_type(reader: _Reader, el: etree._Element, types: dict[str, UavType]) -> UavType:
    name = reader.text(el, "prefabName")
    base = types.get(name)
    if base is None:
        raise reader.error(reader.child(el, "prefabName"), f"unknown UAV type {name!r} (known: {', '.join(types)})")
    data = reader.child(el, "uavData", required=False)
    if data is None:
        return base
    kinds = UavType.field_names()
    overrides: dict[str, float] = {}
    for pair in _children(data):
        if _local(pair) != "KeyValuePairOfStringString":
            raise reader.error(pair, f"<uavData> holds <KeyValuePairOfStringString>, not <{_local(pair)}>")
        key = reader.text(pair, "Key")
        value_el = reader.child(pair, "Value")
        assert value_el is not None
        field_name = UAV_DATA_KEYS.get(key.lower())
        if field_name is None:
            raise reader.error(pair, f"unknown uavData key {key!r} (known: {', '.join(sorted(UAV_DATA_KEYS))})")
        value = reader.number(value_el, f"uavData {key}")
        if value < 0:
            raise reader.error(value_el, f"uavData {key} must not be negative")
        overrides[field_name] = int(value) if kinds[field_name] is int else value
    if overrides.get("mass_kg", 1.0) <= 0:
        raise reader.error(data, "uavData mass must be positive")
    return base.overridden(overrides)


def _actions(reader: _Reader, el: etree._Element) -> tuple[Action, ...]:
    cmds = reader.child(el, "cmdList", required=False)
    if cmds is None:
        return ()
    out = []
    for item in _children(cmds):
        if _local(item) != "string":
            raise reader.error(item, f"<cmdList> holds <string> commands, not <{_local(item)}>")
        out.append(parse_action((item.text or "").strip(), reader.source(item)))
    return tuple(out)


def _passive(reader: _Reader, el: etree._Element, name: str) -> PassiveObject:
    shape = reader.text(el, "prefabName")
    if shape not in SHAPES:
        raise reader.error(reader.child(el, "prefabName"),
                           f"passive object shape {shape!r} is not supported (known: {', '.join(SHAPES)})")
    scale = unity_scale_to_world(reader.vector(el, "scale", (1.0, 1.0, 1.0)))
    rotation = reader.vector(el, "rotation", (0.0, 0.0, 0.0))
    return PassiveObject(
        name=name, shape=shape, position=unity_to_world(reader.vector(el, "position")),
        half_extents=(scale[0] / 2, scale[1] / 2, scale[2] / 2),
        orientation=matrix_to_quat(unity_euler_to_matrix(rotation)), source=reader.source(el))


def _environment(reader: _Reader, el: etree._Element) -> dict[str, float]:
    values: dict[str, float] = {}
    for item in _children(el):
        key = ENVIRONMENT_KEYS.get(_local(item).lower())
        if key is None:
            raise reader.error(item, f"unknown environment setting <{_local(item)}> "
                                     f"(known: periodicMessagePeriod, physicsStep, seed)")
        values[key] = reader.number(item, f"<{_local(item)}>")
    if values.get("periodic_period_s", 1.0) <= 0 or values.get("step_s", 1.0) <= 0:
        raise reader.error(el, "periodicMessagePeriod and physicsStep must be positive")
    return values


def parse_tree(root: etree._Element, path: str) -> Scenario:
    reader = _Reader(path)
    if _local(root) != ROOT_TAG:
        raise reader.error(root, f"root element must be <{ROOT_TAG}>, not <{_local(root)}>")
    uavs: list[Uav] = []
    objects: list[PassiveObject] = []
    names: dict[str, int | None] = {}
    settings: dict[str, float] = {}
    for el in _children(root):
        tag = _local(el)
        if tag == "environment":
            settings.update(_environment(reader, el))
            continue
        if tag != "objectState":
            raise reader.error(el, f"<{ROOT_TAG}> holds <objectState> and <environment>, not <{tag}>")
        kind = (el.get(XSI_TYPE) or "").split(":")[-1]
        name = reader.text(el, "name")
        if name in names:
            raise reader.error(el, f"name {name!r} already used at line {names[name]}")
        names[name] = el.sourceline
        if kind == "uavObjectState":
            rotation = reader.vector(el, "rotation", (0.0, 0.0, 0.0))
            uavs.append(Uav(id=len(uavs) + 1, name=name, type=_uav_type(reader, el, BUILTIN_TYPES),
                            position=unity_to_world(reader.vector(el, "position")),
                            yaw_rad=unity_yaw_to_world(rotation[1]), actions=_actions(reader, el),
                            source=reader.source(el)))
        elif kind == "visibleObjectState":
            objects.append(_passive(reader, el, name))
        else:
            raise reader.error(el, f"xsi:type must be uavObjectState or visibleObjectState, got {kind or 'nothing'!r}")
    if not uavs:
        raise reader.error(root, "the scenario has no UAV (objectState xsi:type=\"uavObjectState\")")
    stations: tuple[Station, ...] = ()
    _check_actions(uavs, stations)
    return Scenario(path=path, name=Path(path).stem, uavs=tuple(uavs), objects=tuple(objects),
                    periodic_period_s=settings.get("periodic_period_s", 5.0),
                    step_s=settings.get("step_s", 0.02), seed=int(settings.get("seed", 0)), stations=stations)


def _check_actions(uavs: list[Uav], stations: tuple[Station, ...]) -> None:
    """Command arguments the UAV's type or the scene cannot honour are errors at load time."""
    names = {s.name for s in stations}
    for uav in uavs:
        for action in uav.actions:
            src = action.source
            if isinstance(action, GotoStation) and action.station not in names:
                known = ", ".join(sorted(names)) or "the scenario defines none"
                raise ScenarioError(src.path, src.line, f"unknown station {action.station!r} (known: {known})")
            if isinstance(action, SetSpeed) and action.speed_mps > uav.type.max_speed_mps:
                raise ScenarioError(src.path, src.line, f"{action.text!r}: {uav.name} ({uav.type.name}) flies at "
                                                        f"most {uav.type.max_speed_mps:g} m/s")
            altitude = (action.target[2] if isinstance(action, Move) else
                        action.altitude_m if isinstance(action, (TakeOff, SetAltitude)) else None)
            if altitude is not None and altitude > uav.type.max_elevation_m:
                raise ScenarioError(src.path, src.line, f"{action.text!r}: {uav.name} ({uav.type.name}) flies at "
                                                        f"most {uav.type.max_elevation_m:g} m high")


def loads(text: bytes, path: str = "<scenario>") -> Scenario:
    """Parse scenario file contents; `path` names it in errors."""
    parser = etree.XMLParser(resolve_entities=False, no_network=True, remove_comments=True)
    try:
        root = etree.fromstring(text, parser)
    except etree.XMLSyntaxError as exc:
        raise ScenarioError(path, exc.lineno, f"not well-formed XML: {exc.msg}") from None
    return parse_tree(root, path)


def load(path: str | os.PathLike[str]) -> Scenario:
    """Parse a scenario file; raises ScenarioError naming the file and line."""
    name = os.fspath(path)
    try:
        data = Path(name).read_bytes()
    except FileNotFoundError:
        raise ScenarioError(name, None, "no such file") from None
    except OSError as exc:
        raise ScenarioError(name, None, f"cannot read: {exc.strerror}") from None
    return loads(data, name)
