"""Write a scenario model back to UTSim XML (the inverse of the loader).

The output is self-contained: the UAV types the scenario uses are written inline in
its <environment>, so a scenario sent to another machine needs no catalogue file.
Parsing the output gives a model equal to the one written (sources aside).
"""

from __future__ import annotations

from lxml import etree

from utsim.geo import GeoOrigin
from utsim.scenario.catalogue import BUILTIN, SPELLING
from utsim.scenario.model import (
    Airspace,
    AlgorithmRef,
    MessageRules,
    PassiveObject,
    Radio,
    Scenario,
    Separation,
    UavType,
    Weather,
)
from utsim.scenario.values import Vec

XSI = "http://www.w3.org/2001/XMLSchema-instance"
XSD = "http://www.w3.org/2001/XMLSchema"
_XSI_TYPE = f"{{{XSI}}}type"


def _num(value: float) -> str:
    return str(value) if isinstance(value, int) else repr(float(value))


def _unity(v: Vec) -> Vec:
    return (v[0], v[2], v[1])


def _sub(parent: etree._Element, tag: str, text: str | None = None) -> etree._Element:
    el = etree.SubElement(parent, tag)
    if text is not None:
        el.text = text
    return el


def _vector(parent: etree._Element, tag: str, v: Vec) -> None:
    el = _sub(parent, tag)
    for axis, value in zip("xyz", v):
        _sub(el, axis, _num(value))


def _type_values(t: UavType) -> dict[str, float]:
    return {name: getattr(t, name) for name in SPELLING if name not in ("radius_m", "height_m")}


def _uav_type(parent: etree._Element, t: UavType) -> None:
    el = _sub(parent, "uavType")
    el.set("name", t.name)
    _sub(el, "aircraftType", t.aircraft_type)
    _vector(el, "dimensions", (2 * t.radius_m, t.height_m, 2 * t.radius_m))
    for name, value in _type_values(t).items():
        _sub(el, SPELLING[name], _num(value))


def _environment(root: etree._Element, s: Scenario) -> None:
    env = _sub(root, "environment")
    if s.origin != GeoOrigin():
        origin = _sub(env, "origin")
        _sub(origin, "latitude", _num(s.origin.lat_deg))
        _sub(origin, "longitude", _num(s.origin.lon_deg))
        _sub(origin, "altitude", _num(s.origin.alt_m))
    if s.area is not None:
        area = _sub(env, "area")
        _vector(area, "min", _unity(s.area.low))
        _vector(area, "max", _unity(s.area.high))
    if s.weather != Weather():
        weather = _sub(env, "weather")
        _vector(weather, "wind", _unity(s.weather.wind_mps))
        _sub(weather, "gust", _num(s.weather.gust_mps))
        _sub(weather, "rain", _num(s.weather.rain_mm_per_h))
    if s.radio != Radio():
        radio = _sub(env, "medium")
        r = s.radio
        for tag, value in (("fading", r.fading), ("pathLossExponent", r.path_loss_exponent),
                           ("shadowing", r.shadowing_db), ("rainAttenuation", r.rain_db_per_km_per_mm_h),
                           ("decodeRate", r.decode_rate_per_s), ("latency", r.latency_s),
                           ("latencyPerKm", r.latency_per_km_s)):
            _sub(radio, tag, value if isinstance(value, str) else _num(value))
    if s.messages != MessageRules():
        rules = _sub(env, "messages")
        m = s.messages
        for tag, value in (("statusCheckPeriod", m.status_check_s), ("altitudeChange", m.altitude_change_m),
                           ("directionChange", m.direction_change_deg), ("speedChange", m.speed_change_mps),
                           ("statusMinInterval", m.status_min_interval_s), ("requestTimeout", m.request_timeout_s)):
            _sub(rules, tag, _num(value))
        _sub(rules, "requestRetries", str(m.request_retries))
    if s.separation != Separation():
        separation = _sub(env, "separation")
        sep = s.separation
        for tag, value in (("horizontal", sep.horizontal_m), ("vertical", sep.vertical_m),
                           ("nmacHorizontal", sep.nmac_horizontal_m), ("nmacVertical", sep.nmac_vertical_m),
                           ("lookahead", sep.lookahead_s), ("conflictPeriod", sep.conflict_period_s)):
            _sub(separation, tag, _num(value))
    if s.airspace != Airspace():
        _airspace(env, s.airspace)
    for fault in s.malfunctions:
        el = _sub(env, "malfunction", fault.what)
        if fault.uav:
            el.set("uav", s.uav(fault.uav).name)
        if fault.time_s is not None:
            el.set("time", _num(fault.time_s))
        else:
            el.set("ratePerHour", _num(fault.rate_per_h))
        el.set("response", fault.response)
    for t in s.uav_types:
        if t != BUILTIN:
            _uav_type(env, t)
    _sub(env, "periodicMessagePeriod", _num(s.periodic_period_s))
    _sub(env, "physicsStep", _num(s.step_s))
    _sub(env, "controlPeriod", _num(s.control_period_s))
    _sub(env, "seed", str(s.seed))
    for tag, ref in (("avoidance", s.avoidance), ("planner", s.planner), ("dynamics", s.dynamics)):
        if ref is not None:
            _algorithm(env, tag, ref)


def _points(parent: etree._Element, points: tuple[tuple[float, float], ...]) -> None:
    for x, y in points:
        point = _sub(parent, "point")
        point.set("x", _num(x))
        point.set("z", _num(y))  # the file's horizontal plane is Unity's x, z


def _band(el: etree._Element, floor_m: float, ceiling_m: float) -> None:
    el.set("floor", _num(floor_m))
    el.set("ceiling", _num(ceiling_m))


def _airspace(env: etree._Element, a: Airspace) -> None:
    el = _sub(env, "airspace")
    if a.geofence != Airspace().geofence:
        el.set("geofence", a.geofence)
    if a.assign_layers:
        el.set("assignLayers", "true")
    if a.remote_id:
        el.set("remoteId", "true")
    for zone in a.zones:
        z = _sub(el, "zone")
        z.set("name", zone.name)
        z.set("kind", zone.kind)
        if zone.dynamic:
            z.set("publishedBy", "uspace")
        _band(z, zone.floor_m, zone.ceiling_m)
        for attribute, value in (("from", zone.active_from_s), ("until", zone.active_until_s)):
            if value is not None:
                z.set(attribute, _num(value))
        if zone.centre is not None:
            circle = _sub(z, "circle")
            circle.set("x", _num(zone.centre[0]))
            circle.set("z", _num(zone.centre[1]))
            circle.set("radius", _num(zone.radius_m))
        _points(z, zone.polygon)
    for layer in a.layers:
        ly = _sub(el, "layer")
        _band(ly, layer.floor_m, layer.ceiling_m)
        ly.set("fromHeading", _num(layer.from_deg))
        ly.set("toHeading", _num(layer.to_deg))
    for corridor in a.corridors:
        c = _sub(el, "corridor")
        c.set("name", corridor.name)
        c.set("width", _num(corridor.width_m))
        _band(c, corridor.floor_m, corridor.ceiling_m)
        c.set("direction", corridor.direction)
        _points(c, corridor.points)
    if a.uspace is not None:
        u = _sub(el, "uspace")
        u.set("authorisation", "required" if a.uspace.authorisation else "none")
        for attribute, value in (("buffer", a.uspace.buffer_m), ("verticalBuffer", a.uspace.vertical_buffer_m),
                                 ("timeBuffer", a.uspace.time_buffer_s), ("maxDelay", a.uspace.max_delay_s),
                                 ("piece", a.uspace.piece_s), ("conformanceMargin", a.uspace.conformance_margin_m)):
            u.set(attribute, _num(value))


def _algorithm(env: etree._Element, tag: str, ref: AlgorithmRef) -> None:
    el = _sub(env, tag)
    for attribute, value in (("name", ref.name), ("file", ref.file), ("class", ref.class_name)):
        if value:
            el.set(attribute, value)
    if ref.rate_hz:
        el.set("rateHz", _num(ref.rate_hz))
    for key, value in ref.params:
        el.set(key, value)


def _object(root: etree._Element, kind: str, name: str, position: Vec, rotation: Vec | None = None,
            scale: Vec | None = None) -> etree._Element:
    el = _sub(root, "objectState")
    el.set(_XSI_TYPE, kind)
    _vector(el, "position", _unity(position))
    if scale is not None:
        _vector(el, "scale", scale)
    if rotation is not None:
        _vector(el, "rotation", rotation)
    _sub(el, "name", name)
    return el


def _scale(obj: PassiveObject) -> Vec:
    hx, hy, hz = obj.half_extents
    return (2 * hx, hz if obj.shape == "Cylinder" else 2 * hz, 2 * hy)


def to_tree(s: Scenario) -> etree._Element:
    root = etree.Element("ArrayOfObjectState", nsmap={"xsi": XSI, "xsd": XSD})
    _environment(root, s)
    types = {t.name: t for t in s.uav_types} or {BUILTIN.name: BUILTIN}
    for uav in s.uavs:
        el = _object(root, "uavObjectState", uav.name, uav.position, uav.rotation_deg)
        _sub(el, "prefabName", uav.type.name)
        if uav.actions:
            cmds = _sub(el, "cmdList")
            for action in uav.actions:
                _sub(cmds, "string", action.text)
        base = types.get(uav.type.name, BUILTIN)
        changed = {k: v for k, v in vars(uav.type).items() if getattr(base, k) != v}
        if changed:
            data = _sub(el, "uavData")
            for field_name, value in changed.items():
                pair = _sub(data, "KeyValuePairOfStringString")
                _sub(pair, "Key", "aircraftType" if field_name == "aircraft_type" else SPELLING[field_name])
                _sub(pair, "Value", value if isinstance(value, str) else _num(value))
    for obj in s.objects:
        kind = "movingObjectState" if obj.moving else "visibleObjectState"
        el = _object(root, kind, obj.name, obj.position, obj.rotation_deg, _scale(obj))
        _sub(el, "prefabName", obj.shape)
        if obj.moving:
            _sub(el, "speed", _num(obj.speed_mps))
            points = _sub(el, "waypoints")
            for point in obj.waypoints:
                _vector(points, "waypoint", _unity(point))
    for station in s.stations:
        el = _object(root, "stationObjectState", station.name, station.position)
        _sub(el, "chargeTime", _num(station.charge_time_s))
    for site in s.radio_sites:
        el = _object(root, f"{site.kind}ObjectState", site.name, site.position)
        _sub(el, "range" if site.kind == "groundStation" else "footprint", _num(site.range_m))
        if site.script:
            script = _sub(el, "script")
            for item in site.script:
                entry = _sub(script, item.kind, item.text)
                entry.set("time", _num(item.time_s))
                if item.kind == "request":
                    entry.set("to", s.uav(item.target).name)
    return root


def dumps(s: Scenario) -> bytes:
    """The scenario as a UTSim XML file (UTF-8, with declaration)."""
    return etree.tostring(to_tree(s), xml_declaration=True, encoding="utf-8", pretty_print=True)
