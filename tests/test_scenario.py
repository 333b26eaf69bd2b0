"""Scenario files: the paper's format parsed by name, converted once to the world frame, clear errors."""

from pathlib import Path

import pytest

from utsim.errors import ScenarioError
from utsim.scenario import Land, Move, PowerOff, PowerOn, SetSpeed, Source, TakeOff, Wait, load, loads, parse_action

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
    ("land now", "takes no arguments"),
    ("", "empty command"),
])
def test_bad_actions_name_line(text: str, message: str) -> None:
    with pytest.raises(ScenarioError, match=message) as info:
        parse_action(text, Source("scen.xml", 12))
    assert str(info.value).startswith("scen.xml:12: ")


def _replace(old: bytes, new: bytes) -> bytes:
    assert old in PAPER_EXAMPLE
    return PAPER_EXAMPLE.replace(old, new)


@pytest.mark.parametrize("data, line, message", [
    (_replace(b"</ArrayOfObjectState>", b""), None, "not well-formed XML"),
    (_replace(b"<string>move x88 y50 z-76.4</string>", b"<string>move x88 y50</string>"), 19, "missing z"),
    (_replace(b"<prefabName>basicDrone</prefabName>", b"<prefabName>jumbo</prefabName>"), 16, "unknown UAV type"),
    (_replace(b"<Key>mass</Key>", b"<Key>colour</Key>"), 22, "unknown uavData key"),
    (_replace(b"<Value>4</Value>", b"<Value>heavy</Value>"), 24, "expected a number"),
    (_replace(b"<x>-5</x>", b"<x>west</x>"), 7, "<position><x>: expected a number"),
    (_replace(b"<name>drone 1</name>", b""), 5, "needs a <name>"),
    (_replace(b"<name>Passive Object 1</name>", b"<name>drone 1</name>"), 28, "already used at line 5"),
    (_replace(b'xsi:type="visibleObjectState"', b'xsi:type="tree"'), 28, "xsi:type must be"),
    (_replace(b"<prefabName>Cube</prefabName>", b"<prefabName>Torus</prefabName>"), 39, "shape 'Torus'"),
])
def test_bad_files_name_file_and_line(data: bytes, line: int | None, message: str) -> None:
    with pytest.raises(ScenarioError, match=message) as info:
        loads(data, "bad.xml")
    if line is not None:
        assert info.value.line == line and str(info.value).startswith(f"bad.xml:{line}: ")


def test_missing_file() -> None:
    with pytest.raises(ScenarioError, match="no such file"):
        load("/nonexistent/scenario.xml")


@pytest.mark.parametrize("command, message", [
    ("setSpeed 40", "flies at most 15 m/s"),
    ("move x0 y500 z0", "flies at most 120 m high"),
    ("takeoff 200", "flies at most 120 m high"),
    ("gotoStation depot", "unknown station 'depot'"),
])
def test_commands_checked_against_the_uav_type_and_scene(command: str, message: str) -> None:
    data = _replace(b"<string>setSpeed 5</string>", f"<string>{command}</string>".encode())
    with pytest.raises(ScenarioError, match=message) as info:
        loads(data, "bad.xml")
    assert info.value.line == 18
