"""`<airspace>` in a scenario: zones, altitude layers and corridors read into the world frame, written back,
every impossible one a one-line FILE:LINE error, and `utsim check` warning of plans that cross a no-fly zone."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import utsim

from utsim.errors import ScenarioError
from utsim.scenario import dumps, load, loads
from utsim.scenario.airspace import inside_polygon, layer_for, polygon_area, segment_enters, self_intersection
from utsim.scenario.model import Airspace, Corridor, Layer, Zone

HEAD = b"""<?xml version="1.0" encoding="utf-8"?>
<ArrayOfObjectState xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
  <environment>
    <area><min><x>-500</x><y>0</y><z>-500</z></min><max><x>500</x><y>150</y><z>500</z></max></area>
    <airspace>
"""
TAIL = b"""
    </airspace>
  </environment>
  <objectState xsi:type="uavObjectState">
    <position><x>-200</x><y>50</y><z>0</z></position>
    <scale><x>1</x><y>1</y><z>1</z></scale>
    <rotation><x>0</x><y>0</y><z>0</z></rotation>
    <name>drone 1</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>setSpeed 5</string>
      <string>move x200 y50 z0</string>
      <string>move x200 y50 z300</string>
    </cmdList>
  </objectState>
</ArrayOfObjectState>
"""
HOSPITAL = b"""      <zone name="hospital" kind="no-fly" floor="0" ceiling="120" from="60" until="600">
        <point x="-50" z="-50"/><point x="50" z="-50"/><point x="50" z="50"/><point x="-50" z="50"/>
      </zone>"""
AIRSPACE = HOSPITAL + b"""
      <zone name="stadium" kind="restricted" floor="0" ceiling="80"><circle x="300" z="300" radius="40"/></zone>
      <layer floor="30" ceiling="40" fromHeading="0" toHeading="180"/>
      <layer floor="40" ceiling="50" fromHeading="180" toHeading="360"/>
      <corridor name="east" width="20" floor="50" ceiling="60" direction="forward">
        <point x="-400" z="100"/><point x="400" z="100"/>
      </corridor>"""


def scenario_bytes(body: bytes) -> bytes:
    return HEAD + body + TAIL


def test_the_airspace_is_read_into_the_world_frame_and_written_back() -> None:
    scenario = loads(scenario_bytes(AIRSPACE), "city.xml")
    hospital, stadium = scenario.airspace.zones
    assert hospital == Zone("hospital", "no-fly", 0.0, 120.0, ((-50, -50), (50, -50), (50, 50), (-50, 50)),
                            active_from_s=60.0, active_until_s=600.0)
    assert stadium == Zone("stadium", "restricted", 0.0, 80.0, centre=(300.0, 300.0), radius_m=40.0)
    assert scenario.airspace.layers == (Layer(30.0, 40.0, 0.0, 180.0), Layer(40.0, 50.0, 180.0, 0.0))
    assert scenario.airspace.corridors == (Corridor("east", ((-400, 100), (400, 100)), 20.0, 50.0, 60.0, "forward"),)
    assert hospital.source.line == 6  # where it was written, for the errors and warnings that name it
    assert loads(dumps(scenario), "again.xml") == scenario
    assert loads(scenario_bytes(b""), "none.xml").airspace == Airspace()


def _line_of(data: bytes, marker: bytes) -> int:
    return data[: data.index(marker)].count(b"\n") + 1


# (the <airspace> body, text on the line the error must name, words the message must hold)
MALFORMED = [
    (b'<zone name="z" kind="no-fly" floor="50" ceiling="50"><circle x="0" z="0" radius="9"/></zone>',
     b'<zone name="z"', "its floor 50 m is not below its ceiling 50 m"),
    (b'<zone name="z" kind="no-fly" floor="0" ceiling="50" from="90" until="30">'
     b'<circle x="0" z="0" radius="9"/></zone>', b'<zone name="z"', "active from 90 s until 30 s is no time"),
    (b'<zone name="bow" kind="no-fly" floor="0" ceiling="50">\n<point x="0" z="0"/>\n<point x="10" z="10"/>\n'
     b'<point x="10" z="0"/>\n<point x="0" z="10"/></zone>', b'<point x="10" z="0"/>',
     "zone 'bow': its polygon crosses itself (edge 1 and edge 3)"),
    (b'<zone name="flat" kind="no-fly" floor="0" ceiling="50"><point x="0" z="0"/><point x="5" z="5"/>'
     b'<point x="10" z="10"/></zone>', b'<zone name="flat"', "its polygon has no area"),
    (b'<zone name="z" kind="no-fly" floor="0" ceiling="50"><point x="0" z="0"/><point x="5" z="5"/></zone>',
     b'<zone name="z"', "Expected is ( point )"),
    (b'<zone name="z" kind="nofly" floor="0" ceiling="50"><circle x="0" z="0" radius="9"/></zone>',
     b'<zone name="z"', "enumeration"),
    (b'<zone name="z" kind="no-fly" floor="0" ceiling="50"><circle x="0" z="0" radius="0"/></zone>',
     b"<circle", "minExclusive"),
    (b'<zone name="z" kind="no-fly" floor="0" ceiling="50"><circle x="0" z="0" radius="4"/></zone>\n'
     b'<corridor name="z" width="5" floor="10" ceiling="20"><point x="0" z="0"/><point x="9" z="0"/></corridor>',
     b'<corridor name="z"', "'z' is already the name of the zone or corridor at line"),
    (b'<layer floor="30" ceiling="40" fromHeading="0" toHeading="90"/>\n'
     b'<layer floor="40" ceiling="50" fromHeading="45" toHeading="180"/>', b'fromHeading="45"',
     "both take heading 45 degrees"),
    (b'<layer floor="30" ceiling="40" fromHeading="90" toHeading="90"/>', b"<layer", "make no sector"),
    (b'<layer floor="30" ceiling="40" fromHeading="0" toHeading="400"/>', b"<layer", "maxInclusive"),
    (b'<corridor name="far" width="20" floor="50" ceiling="60">\n<point x="0" z="0"/>\n<point x="900" z="0"/>'
     b"</corridor>", b'<point x="900"', "corridor 'far': (900, 0) from 50 to 60 m is outside the area"),
    (b'<corridor name="high" width="20" floor="140" ceiling="160"><point x="0" z="0"/><point x="9" z="0"/>'
     b"</corridor>", b'<corridor name="high"', "from 140 to 160 m is outside the area"),
    (b'<corridor name="c" width="20" floor="10" ceiling="20">\n<point x="0" z="0"/>\n<point x="0" z="0"/>'
     b"</corridor>", b'<point x="0" z="0"/></corridor>', "point 2 repeats point 1"),
    (b'<corridor name="c" width="20" floor="10" ceiling="20" direction="up"><point x="0" z="0"/>'
     b'<point x="9" z="0"/></corridor>', b"<corridor", "enumeration"),
    (b'<ceiling height="9"/>', b"<ceiling", "not expected"),
]


@pytest.mark.parametrize("body, marker, message", MALFORMED)
def test_an_impossible_airspace_is_one_line_naming_the_file_and_line(body: bytes, marker: bytes, message: str,
                                                                   tmp_path: Path) -> None:
    data = scenario_bytes(body)
    path = tmp_path / "bad.xml"
    path.write_bytes(data)
    with pytest.raises(ScenarioError, match=re.escape(message)) as info:
        load(path)
    assert info.value.line == _line_of(data, marker), str(info.value)
    assert str(info.value).startswith(f"{path}:{info.value.line}: ") and "\n" not in str(info.value)


def test_utsim_check_warns_of_each_leg_that_crosses_a_no_fly_zone(tmp_path: Path) -> None:
    path = tmp_path / "city.xml"
    data = scenario_bytes(AIRSPACE)
    path.write_bytes(data)
    done = utsim(["check", str(path)], timeout_s=60)
    assert done.returncode == 0, done.stderr
    assert "airspace: 2 zones (1 no-fly, 1 restricted), 2 layers, 1 corridor" in done.stdout
    warnings = [line for line in done.stderr.splitlines() if "no-fly" in line]
    # the first leg flies through the hospital; the second (north along x = 200) passes it and the stadium is
    # only restricted
    move, zone = _line_of(data, b"move x200 y50 z0"), _line_of(data, b'<zone name="hospital"')
    assert warnings == [f"warning: {path}: line {move}: drone 1's 'move x200 y50 z0' crosses no-fly zone "
                        f"'hospital' (active from 60 s until 600 s), declared at line {zone}"]
    above = scenario_bytes(HOSPITAL.replace(b'ceiling="120"', b'ceiling="40"'))
    path.write_bytes(above)
    assert "no-fly" not in utsim(["check", str(path)], timeout_s=60).stderr  # the leg flies over it at 50 m


def test_the_plane_geometry_in_closed_form() -> None:
    square = ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0))
    assert polygon_area(square) == 100.0 and polygon_area(square[::-1]) == -100.0
    assert self_intersection(square) is None
    assert self_intersection(((0.0, 0.0), (10.0, 10.0), (10.0, 0.0), (0.0, 10.0))) == (0, 2)
    assert inside_polygon((5.0, 5.0), square) and not inside_polygon((15.0, 5.0), square)
    zone = Zone("z", "no-fly", 0.0, 10.0, square)
    assert segment_enters(zone, (-5.0, 5.0), (15.0, 5.0))          # straight through
    assert segment_enters(zone, (5.0, 5.0), (50.0, 50.0))          # from inside
    assert not segment_enters(zone, (-5.0, 15.0), (15.0, 15.0))    # along, outside
    circle = Zone("c", "no-fly", 0.0, 10.0, centre=(0.0, 0.0), radius_m=5.0)
    assert segment_enters(circle, (-10.0, 4.9), (10.0, 4.9)) and not segment_enters(circle, (-10.0, 5.1), (10.0, 5.1))
    layers = (Layer(30.0, 40.0, 0.0, 180.0), Layer(40.0, 50.0, 180.0, 0.0))
    assert layer_for(90.0, layers) == layers[0] and layer_for(270.0, layers) == layers[1]
    assert layer_for(360.0, layers) == layers[0] and layer_for(180.0, layers) == layers[1]  # [from, to)
    assert layer_for(90.0, (Layer(30.0, 40.0, 315.0, 45.0),)) is None                      # a wrapping sector
    assert layer_for(10.0, (Layer(30.0, 40.0, 315.0, 45.0),)) is not None
