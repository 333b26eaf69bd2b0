"""Parse a UTSim scenario file (the paper's ``ArrayOfObjectState`` XML) with lxml.

The file is validated against ``utsim/data/scenario.xsd``, then read by element name,
never by position; every error names the file, the line and what was expected.
Coordinates in the file follow Unity (y is up) and are converted once, here, to the
world frame (x east, y north, z up).

Object kinds (``xsi:type``): ``uavObjectState`` (a UAV; ``prefabName`` is its type),
``visibleObjectState`` (a static obstacle: ``Cube``, ``Cylinder``, ``Sphere``),
``movingObjectState`` (an obstacle that follows a waypoint loop, e.g. a bird),
``stationObjectState`` (a named landing/charging point), ``groundStationObjectState``
and ``satelliteObjectState``. Scene-wide settings live in one ``<environment>``.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import cast

from lxml import etree

from utsim.errors import ScenarioError
from utsim.geo import GeoOrigin
from utsim.scenario import airspace, catalogue, radio
from utsim.scenario.actions import (
    Action,
    GotoStation,
    Move,
    PowerOn,
    SetAltitude,
    SetHeading,
    SetSpeed,
    TakeOff,
    Wait,
    parse_action,
)
from utsim.scenario.frames import matrix_to_quat, unity_euler_to_matrix, unity_scale_to_world, unity_to_world
from utsim.scenario.model import (
    AlgorithmRef,
    Area,
    PassiveObject,
    Radio,
    RadioSite,
    Scenario,
    Separation,
    Station,
    Uav,
    UavType,
    Weather,
    default_control_period_s,
)
from utsim.scenario.values import Vec
from utsim.scenario.xmlread import XSI_TYPE, Reader, children, parse_xml

SHAPES = ("Cube", "Cylinder", "Sphere")
MOVING_SHAPES = {"Cube": "Cube", "Cylinder": "Cylinder", "Sphere": "Sphere", "Bird": "Sphere"}
CATALOGUE_BESIDE = "uav_types.xml"
DEFAULT_CHARGE_TIME_S = 600.0
ONE: Vec = (1.0, 1.0, 1.0)
ZERO: Vec = (0.0, 0.0, 0.0)


def half_extents(shape: str, unity_scale: Vec) -> Vec:
    """Half size of a Unity primitive of that scale, world axes (Unity's cylinder is 2 units tall)."""
    sx, sy, sz = unity_scale_to_world(unity_scale)
    if shape == "Cylinder":
        return (sx / 2, sy / 2, sz)
    return (sx / 2, sy / 2, sz / 2)


class _Scene:
    def __init__(self, reader: Reader, types: dict[str, UavType], area: Area | None) -> None:
        self.reader = reader
        self.types = types
        self.area = area
        self.uavs: list[Uav] = []
        self.objects: list[PassiveObject] = []
        self.stations: list[Station] = []
        self.sites: list[RadioSite] = []
        self.site_elements: list[etree._Element] = []
        self.names: dict[str, int | None] = {}

    def add(self, el: etree._Element) -> None:
        r = self.reader
        kind = (el.get(XSI_TYPE) or "").split(":")[-1]
        name = r.text(el, "name")
        if name in self.names:
            raise r.error(r.child(el, "name"), f"name {name!r} already used at line {self.names[name]}")
        self.names[name] = el.sourceline
        position_el = r.child(el, "position")
        position = unity_to_world(r.vector(position_el, "<position>"))
        if kind == "uavObjectState" and self.area is not None and not self.area.contains(position):
            raise r.error(position_el, f"{name} is outside the area (file coordinates {r.vector(position_el, '')})")
        rotation = r.optional_vector(el, "rotation", ZERO)
        scale = r.optional_vector(el, "scale", ONE)
        if kind == "uavObjectState":
            type_el = r.child(el, "prefabName")
            base = self.types.get(r.text(el, "prefabName"))
            if base is None:
                raise r.error(type_el, f"unknown UAV type {r.text(el, 'prefabName')!r} "
                                       f"(known: {', '.join(self.types)})")
            uav_type = catalogue.overrides(r, r.child(el, "uavData"), base)
            actions = self._actions(el)
            self.uavs.append(Uav(id=len(self.uavs) + 1, name=name, type=uav_type, position=position,
                                 rotation_deg=rotation, actions=actions, source=r.source(el),
                                 powered=starts_powered(actions)))
        elif kind in ("visibleObjectState", "movingObjectState"):
            shape_el = r.child(el, "prefabName")
            shape = r.text(el, "prefabName")
            shapes = SHAPES if kind == "visibleObjectState" else tuple(MOVING_SHAPES)
            if shape not in shapes:
                raise r.error(shape_el, f"object shape {shape!r} is not supported (known: {', '.join(shapes)})")
            waypoints: tuple[Vec, ...] = ()
            speed = 0.0
            if kind == "movingObjectState":
                shape = MOVING_SHAPES[shape]
                waypoints = tuple(unity_to_world(r.vector(w, "<waypoint>"))
                                  for w in children(r.child(el, "waypoints"), "waypoint"))
                speed = r.optional_number(el, "speed", 0.0)
            self.objects.append(PassiveObject(
                name=name, shape=shape, position=position, half_extents=half_extents(shape, scale),
                rotation_deg=rotation, orientation=matrix_to_quat(unity_euler_to_matrix(rotation)),
                source=r.source(el), waypoints=waypoints, speed_mps=speed))
        elif kind == "stationObjectState":
            self.stations.append(Station(name, position, r.optional_number(el, "chargeTime", DEFAULT_CHARGE_TIME_S),
                                         r.source(el)))
        elif kind == "groundStationObjectState":
            self.sites.append(RadioSite(name, "groundStation", position, r.optional_number(el, "range", 0.0),
                                        r.source(el)))
            self.site_elements.append(el)
        elif kind == "satelliteObjectState":
            self.sites.append(RadioSite(name, "satellite", position, r.optional_number(el, "footprint", 0.0),
                                        r.source(el)))
            self.site_elements.append(el)
        else:  # the schema admits no other type; keep the reader honest if it grows
            raise r.error(el, f"objects of xsi:type {kind!r} are not supported")

    def _actions(self, el: etree._Element) -> tuple[Action, ...]:
        cmds = self.reader.child(el, "cmdList")
        if cmds is None:
            return ()
        return tuple(parse_action((item.text or "").strip(), self.reader.source(item))
                     for item in children(cmds, "string"))


def starts_powered(actions: tuple[Action, ...]) -> bool:
    """A UAV starts powered unless its plan switches it on (powerOn) before it first flies."""
    for action in actions:
        if isinstance(action, PowerOn):
            return False
        if not isinstance(action, (Wait, SetSpeed, SetAltitude, SetHeading)):
            return True
    return True


def _environment(reader: Reader, root: etree._Element) -> etree._Element | None:
    found = children(root, "environment")
    if len(found) > 1:
        raise reader.error(found[1], f"only one <environment> per scenario (the first is at line {found[0].sourceline})")
    env = found[0] if found else None
    if env is not None:
        for name in ("origin", "area", "weather", "medium", "messages", "separation", "airspace", "uavTypes",
                     "periodicMessagePeriod",
                     "physicsStep", "controlPeriod", "seed", "avoidance", "planner", "dynamics"):
            repeated = children(env, name)
            if len(repeated) > 1:
                raise reader.error(repeated[1], f"<{name}> given twice in <environment>")
    return env


def _catalogue(reader: Reader, env: etree._Element | None, base_dir: Path | None) -> dict[str, UavType]:
    types = {catalogue.BUILTIN.name: catalogue.BUILTIN}
    ref = reader.child(env, "uavTypes") if env is not None else None
    if ref is not None:
        if base_dir is None:
            raise reader.error(ref, "a catalogue file is referenced, but the scenario has no folder to find it in")
        types = catalogue.load_file(base_dir / (ref.text or "").strip(), types)
    elif base_dir is not None and (base_dir / CATALOGUE_BESIDE).is_file():
        types = catalogue.load_file(base_dir / CATALOGUE_BESIDE, types)
    if env is not None:
        types = catalogue.parse_types(reader, children(env, "uavType"), types)
    return types


def _settings(reader: Reader, env: etree._Element | None) -> dict[str, object]:
    if env is None:
        return {}
    out: dict[str, object] = {}
    for key, name in (("periodic_period_s", "periodicMessagePeriod"), ("step_s", "physicsStep")):
        node = reader.child(env, name)
        if node is not None:
            out[key] = reader.number(node, f"<{name}>")
    seed = reader.child(env, "seed")
    if seed is not None:
        out["seed"] = int(reader.number(seed, "<seed>"))
    origin = reader.child(env, "origin")
    if origin is not None:
        out["origin"] = GeoOrigin(reader.optional_number(origin, "latitude", 0.0),
                                  reader.optional_number(origin, "longitude", 0.0),
                                  reader.optional_number(origin, "altitude", GeoOrigin().alt_m))
    area = reader.child(env, "area")
    if area is not None:
        a = unity_to_world(reader.vector(reader.child(area, "min"), "<area><min>"))
        b = unity_to_world(reader.vector(reader.child(area, "max"), "<area><max>"))
        low = (min(a[0], b[0]), min(a[1], b[1]), min(a[2], b[2]))
        high = (max(a[0], b[0]), max(a[1], b[1]), max(a[2], b[2]))
        if any(lo == hi for lo, hi in zip(low, high)):
            raise reader.error(area, "<area> has no volume: min and max share a coordinate")
        out["area"] = Area(low, high)
    weather = reader.child(env, "weather")
    if weather is not None:
        out["weather"] = Weather(unity_to_world(reader.optional_vector(weather, "wind", ZERO)),
                                 reader.optional_number(weather, "gust", 0.0),
                                 reader.optional_number(weather, "rain", 0.0))
    out["messages"] = radio.message_rules(reader, reader.child(env, "messages"))
    separation = reader.child(env, "separation")
    if separation is not None:
        out["separation"] = _separation(reader, separation)
    medium = reader.child(env, "medium")
    if medium is not None:
        d = Radio()
        decode_rate = reader.optional_number(medium, "decodeRate", d.decode_rate_per_s)
        slots = reader.child(medium, "slotCapacity")
        if slots is not None:
            if reader.child(medium, "decodeRate") is not None:
                raise reader.error(slots, "give <decodeRate> (messages per second) or <slotCapacity> (messages "
                                          "per physics step), not both")
            decode_rate = reader.number(slots, "<slotCapacity>") / float(cast(float, out.get("step_s", Scenario.step_s)))
        out["radio"] = Radio(
            fading=reader.text(medium, "fading", d.fading),
            path_loss_exponent=reader.optional_number(medium, "pathLossExponent", d.path_loss_exponent),
            shadowing_db=reader.optional_number(medium, "shadowing", d.shadowing_db),
            rain_db_per_km_per_mm_h=reader.optional_number(medium, "rainAttenuation", d.rain_db_per_km_per_mm_h),
            decode_rate_per_s=decode_rate,
            latency_s=reader.optional_number(medium, "latency", d.latency_s),
            latency_per_km_s=reader.optional_number(medium, "latencyPerKm", d.latency_per_km_s))
    return out


_SEPARATION_TAGS = (("horizontal_m", "horizontal"), ("vertical_m", "vertical"),
                    ("nmac_horizontal_m", "nmacHorizontal"), ("nmac_vertical_m", "nmacVertical"),
                    ("lookahead_s", "lookahead"), ("conflict_period_s", "conflictPeriod"))
"""Separation's fields and their elements in <separation>."""


def _separation(reader: Reader, el: etree._Element) -> Separation:
    """<separation>: the safety metrics' volumes; the NMAC volume must lie inside the separation one."""
    d = Separation()
    values = {key: reader.optional_number(el, tag, getattr(d, key)) for key, tag in _SEPARATION_TAGS}
    out = Separation(**values)
    for small, large in (("nmac_horizontal_m", "horizontal_m"), ("nmac_vertical_m", "vertical_m")):
        if getattr(out, small) > getattr(out, large):
            tags = dict(_SEPARATION_TAGS)
            given = reader.child(el, tags[small])
            raise reader.error(el if given is None else given,
                               f"<{tags[small]}> {getattr(out, small):g} m is larger than <{tags[large]}> "
                               f"{getattr(out, large):g} m: the NMAC volume lies inside the separation one")
    return out


ALGORITHM_ATTRIBUTES = ("name", "file", "class", "rateHz")


def _algorithms(reader: Reader, env: etree._Element | None) -> dict[str, AlgorithmRef]:
    """<avoidance>, <planner> and <dynamics>: a registered name, or a file and the class in it (resolved by the
    agents, and by the world for the dynamics)."""
    out: dict[str, AlgorithmRef] = {}
    for key, tag in (("avoidance", "avoidance"), ("planner", "planner"), ("dynamics", "dynamics")):
        el = reader.child(env, tag) if env is not None else None
        if el is None:
            continue
        name, file, cls = (el.get(a, "").strip() for a in ("name", "file", "class"))
        if bool(name) == bool(file):
            raise reader.error(el, f"<{tag}> needs either name=\"...\" (a registered algorithm) or "
                                   f"file=\"...\" class=\"...\" (one in a Python file), not "
                                   f"{'both' if name else 'neither'}")
        if file and not cls:
            raise reader.error(el, f"<{tag} file={file!r}> needs class=\"...\": what to take from the file")
        params = tuple((k, v) for k, v in el.attrib.items() if k not in ALGORITHM_ATTRIBUTES)
        out[key] = AlgorithmRef(name=name, file=file, class_name=cls, rate_hz=float(el.get("rateHz", 0) or 0),
                                params=params, source=reader.source(el))
    return out


def _check(reader: Reader, scene: _Scene, area: Area | None) -> None:
    """What the schema cannot say: commands within the UAV type's limits, known stations, the area."""
    stations = {s.name for s in scene.stations}
    for uav in scene.uavs:
        for action in uav.actions:
            src = action.source
            if isinstance(action, GotoStation) and action.station not in stations:
                known = ", ".join(sorted(stations)) or "the scenario defines none"
                raise ScenarioError(src.path, src.line, f"unknown station {action.station!r} (known: {known})")
            if isinstance(action, SetSpeed) and action.speed_mps > uav.type.max_speed_mps:
                raise ScenarioError(src.path, src.line, f"{action.text!r}: {uav.name} ({uav.type.name}) flies at "
                                                        f"most {uav.type.max_speed_mps:g} m/s")
            altitude = (action.target[2] if isinstance(action, Move) else
                        action.altitude_m if isinstance(action, (TakeOff, SetAltitude)) else None)
            if altitude is not None and altitude > uav.type.max_elevation_m:
                raise ScenarioError(src.path, src.line, f"{action.text!r}: {uav.name} ({uav.type.name}) flies at "
                                                        f"most {uav.type.max_elevation_m:g} m high")
            if isinstance(action, Move) and area is not None and not area.contains(action.target):
                raise ScenarioError(src.path, src.line, f"{action.text!r}: the target is outside the area")
    for obj in scene.objects:
        if obj.moving and len(obj.waypoints) < 2:
            raise ScenarioError(obj.source.path, obj.source.line, f"{obj.name}: a moving object needs 2 waypoints")


def parse_tree(root: etree._Element, path: str, base_dir: Path | None) -> Scenario:
    reader = Reader(path)
    env = _environment(reader, root)
    types = _catalogue(reader, env, base_dir)
    settings = _settings(reader, env)
    settings["control_period_s"] = default_control_period_s(float(settings.get("step_s", Scenario.step_s)))  # type: ignore[arg-type]
    settings.update(_algorithms(reader, env))
    area = settings.get("area")
    airspace_el = reader.child(env, "airspace") if env is not None else None
    if airspace_el is not None:
        settings["airspace"] = airspace.parse(reader, airspace_el, area)  # type: ignore[arg-type]
    scene = _Scene(reader, types, area)  # type: ignore[arg-type]
    for el in children(root, "objectState"):
        scene.add(el)
    if not scene.uavs:
        raise reader.error(root, "the scenario has no UAV (objectState xsi:type=\"uavObjectState\")")
    _check(reader, scene, area)  # type: ignore[arg-type]
    uav_ids = {u.name: u.id for u in scene.uavs}
    sites = tuple(replace(site, id=len(scene.uavs) + 1 + i, script=radio.script(reader, el, uav_ids))
                  for i, (site, el) in enumerate(zip(scene.sites, scene.site_elements, strict=True)))
    scenario = Scenario(path=path, name=Path(path).stem, uavs=tuple(scene.uavs), objects=tuple(scene.objects),
                        stations=tuple(scene.stations), radio_sites=sites,
                        malfunctions=radio.malfunctions(reader, env, uav_ids),
                        uav_types=tuple(types.values()), **settings)  # type: ignore[arg-type]
    period = reader.child(env, "controlPeriod") if env is not None else None
    if period is None:
        return scenario
    return scenario.with_control_period(reader.number(period, "<controlPeriod>"), "<controlPeriod>",
                                        period.sourceline)


def loads(text: bytes, path: str = "<scenario>", base_dir: str | os.PathLike[str] | None = None) -> Scenario:
    """Parse scenario file contents; `path` names it in errors, `base_dir` is where a catalogue is looked for."""
    root = parse_xml(text, path, "scenario.xsd")
    return parse_tree(root, path, Path(base_dir) if base_dir is not None else None)


def load(path: str | os.PathLike[str]) -> Scenario:
    """Parse a scenario file; raises ScenarioError naming the file and line."""
    name = os.fspath(path)
    try:
        data = Path(name).read_bytes()
    except FileNotFoundError:
        raise ScenarioError(name, None, "no such file") from None
    except IsADirectoryError:
        raise ScenarioError(name, None, "is a directory, not a scenario file") from None
    except OSError as exc:
        raise ScenarioError(name, None, f"cannot read: {exc.strerror}") from None
    return loads(data, name, Path(name).resolve().parent)
