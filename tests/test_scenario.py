"""Scenario files: the paper's format parsed by name, converted once to the world frame, clear errors."""

import re
from pathlib import Path

import pytest

from utsim.errors import ScenarioError
from utsim.scenario import (
    Land,
    Move,
    PowerOff,
    PowerOn,
    SetSpeed,
    Source,
    TakeOff,
    Wait,
    dumps,
    load,
    loads,
    parse_action,
)

ROOT = Path(__file__).resolve().parents[1]
BASIC = ROOT / "scenarios" / "paper" / "basic.xml"

PAPER_EXAMPLE = b"""<?xml version="1.0" encoding="utf-8"?>
<!-- Define an Array of list of objects in the simulation -->
<ArrayOfObjectState xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
xmlns:xsd="http://www.w3.org/2001/XMLSchema">
  <objectState xsi:type="uavObjectState">
    <position>
      <x>-5</x> <y>50</y> <z>16.6</z>
    </position>
    <scale>
      <x>1</x> <y>1</y> <z>1</z>
    </scale>
    <rotation>
      <x>0</x> <y>0</y> <z>0</z>
    </rotation>
    <name>drone 1</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>setSpeed 5</string>
      <string>move x88 y50 z-76.4</string>
    </cmdList>
    <uavData>
      <KeyValuePairOfStringString>
        <Key>mass</Key>
        <Value>4</Value>
      </KeyValuePairOfStringString>
    </uavData>
  </objectState>
  <objectState xsi:type="visibleObjectState">
    <position>
      <x>0</x> <y>50</y> <z>0</z>
    </position>
    <scale>
      <x>4</x> <y>100</y> <z>4</z>
    </scale>
    <rotation>
      <x>0</x> <y>0</y> <z>0</z>
    </rotation>
    <name>Passive Object 1</name>
    <prefabName>Cube</prefabName>
  </objectState>
</ArrayOfObjectState>
"""


def test_paper_example_parses_as_printed() -> None:
    s = loads(PAPER_EXAMPLE, "example.xml")
    (uav,) = s.uavs
    assert uav.name == "drone 1" and uav.id == 1 and uav.type.name == "basicDrone"
    assert uav.position == (-5.0, 16.6, 50.0)  # Unity (x, y-up, z) -> world (x, y-north, z-up)
    assert uav.type.mass_kg == 4.0
    assert [type(a) for a in uav.actions] == [SetSpeed, Move]
    assert uav.actions[0].speed_mps == 5.0
    assert uav.actions[1].target == (88.0, -76.4, 50.0)
    (building,) = s.objects
    assert building.position == (0.0, 0.0, 50.0) and building.half_extents == (2.0, 2.0, 50.0)


def test_basic_scenario_is_the_papers_first() -> None:
    s = load(BASIC)
    assert [u.name for u in s.uavs] == ["drone 1", "drone 2", "drone 3"]
    assert len(s.objects) == 2 and s.periodic_period_s == 5.0 and s.step_s == 0.02


@pytest.mark.parametrize("text, expected", [
    ("setSpeed 5", SetSpeed("setSpeed 5", Source("f", 1), 5.0)),
    ("move x1 y2 z3", Move("move x1 y2 z3", Source("f", 1), (1.0, 3.0, 2.0))),
    ("move z3 x1 y2", Move("move z3 x1 y2", Source("f", 1), (1.0, 3.0, 2.0))),
    ("takeoff 10", TakeOff("takeoff 10", Source("f", 1), 10.0)),
    ("land", Land("land", Source("f", 1))),
    ("wait 2.5", Wait("wait 2.5", Source("f", 1), 2.5)),
    ("powerOn", PowerOn("powerOn", Source("f", 1))),
    ("POWEROFF", PowerOff("POWEROFF", Source("f", 1))),
])
def test_actions(text: str, expected: object) -> None:
    assert parse_action(text, Source("f", 1)) == expected


@pytest.mark.parametrize("text, message", [
    ("fly 3", "unknown command 'fly'"),
    ("setSpeed", "expected one number"),
    ("setSpeed fast", "expected a number"),
    ("setSpeed -1", "at least 0"),
    ("move x1 y2", "missing z"),
    ("move x1 y2 z3 x4", "x given twice"),
    ("move x1 y2 znan", "finite"),
    ("move 1 2 -3e9", r"-3e\+09 is beyond the largest coordinate, 1e\+07 m"),
    ("land now", "takes no arguments"),
    ("", "empty command"),
])
def test_bad_actions_name_line(text: str, message: str) -> None:
    with pytest.raises(ScenarioError, match=message) as info:
        parse_action(text, Source("scen.xml", 12))
    assert str(info.value).startswith("scen.xml:12: ")


def _replace(old: bytes, new: bytes) -> bytes:
    assert old in PAPER_EXAMPLE
    return PAPER_EXAMPLE.replace(old, new, 1)


def _line_of(data: bytes, marker: bytes) -> int:
    return data[: data.index(marker)].count(b"\n") + 1


ENV = b'<ArrayOfObjectState xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"\nxmlns:xsd="http://www.w3.org/2001/XMLSchema">'


def _env(body: bytes) -> bytes:
    return _replace(ENV, ENV + b"\n  <environment>\n    " + body + b"\n  </environment>")


# (file contents, text on the line the error must name (None: no line), words the message must hold)
MALFORMED = [
    (_replace(b"</ArrayOfObjectState>", b""), None, "not well-formed XML"),
    (_replace(b"<name>drone 1</name>", b"<name>drone 1</nam>"), b"</nam>", "not well-formed XML"),
    (b"<ArrayOfThings/>", b"<ArrayOfThings", "No matching global declaration"),
    (_replace(b"<string>move x88 y50 z-76.4</string>", b"<string>move x88 y50</string>"), b"move x88 y50", "missing z"),
    (_replace(b"<string>move x88 y50 z-76.4</string>", b"<string>move x88 y50 z-76.4 z1</string>"), b"z1<", "z given twice"),
    (_replace(b"<string>move x88 y50 z-76.4</string>", b"<string>move x88 y50 zdown</string>"), b"zdown", "expected a number"),
    (_replace(b"<string>setSpeed 5</string>", b"<string>fly 5</string>"), b"fly 5", "unknown command 'fly'"),
    (_replace(b"<string>setSpeed 5</string>", b"<string>setSpeed</string>"), b"<string>setSpeed<", "expected one number"),
    (_replace(b"<string>setSpeed 5</string>", b"<string>setSpeed 1 2</string>"), b"setSpeed 1 2", "expected one number"),
    (_replace(b"<string>setSpeed 5</string>", b"<string>setSpeed fast</string>"), b"fast", "expected a number"),
    (_replace(b"<string>setSpeed 5</string>", b"<string>setSpeed 40</string>"), b"setSpeed 40", "at most 15 m/s"),
    (_replace(b"<string>setSpeed 5</string>", b"<string>land now</string>"), b"land now", "takes no arguments"),
    (_replace(b"<string>setSpeed 5</string>", b"<string>wait -3</string>"), b"wait -3", "at least 0"),
    (_replace(b"<string>setSpeed 5</string>", b"<string>takeoff 500</string>"), b"takeoff 500", "at most 120 m high"),
    (_replace(b"<string>setSpeed 5</string>", b"<string>gotoStation depot</string>"), b"depot", "unknown station"),
    (_replace(b"<string>setSpeed 5</string>", b"<string></string>"), b"<string></string>", "empty command"),
    (_replace(b"<string>move x88 y50 z-76.4</string>", b"<string>move x88 y500 z-76.4</string>"), b"y500", "m high"),
    (_replace(b"<prefabName>basicDrone</prefabName>", b"<prefabName>jumbo</prefabName>"), b"jumbo", "unknown UAV type"),
    (_replace(b"<prefabName>Cube</prefabName>", b"<prefabName>Torus</prefabName>"), b"Torus", "shape 'Torus'"),
    (_replace(b"<Key>mass</Key>", b"<Key>colour</Key>"), b"<KeyValuePairOfStringString>", "unknown uavData key"),
    (_replace(b"<Value>4</Value>", b"<Value>heavy</Value>"), b"heavy", "expected a number"),
    (_replace(b"<Value>4</Value>", b"<Value>-4</Value>"), b"<Value>-4", "must not be negative"),
    (_replace(b"<Key>mass</Key>\n        <Value>4</Value>", b"<Key>priority</Key><Value>1.5</Value>"), b"1.5", "whole number"),
    (_replace(b"<x>-5</x>", b"<x>west</x>"), b"west", "not a valid value of the atomic type 'xs:double'"),
    (_replace(b"<x>-5</x>", b"<x>1e308</x>"), b"1e308", "<position> x: 1e+308 is beyond the largest coordinate"),
    (_replace(b"<string>move x88 y50 z-76.4</string>", b"<string>move x88e30 y50 z-76.4</string>"), b"x88e30",
     "x: 8.8e+31 is beyond the largest coordinate"),
    (_replace(b"<x>-5</x> <y>50</y> <z>16.6</z>", b"<x>-5</x> <y>50</y>"), b"<position>", "Expected is ( z )"),
    (_replace(b"<name>drone 1</name>", b""), b'xsi:type="uavObjectState"', "Expected is ( name )"),
    (_replace(b"<name>drone 1</name>", b"<name>   </name>"), b"<name>   </name>", "name"),
    (_replace(b"<name>Passive Object 1</name>", b"<name>drone 1</name>"), b"<name>drone 1</name>\n    <prefabName>Cube",
     "already used at line"),
    (_replace(b'xsi:type="visibleObjectState"', b'xsi:type="tree"'), b'"tree"', "xsi:type"),
    (_replace(b'<objectState xsi:type="visibleObjectState">', b"<objectState>"), b"<objectState>\n", "abstract"),
    (_replace(b"<prefabName>Cube</prefabName>", b"<prefabName>Cube</prefabName><cmdList/>"), b"<cmdList/>",
     "not expected"),
    (_replace(b"<scale>\n      <x>1</x>", b"<scale><x>1</x><colour/>"), b"<colour/>", "not expected"),
    (_env(b"<physicsStep>0</physicsStep>"), b"<physicsStep>", "minExclusive"),
    (_env(b"<periodicMessagePeriod>often</periodicMessagePeriod>"), b"often", "not a valid value"),
    (_env(b"<seed>-1</seed>"), b"<seed>", "nonNegativeInteger"),
    (_env(b"<seed>1</seed><seed>2</seed>"), b"<seed>1</seed><seed>2", "given twice"),
    (_env(b"<origin><latitude>91</latitude><longitude>0</longitude></origin>"), b"<latitude>", "maxInclusive"),
    (_env(b"<weather><rain>-2</rain></weather>"), b"<rain>", "minInclusive"),
    (_env(b"<area><min><x>0</x><y>0</y><z>0</z></min><max><x>10</x><y>10</y><z>10</z></max></area>"), b"<position>",
     "drone 1 is outside the area"),
    (_env(b"<uavTypes>missing.xml</uavTypes>"), None, "no such file"),
    (_env(b'<uavType name="big" base="huge"><mass>9</mass></uavType>'), b'<uavType name="big"', "unknown base type"),
    (_env(b'<uavType name="big"><mass>0</mass></uavType>'), b"<mass>0", "minExclusive"),
    (_env(b'<uavType><mass>2</mass></uavType>'), b"<uavType>", "name"),
    (_env(b"<wind>3</wind>"), b"<wind>", "not expected"),
    (_env(b"<separation><horizontal>0</horizontal></separation>"), b"<horizontal>", "minExclusive"),
    (_env(b"<separation><lookahead>-1</lookahead></separation>"), b"<lookahead>", "minInclusive"),
    (_env(b"<separation>\n<horizontal>20</horizontal>\n<nmacHorizontal>25</nmacHorizontal></separation>"),
     b"<nmacHorizontal>", "<nmacHorizontal> 25 m is larger than <horizontal> 20 m"),
    (_env(b"<separation><nmacVertical>9</nmacVertical></separation>"), b"<nmacVertical>",
     "<nmacVertical> 9 m is larger than <vertical> 7.62 m"),
    (_env(b"<separation><ceiling>9</ceiling></separation>"), b"<ceiling>", "not expected"),
]


def test_the_separation_volumes_read_back_as_written_and_default_as_documented() -> None:
    from utsim.scenario.model import Separation

    scenario = loads(_env(b"<separation><horizontal>50</horizontal><vertical>15</vertical>"
                          b"<nmacHorizontal>5</nmacHorizontal><lookahead>0</lookahead></separation>"), "s.xml")
    assert scenario.separation == Separation(horizontal_m=50.0, vertical_m=15.0, nmac_horizontal_m=5.0,
                                             lookahead_s=0.0)
    assert loads(dumps(scenario), "again.xml") == scenario
    assert loads(PAPER_EXAMPLE, "example.xml").separation == Separation(32.0, 7.62, 10.0, 4.57, 15.0, 1.0)


@pytest.mark.parametrize("data, marker, message", MALFORMED)
def test_malformed_scenarios_name_file_and_line(data: bytes, marker: bytes | None, message: str,
                                                tmp_path: Path) -> None:
    path = tmp_path / "bad.xml"
    path.write_bytes(data)
    with pytest.raises(ScenarioError, match=re.escape(message)) as info:
        load(path)
    if marker is not None:
        assert info.value.line == _line_of(data, marker), str(info.value)
        assert str(info.value).startswith(f"{path}:{info.value.line}: ")
    assert "\n" not in str(info.value)


def test_there_are_at_least_thirty_distinct_malformed_cases() -> None:
    assert len({d for d, _, _ in MALFORMED}) >= 30


def test_missing_file() -> None:
    with pytest.raises(ScenarioError, match="no such file"):
        load("/nonexistent/scenario.xml")
