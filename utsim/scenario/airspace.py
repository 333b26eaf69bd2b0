"""`<airspace>` of a scenario's `<environment>`: zones, altitude layers and corridors, read and checked once.

    <airspace geofence="hold">
      <zone name="hospital" kind="no-fly" floor="0" ceiling="120" from="60" until="600">
        <point x="-50" z="-50"/> <point x="50" z="-50"/> <point x="50" z="50"/> <point x="-50" z="50"/>
      </zone>
      <zone name="stadium" kind="restricted" floor="0" ceiling="80"> <circle x="100" z="50" radius="40"/> </zone>
      <layer floor="30" ceiling="40" fromHeading="0" toHeading="90"/>
      <corridor name="east" width="20" floor="50" ceiling="60" direction="forward">
        <point x="0" z="0"/> <point x="500" z="0"/>
      </corridor>
    </airspace>

Points are in the file's (Unity) horizontal plane, x and z, as every position of the file;
floors and ceilings are heights above the ground, headings degrees clockwise from north (as a
UAV's rotation y). The loader turns them into the world frame once (x east, y north).

What cannot be flown is an error naming the file and line (a polygon that crosses itself or
has no area, a floor at or above its ceiling, an empty time window, two layers sharing a
heading, a corridor leaving the area, a name used twice); `plan_warnings` says which plans
cross a no-fly zone, for `utsim check`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from lxml import etree

from utsim.errors import ScenarioError
from utsim.scenario.model import Airspace, Area, Corridor, Layer, Scenario, Uspace, Zone
from utsim.scenario.values import Source
from utsim.scenario.xmlread import Reader, children

Point = tuple[float, float]


def parse(reader: Reader, el: etree._Element, area: Area | None) -> Airspace:
    """The `<airspace>` element (the XSD has checked its shape and that numbers are numbers)."""
    zones = tuple(_zone(reader, z) for z in children(el, "zone"))
    layers = tuple(_layer(reader, layer) for layer in children(el, "layer"))
    corridors = tuple(_corridor(reader, c, area) for c in children(el, "corridor"))
    services = children(el, "uspace")
    if len(services) > 1:
        raise reader.error(services[1], "a second <uspace>: the airspace has one U-space service")
    uspace = _uspace(reader, services[0]) if services else None
    if uspace is None and any(z.dynamic for z in zones):
        dynamic = next(z for z in zones if z.dynamic)
        raise ScenarioError(dynamic.source.path, dynamic.source.line,
                            f"zone {dynamic.name!r} is published by the U-space service, and the airspace has no "
                            "<uspace>")
    named: dict[str, Source] = {}
    for name, source in [(z.name, z.source) for z in zones] + [(c.name, c.source) for c in corridors]:
        if name in named:
            raise ScenarioError(source.path, source.line,
                                f"{name!r} is already the name of the zone or corridor at line {named[name].line}")
        named[name] = source
    for i, a in enumerate(layers):
        for b in layers[i + 1:]:
            shared = _shared_heading(a, b)
            if shared is not None:
                raise ScenarioError(b.source.path, b.source.line, f"this layer and the one at line {a.source.line} "
                                                                  f"both take heading {shared:g} degrees: give each "
                                                                  "heading one layer")
    return Airspace(zones, layers, corridors, el.get("geofence", "hold"),
                    el.get("assignLayers", "false") in ("true", "1"), el.get("remoteId", "false") in ("true", "1"),
                    uspace)


def _uspace(reader: Reader, el: etree._Element) -> Uspace:
    default = Uspace()

    def number(name: str, fallback: float) -> float:
        return reader.attribute_number(el, name) if el.get(name) is not None else fallback

    return Uspace(el.get("authorisation", "required") == "required", number("buffer", default.buffer_m),
                  number("verticalBuffer", default.vertical_buffer_m), number("timeBuffer", default.time_buffer_s),
                  number("maxDelay", default.max_delay_s), number("piece", default.piece_s),
                  number("conformanceMargin", default.conformance_margin_m), _source(reader, el))


def _source(reader: Reader, el: etree._Element) -> Source:
    return Source(reader.path, el.sourceline)


def _band(reader: Reader, el: etree._Element, what: str) -> tuple[float, float]:
    floor, ceiling = reader.attribute_number(el, "floor"), reader.attribute_number(el, "ceiling")
    if floor >= ceiling:
        raise reader.error(el, f"{what}: its floor {floor:g} m is not below its ceiling {ceiling:g} m")
    return floor, ceiling


def _points(reader: Reader, el: etree._Element) -> tuple[Point, ...]:
    """The `<point x= z=>` children as world (east, north) metres."""
    return tuple((reader.attribute_number(p, "x"), reader.attribute_number(p, "z")) for p in children(el, "point"))


def _zone(reader: Reader, el: etree._Element) -> Zone:
    name = (el.get("name") or "").strip()
    what = f"zone {name!r}"
    floor, ceiling = _band(reader, el, what)
    start = reader.attribute_number(el, "from") if el.get("from") is not None else None
    until = reader.attribute_number(el, "until") if el.get("until") is not None else None
    if start is not None and until is not None and start >= until:
        raise reader.error(el, f"{what}: active from {start:g} s until {until:g} s is no time at all")
    points = _points(reader, el)
    circle = children(el, "circle")
    source = _source(reader, el)
    dynamic = el.get("publishedBy") == "uspace"
    if circle and points:
        raise reader.error(el, f"{what}: give points (a polygon) or one circle, not both")
    if circle:
        c = circle[0]
        centre = (reader.attribute_number(c, "x"), reader.attribute_number(c, "z"))
        return Zone(name, el.get("kind", ""), floor, ceiling, centre=centre, radius_m=reader.attribute_number(c, "radius"),
                    active_from_s=start, active_until_s=until, source=source, dynamic=dynamic)
    if len(points) < 3:
        raise reader.error(el, f"{what}: a polygon needs at least 3 points, got {len(points)}")
    crossing = self_intersection(points)
    if crossing is not None:
        i, j = crossing
        line = children(el, "point")[j].sourceline
        raise ScenarioError(reader.path, line, f"{what}: its polygon crosses itself (edge {i + 1} and edge {j + 1})")
    if abs(polygon_area(points)) < 1e-9:
        raise reader.error(el, f"{what}: its polygon has no area (its points are on one line)")
    return Zone(name, el.get("kind", ""), floor, ceiling, polygon=points, active_from_s=start, active_until_s=until,
                source=source, dynamic=dynamic)


def _layer(reader: Reader, el: etree._Element) -> Layer:
    floor, ceiling = _band(reader, el, "layer")
    start, end = reader.attribute_number(el, "fromHeading"), reader.attribute_number(el, "toHeading")
    if start % 360.0 == end % 360.0:
        raise reader.error(el, f"layer: fromHeading {start:g} and toHeading {end:g} make no sector")
    return Layer(floor, ceiling, start % 360.0, end % 360.0, _source(reader, el))


def _corridor(reader: Reader, el: etree._Element, area: Area | None) -> Corridor:
    name = (el.get("name") or "").strip()
    what = f"corridor {name!r}"
    floor, ceiling = _band(reader, el, what)
    points = _points(reader, el)
    if len(points) < 2:
        raise reader.error(el, f"{what}: a corridor needs at least 2 points, got {len(points)}")
    for k, (a, b) in enumerate(zip(points, points[1:])):
        if a == b:
            raise reader.error(children(el, "point")[k + 1], f"{what}: point {k + 2} repeats point {k + 1}")
    if area is not None:
        for p, node in zip(points, children(el, "point")):
            if not area.contains((p[0], p[1], area.low[2])) or not (area.low[2] <= floor and ceiling <= area.high[2]):
                raise reader.error(node, f"{what}: ({p[0]:g}, {p[1]:g}) from {floor:g} to {ceiling:g} m is outside "
                                         "the area")
    return Corridor(name, points, reader.attribute_number(el, "width"), floor, ceiling, el.get("direction", "both"),
                    _source(reader, el))


def _in_sector(heading: float, layer: Layer) -> bool:
    """Whether `heading` (degrees clockwise from north) lies in the layer's sector [from, to), clockwise."""
    span = (layer.to_deg - layer.from_deg) % 360.0
    return (heading - layer.from_deg) % 360.0 < span


def _shared_heading(a: Layer, b: Layer) -> float | None:
    """A heading both layers' sectors take, if any: the sectors overlap when one's start lies in the other."""
    if _in_sector(b.from_deg, a):
        return b.from_deg
    if _in_sector(a.from_deg, b):
        return a.from_deg
    return None


def layer_for(heading_deg: float, layers: Sequence[Layer]) -> Layer | None:
    """The layer a flight of `heading_deg` (clockwise from north) belongs in (None: no layer takes it)."""
    return next((layer for layer in layers if _in_sector(heading_deg % 360.0, layer)), None)


# --- plane geometry ------------------------------------------------------------------------------

def polygon_area(points: Sequence[Point]) -> float:
    """Signed area (shoelace), square metres; positive counterclockwise."""
    return 0.5 * sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(points, (*points[1:], points[0])))


def _orientation(p: Point, q: Point, r: Point) -> float:
    return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])


def _on_segment(p: Point, q: Point, r: Point) -> bool:
    """r on segment pq, given the three are collinear."""
    return min(p[0], q[0]) <= r[0] <= max(p[0], q[0]) and min(p[1], q[1]) <= r[1] <= max(p[1], q[1])


def segments_cross(p1: Point, p2: Point, q1: Point, q2: Point) -> bool:
    """Whether the closed segments p1p2 and q1q2 share a point."""
    d1, d2 = _orientation(q1, q2, p1), _orientation(q1, q2, p2)
    d3, d4 = _orientation(p1, p2, q1), _orientation(p1, p2, q2)
    if ((d1 > 0) != (d2 > 0)) and d1 != 0 and d2 != 0 and ((d3 > 0) != (d4 > 0)) and d3 != 0 and d4 != 0:
        return True
    return ((d1 == 0 and _on_segment(q1, q2, p1)) or (d2 == 0 and _on_segment(q1, q2, p2))
            or (d3 == 0 and _on_segment(p1, p2, q1)) or (d4 == 0 and _on_segment(p1, p2, q2)))


def self_intersection(points: Sequence[Point]) -> tuple[int, int] | None:
    """The first two edges (0-based, edge k from point k to the next) of a closed polygon that cross, if any;
    neighbouring edges share their corner and do not count."""
    n = len(points)
    edges = [(points[k], points[(k + 1) % n]) for k in range(n)]
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue
            if segments_cross(*edges[i], *edges[j]):
                return i, j
    return None


def inside_polygon(point: Point, polygon: Sequence[Point]) -> bool:
    """Even-odd rule (a point on the boundary may go either way)."""
    x, y = point
    inside = False
    for (x0, y0), (x1, y1) in zip(polygon, (*polygon[1:], polygon[0])):
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def inside(zone: Zone, position_m: np.ndarray) -> np.ndarray:
    """(...,) bool: which of the (..., 3) positions (world frame, metres) lie in the zone's prism."""
    x, y, z = position_m[..., 0], position_m[..., 1], position_m[..., 2]
    out = (z >= zone.floor_m) & (z <= zone.ceiling_m)
    if zone.centre is not None:
        return out & ((x - zone.centre[0]) ** 2 + (y - zone.centre[1]) ** 2 < zone.radius_m ** 2)
    corners = np.asarray(zone.polygon, float)
    low, high = corners.min(axis=0), corners.max(axis=0)
    out &= (x >= low[0]) & (x <= high[0]) & (y >= low[1]) & (y <= high[1])
    if not out.any():
        return out
    odd = np.zeros(out.shape, bool)
    for (x0, y0), (x1, y1) in zip(corners, np.roll(corners, -1, axis=0)):
        if y0 == y1:
            continue  # a horizontal edge never changes the crossing count
        crosses = (y0 > y) != (y1 > y)
        odd ^= crosses & (x < x0 + (y - y0) * (x1 - x0) / (y1 - y0))
    return out & odd


def active(zone: Zone, t_s: np.ndarray) -> np.ndarray:
    """(M,) bool: whether the zone's window holds at each of the sim times `t_s`."""
    on = np.ones(t_s.shape, bool)
    if zone.active_from_s is not None:
        on &= t_s >= zone.active_from_s
    if zone.active_until_s is not None:
        on &= t_s < zone.active_until_s
    return on


def _segment_distance(p: Point, a: Point, b: Point) -> float:
    ax, ay, bx, by = a[0], a[1], b[0], b[1]
    length2 = (bx - ax) ** 2 + (by - ay) ** 2
    t = 0.0 if length2 == 0 else max(0.0, min(1.0, ((p[0] - ax) * (bx - ax) + (p[1] - ay) * (by - ay)) / length2))
    return math.hypot(p[0] - (ax + t * (bx - ax)), p[1] - (ay + t * (by - ay)))


def segment_enters(zone: Zone, a: Point, b: Point) -> bool:
    """Whether the horizontal segment ab enters the zone's footprint."""
    if zone.centre is not None:
        return _segment_distance(zone.centre, a, b) < zone.radius_m
    polygon = zone.polygon
    if inside_polygon(a, polygon) or inside_polygon(b, polygon):
        return True
    return any(segments_cross(a, b, p, q) for p, q in zip(polygon, (*polygon[1:], polygon[0])))


def plan_warnings(scenario: Scenario) -> list[str]:
    """One line per straight leg of a plan (its start, then each `move` in order) that crosses a no-fly zone
    at a height the zone covers, naming the move's line and the zone (and its time window, if it has one)."""
    from utsim.scenario.actions import Move

    no_fly = [z for z in scenario.airspace.zones if z.kind == "no-fly"]
    out: list[str] = []
    if not no_fly:
        return out
    for uav in scenario.uavs:
        at = uav.position
        for action in uav.actions:
            if not isinstance(action, Move):
                continue
            low, high = min(at[2], action.target[2]), max(at[2], action.target[2])
            for zone in no_fly:
                if low < zone.ceiling_m and high > zone.floor_m and segment_enters(zone, at[:2], action.target[:2]):
                    when = ""
                    if zone.active_from_s is not None or zone.active_until_s is not None:
                        when = (f" (active from {zone.active_from_s or 0:g} s"
                                + (f" until {zone.active_until_s:g} s)" if zone.active_until_s is not None else ")"))
                    out.append(f"line {action.source.line}: {uav.name}'s {action.text!r} crosses no-fly zone "
                               f"{zone.name!r}{when}, declared at line {zone.source.line}")
            at = action.target
    return out
